"""When a training run has converged: the learning curve's column, bar and window.

``hppo train`` writes ``episodes_to_converge`` (and the rule it applied,
``converge_metric``) into ``train_summary.json``; ``hppo compare`` reports it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: Convergence bars (see :func:`episodes_to_converge`).
CONVERGE_WINDOW = 20
BALANCE_RETURN_FRACTION = 0.95  # 475 of 500 for CartPole-v1's 500 steps
SWINGUP_VERTICALITY = 0.9


def convergence_bar(plant_name: str, task: str, max_steps: int) -> tuple[str, float]:
    """The learning-curve column and bar that define convergence for a plant and task."""
    if task == "balance":
        return "return", BALANCE_RETURN_FRACTION * max_steps
    return "max_verticality", SWINGUP_VERTICALITY


def episodes_to_converge(
    curve: pd.DataFrame | str | Path,
    plant_name: str,
    task: str,
    max_steps: int,
    window: int = CONVERGE_WINDOW,
) -> int | None:
    """Training episodes until the ``window``-episode rolling mean passes the task's bar.

    The rolling mean is taken over full windows only (episodes ``k - window +
    1 .. k``), in the order episodes finished; the answer is the 1-based
    episode number ``k`` of the first window that passes, or None if none does.

    - ``balance`` (either plant): rolling mean of the episode *return* (+1
      per step) ``>= 0.95 * max_steps``: 475 of 500 for Gymnasium's
      cart–pole (dt 0.02 s, 10 s), 950 of 1000 at the paper's dt 0.01 s.
    - ``swingup`` / ``swingup_balance`` (acrobot and cart–pole): rolling mean
      of the episode's *maximum verticality* ``> 0.9`` (the paper's switch
      bar: on average the last 20 episodes got above it).

    >>> df = pd.DataFrame({"return": [10.0] * 5 + [500.0] * 30})
    >>> episodes_to_converge(df, "cartpole", "balance", 500)
    24
    """
    df = pd.read_csv(curve) if isinstance(curve, (str, Path)) else curve
    column, bar = convergence_bar(plant_name, task, max_steps)
    if len(df) < window:
        return None
    roll = df[column].astype(float).rolling(window).mean().to_numpy()
    ok = roll >= bar if column == "return" else roll > bar
    hits = np.flatnonzero(ok)
    return int(hits[0]) + 1 if hits.size else None
