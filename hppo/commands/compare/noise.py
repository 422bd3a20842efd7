"""``hppo compare``'s noise figure: success against the sensor-noise level, raw and estimated.

For every controller of the tables, the first seed's model and each level
``scale`` of ``compare.noise_scales`` (the ``encoder`` sensor's standard deviations times ``scale``,
:class:`hppo.disturbances.SensorNoise`), it runs the table's cell under
``disturbance=sensor_noise disturbance.scale=<scale>`` twice: with the
estimator the tables use and without one (``estimator=none``: the controller
sees the raw measurements).  Each point is ``episodes`` batched episodes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from omegaconf import DictConfig

from hppo.commands.compare.cells import cell_config, controller_labels
from hppo.commands.compare.models import Models, evaluated_model
from hppo.config import builders, paper
from hppo.evaluation.metrics import held
from hppo.evaluation.simulate import simulate


def noise_sweep(cfg: DictConfig, plant: str, models: Models, episodes: int,
                controllers: Sequence[str] = paper.CONTROLLERS) -> pd.DataFrame:  # fmt: skip
    """One row per (controller, estimator, scale, episode): the angle noise, success, held.

    ``success`` is the cell's task's bar; ``held`` the balance task's fall bar for every
    controller (:func:`hppo.evaluation.metrics.held`), so swing-up controllers and
    balancers are compared on the same bar.
    """
    from hppo.config.registry import option_entry

    rows = []
    for name in controllers:
        model = evaluated_model(models, plant, name, 0)
        for estimator in dict.fromkeys((str(cfg.estimator), "none")):
            # a learned one, trained with the tables' estimator, run without it on purpose
            raw = estimator != str(cfg.estimator) and option_entry(name).learned
            allow = ["controller.allow_mismatch=true"] if raw else []
            for scale in cfg.noise_scales:
                ecfg = cell_config(cfg, plant, name, "sensor_noise",
                                   [f"disturbance.scale={float(scale)}",
                                    f"estimator={estimator}", *allow])  # fmt: skip
                ecfg.model = None if model is None else str(model)
                p, spec, dist, ctrl, est = builders.build_evaluation(ecfg)
                res = simulate(p, spec, dist, ctrl, episodes=episodes, seed=0, record=0,
                               estimator=est)  # fmt: skip
                angle_std = float(dist.describe()["angle_std"])
                rows.append(pd.DataFrame({
                    "plant": plant, "controller": name, "estimator": estimator,
                    "scale": float(scale), "angle_std_rad": angle_std,
                    "episode": range(episodes), "success": res.success,
                    "held": held(res, spec),
                }))  # fmt: skip
    return pd.concat(rows, ignore_index=True)


def noise_figure(table: pd.DataFrame, path: Path, estimator: str) -> Path:
    """The figure of :func:`noise_sweep`'s table (:func:`hppo.reports.figures.plot_noise`)."""
    from hppo.reports.figures import plot_noise

    plant = str(table["plant"].iloc[0])
    title = (
        f"{plant}: success against sensor noise\n(encoder level x "
        f"{', '.join(f'{v:g}' for v in sorted(set(table['scale'])))}; rates and "
        f"positions scaled alike; {table['episode'].nunique()} episodes per point)"
    )
    labels = controller_labels(list(dict.fromkeys(table["controller"])))
    return plot_noise(table, path, labels=labels, estimated=estimator, title=title)
