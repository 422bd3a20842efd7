"""``hppo compare``'s robustness rows and the report's section.

Every controller of its tables scored on the RealAIGym protocol
(:mod:`hppo.evaluation.protocol`) as its cell would run.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from hppo.evaluation.protocol import protocol_task, run_protocol
from hppo.evaluation.realai import scores

if TYPE_CHECKING:
    import pandas as pd


def compare_robustness(cfg: Any, plant: str, models: Any, seeds: int,
                       controllers: Sequence[str] | None = None) -> pd.DataFrame:  # fmt: skip
    """``hppo compare``'s robustness table: every controller of its tables scored.

    Scored on the protocol (``cfg.robustness``) on compare's plant (its preset), PPO and the
    hybrid once per training seed.

    Each controller runs as its ``swingup_balance`` cell would (same builders, estimator
    and model, :func:`hppo.commands.compare.cells.cell_config`); the protocol starts every
    run hanging, so the balance-only controllers (LQR, SMC) are expected near 0.  One row
    per (controller, seed, category); ``controllers``: these of the tables' (default all).
    """
    import pandas as pd

    from hppo.commands.compare.cells import cell_config
    from hppo.commands.compare.models import evaluated_model
    from hppo.config import builders, paper

    protocol = builders.build_protocol(cfg.robustness)
    frames = []
    for name in paper.CONTROLLERS if controllers is None else controllers:
        learned = name in ("ppo", "hybrid")
        for seed in range(seeds if learned else 1):
            ecfg = cell_config(cfg, plant, name, "none")
            model = evaluated_model(models, plant, name, seed)
            ecfg.model = None if model is None else str(model)
            p = builders.build_plant(ecfg.plant)
            ctrl = builders.config_controller(ecfg, p, protocol_task(protocol))
            t0 = time.perf_counter()
            factory = functools.partial(builders.build_estimator, ecfg.get("estimator"))
            runs = run_protocol(p, ctrl, protocol, estimator_factory=factory)
            s = scores(runs)
            s["seconds"] = time.perf_counter() - t0
            s["duration_s"] = protocol.duration
            s["start"] = str([float(v) for v in protocol.start])
            s.insert(0, "seed", seed)
            s.insert(0, "controller", name)
            s.insert(0, "preset", str(p.preset))
            s.insert(0, "plant", plant)
            frames.append(s)
    return pd.concat(frames, ignore_index=True)


def robustness_markdown(table: pd.DataFrame, labels: dict[str, str]) -> str:
    """The compare report's section: a row per controller, a column per category.

    Learned controllers as the mean over seeds [95 % bootstrap CI].
    """
    import pandas as pd

    from hppo.reports.robustness import CATEGORY_TITLES
    from hppo.reports.stats import format_ci, mean_ci
    from hppo.reports.tables import markdown_table

    plant, preset = str(table["plant"].iloc[0]), str(table["preset"].iloc[0])
    cats = list(dict.fromkeys(table["category"]))
    rows = []
    for name, g in table.groupby("controller", sort=False):
        row = {"controller": labels.get(str(name), str(name))}
        for c in cats:
            v = g.loc[g["category"] == c, "score"].to_numpy(dtype=float)
            m, lo, hi, n = mean_ci(v)
            row[CATEGORY_TITLES.get(c, c)] = format_ci(m, lo, hi) if n > 1 else f"{m:.3g}"
        row["seeds"] = str(g["seed"].nunique())
        rows.append(row)
    overall = table[table["category"] == "overall"]
    runs, seconds = int(overall["runs"].iloc[0]), float(overall["seconds"].sum())
    duration, start = float(overall["duration_s"].iloc[0]), str(overall["start"].iloc[0])
    hanging = start == str([0.0] * 4)
    balancers = ("LQR and SMC are balancers alone: from hanging they are not expected to "
                 "succeed " if hanging else "")  # fmt: skip
    from hppo.evaluation.realai import BOARD_PRESET

    board = (f"not the board's figure: the board's robot is the {BOARD_PRESET} preset "
             "(`hppo robustness` prints the board's figure)" if preset != BOARD_PRESET else
             "with compare's estimator in the loop (`hppo robustness` says whether a figure "
             "is the board's)")  # fmt: skip
    return "\n".join(
        [
            f"## Robustness: {plant} ({preset} preset), RealAIGym's protocol\n",
            f"Each controller scored on hppo's re-implementation of RealAIGym's acrobot "
            f"robustness protocol (v2; {runs} runs of {duration:g} s from "
            f"{'hanging' if hanging else start}, success = the final "
            "state near upright; `hppo robustness` for one controller) on this plant and "
            "preset, not on their acrobot; each category scored by the board's rule (a noise "
            "level passes when more than half of its repeats succeed; elsewhere the fraction "
            f"of runs), overall = their mean; {board}; learned controllers: mean over "
            "training seeds [95 % CI, bootstrap]. "
            f"{balancers}({seconds:.0f} s for every controller's protocol).\n",
            markdown_table(pd.DataFrame(rows)),
        ]
    )
