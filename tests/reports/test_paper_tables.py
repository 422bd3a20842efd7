"""Paper-style tables (hppo.reports.paper_tables): what each row and cell is over."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hppo.reports.paper_tables import N_COLUMN, build_table

ROWS = [("convergence_episodes", ("-",), "episodes", ""),
        ("rec", ("impulse",), "steps", ""), ("success", ("impulse",), "%", "")]  # fmt: skip


def test_each_row_says_what_it_is_over_and_a_thinner_cell_says_so() -> None:
    # a: 3 seeds x 4 episodes, all recovered; b: the same, 5 never recovered (NaN)
    rows = [{"plant": "p", "controller": c, "scenario": "impulse", "seed": s, "episode": e,
             "success": True, "rec": np.nan if (c == "b" and 4 * s + e < 5) else 10.0 + e}
            for c in ("a", "b") for s in range(3) for e in range(4)]  # fmt: skip
    conv = pd.DataFrame({"plant": "p", "controller": "a", "seed": [0, 1, 2],
                         "episodes": [20.0, 30.0, np.nan], "paper_episodes": np.nan})  # fmt: skip
    t = build_table("p", ROWS, pd.DataFrame(rows), conv, controllers=("a", "b"),
                    labels={"a": "A", "b": "B"}, claims={},
                    claimed=()).set_index("metric")  # fmt: skip
    assert t.loc["rec", N_COLUMN] == "12 (3 seeds x 4)"
    assert not t.loc["rec", "A"].endswith(")") and t.loc["rec", "B"].endswith(" (n=7)")
    assert t.loc["success", "B"] == "100 [76, 100]"  # a rate is over every episode
    # the convergence row is over seeds; b was not trained: no count
    assert t.loc["convergence_episodes", N_COLUMN] == "3 seeds"
    assert t.loc["convergence_episodes", "A"].startswith("30 (median of 3, 1 never")
    assert t.loc["convergence_episodes", "B"] == "n/a"
