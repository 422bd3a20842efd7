r"""RealAIGym's published scores: the robustness board's rule and the performance score.

Both re-implement the ``double_pendulum`` package's own scoring (not its code):

- **Robustness** (``analysis/benchmark_scores.py``, robustness v2): a category's score is
  the fraction of its *units* that pass.  In the two noise categories a unit is a level
  and passes when more than half (:data:`LEVEL_PASS`) of its repeats succeed; elsewhere a
  unit is a run.  The overall score is the mean of the six category scores.
  :func:`scores` also keeps the fraction of all runs that succeed (``fraction``), the
  figure earlier releases printed.
- **Comparability** (:func:`board_differences`): a score is the board's figure only on the
  published protocol (all six categories at their published sizes, from hanging, the
  ``test`` split), on the board's plant (``realaigym``: design C.1 / model 1.0, dt
  0.002 s, RK4, 6 N m) and with the controller fixed across every run (an estimator, if
  any, designed once and declared part of the controller).
- **Performance** (``analysis/leaderboard.py``, ``score_version="v2"``, as the acrobot and
  pendubot ``simulation_v2`` boards call it): one 10 s run from hanging on the nominal
  plant, and

  .. math::

      S = s\,\Big(1 - \frac{1}{5}\sum_i \tanh\big(\pi\,c_i / n_i\big)\Big)

  over the swing-up time, the energy, the torque cost, the torque smoothness and the
  velocity cost (:data:`PERFORMANCE_NORMS`: ``n_i``), ``s`` = 1 when the tip ends above
  0.9 of the full length and stays there.  Their formula has the ``pi`` inside the
  ``tanh``; the criteria are computed on their trajectory file's rows: the state before
  each control period and the torque applied over it.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from hppo.types import FloatArray

if TYPE_CHECKING:
    import pandas as pd

    from hppo.evaluation.protocol import Protocol
    from hppo.plants.base import Plant

#: the categories scored per level (their repeats decide a level), as the board does
NOISE_CATEGORIES: tuple[str, ...] = ("velocity_noise", "torque_noise")
#: a noise level passes when more than this fraction of its repeats succeed
LEVEL_PASS = 0.5
#: the plants with a RealAIGym board, and the preset that is the board's robot
BOARD_PLANTS: tuple[str, ...] = ("acrobot", "pendubot")
BOARD_PRESET = "realaigym"


#: the columns that name a unit of :func:`units` within its category (``seed``: its row's
#: seed, a level's first), so units pair only across runs of the same rows
UNIT_KEYS: tuple[str, ...] = ("parameter", "level_index", "repeat", "seed")


def units(runs: pd.DataFrame) -> pd.DataFrame:
    """The units the board's rule counts: ``category``, :data:`UNIT_KEYS`, ``passed``.

    A level of :data:`NOISE_CATEGORIES` (``repeat`` -1, ``seed`` its first row's; it passes
    when more than :data:`LEVEL_PASS` of its repeats succeed), a run elsewhere.  A
    category's score is the mean of its units' ``passed``; two controllers run on the same
    protocol and seed have the same units, so their scores can be compared unit by unit
    (``hppo report``); runs of other seeds or splits have other units.
    """
    import pandas as pd

    frames = []
    for cat, g in runs.groupby("category", sort=False):
        g = g.assign(passed=g["success"].astype(bool))
        keys = [k for k in UNIT_KEYS if k in g]
        if cat in NOISE_CATEGORIES:
            level = [k for k in keys if k not in ("repeat", "seed")]
            first = {"seed": ("seed", "min")} if "seed" in g else {}
            agg = {"passed": ("passed", "mean"), **first}
            u = g.groupby(level, sort=False).agg(**agg).reset_index()
            u["repeat"], u["passed"] = -1, u["passed"] > LEVEL_PASS
        else:
            u = g[[*keys, "passed"]]
        frames.append(u.assign(category=cat).reindex(columns=["category", *UNIT_KEYS, "passed"]))
    return pd.concat(frames, ignore_index=True)


def scores(runs: pd.DataFrame) -> pd.DataFrame:
    """Per category: runs, successes, ``fraction`` of runs, ``unit``, units, ``passed``, ``score``.

    ``units``/``passed``: levels for :data:`NOISE_CATEGORIES` (a level passes when more than
    half of its repeats succeed), runs elsewhere (``unit`` says which; :func:`units`);
    ``score = passed / units``.  Then an ``overall`` row: the mean of the category scores
    (the board's score) and of their fractions.
    """
    import pandas as pd

    per_unit = units(runs)
    rows = []
    for cat, g in runs.groupby("category", sort=False):
        succ = g["success"].astype(bool)
        u = per_unit.loc[per_unit["category"] == cat, "passed"]
        unit = "levels" if cat in NOISE_CATEGORIES else "runs"
        n, passed = len(u), int(u.sum())
        rows.append({"category": cat, "runs": len(g), "successes": int(succ.sum()),
                     "fraction": float(succ.mean()), "unit": unit, "units": n,
                     "passed": passed, "score": passed / n})  # fmt: skip
    out = pd.DataFrame(rows)
    overall = {"category": "overall", "runs": int(out["runs"].sum()),
               "successes": int(out["successes"].sum()),
               "fraction": float(out["fraction"].mean()), "unit": "",
               "units": int(out["units"].sum()),
               "passed": int(out["passed"].sum()), "score": float(out["score"].mean())}  # fmt: skip
    return pd.concat([out, pd.DataFrame([overall])], ignore_index=True)


def board_differences(protocol: Protocol, plant: Plant[Any],
                      estimator: dict[str, Any] | None = None) -> list[str]:  # fmt: skip
    """Why a score on ``protocol`` and ``plant`` is not the board's figure (empty: it is).

    ``estimator``: the estimator as designed for each category (``{category: describe()}``,
    :func:`hppo.evaluation.protocol.run_protocol`'s ``attrs["estimators"]``); empty or None
    when the controller saw the measurements.
    """
    from hppo.evaluation.protocol import Protocol

    out = []
    published = Protocol()
    for f in dataclasses.fields(Protocol):
        ours, theirs = getattr(protocol, f.name), getattr(published, f.name)
        if f.name == "split":
            if ours != theirs:
                out.append(f"protocol.split={ours} (its seeds and levels are not the board's)")
        elif not _same(ours, theirs):
            out.append(f"protocol.{f.name}={_text(ours)} (the board's {_text(theirs)})")
    out += plant_differences(plant)
    designs = {repr(sorted(d.items())) for d in (estimator or {}).values()}
    if len(designs) > 1:
        out.append("the estimator was designed differently per category (the controller must be "
                   "fixed across every run)")  # fmt: skip
    return out


def plant_differences(plant: Plant[Any]) -> list[str]:
    """Why ``plant`` is not the board's robot (empty: it is): the plant, preset or settings."""
    if plant.name not in BOARD_PLANTS:
        return [f"plant {plant.name} (the boards are the acrobot's and the pendubot's)"]
    if str(plant.preset) != BOARD_PRESET:
        return [f"plant.preset={plant.preset} (the board's robot is {BOARD_PRESET})"]
    ref = type(plant).from_preset(BOARD_PRESET).describe()  # type: ignore[attr-defined]
    mine = plant.describe()
    diff = [k for k in ("dt", "integrator", "substeps", "input_limit") if mine[k] != ref[k]]
    diff += [f"plant.{k}" for k, v in mine["params"].items()
             if not np.isclose(v, ref["params"][k], rtol=1e-12, atol=0.0)]  # fmt: skip
    if diff:
        return [f"{', '.join(diff)} differ from the board's robot (design C.1 / model 1.0)"]
    return []


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, tuple | list) or isinstance(b, tuple | list):
        a, b = tuple(np.atleast_1d(a)), tuple(np.atleast_1d(b))
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return bool(np.isclose(float(a), float(b), rtol=1e-12, atol=0.0))


def _text(v: Any) -> str:
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_text(x) for x in v) + "]"
    return f"{v:g}" if isinstance(v, float) else str(v)


# ----------------------------------------------------------------------------- performance

#: the performance score's criteria and normalisations ``n_i`` (weights 1; the acrobot and
#: pendubot ``simulation_v2`` boards): swing-up time [s], energy [J], torque cost
#: [N^2 m^2 s], torque smoothness [N m] and velocity cost [rad^2/s]
PERFORMANCE_NORMS: dict[str, float] = {
    "swingup_time": 20.0,
    "energy": 60.0,
    "torque_cost": 20.0,
    "torque_smoothness": 0.1,
    "velocity_cost": 400.0,
}
#: swung up: the tip above this fraction of the two links' length
TIP_HEIGHT = 0.9
#: the performance run's length [s] and start (hanging)
PERFORMANCE_DURATION = 10.0
#: the validation split's performance (to choose on; the board's single run from exactly
#: hanging is the test): this many runs, each channel started U(-spread, spread) off
#: hanging [rad, rad/s], seeded as the split's protocol rows
VALIDATION_PERFORMANCE: dict[str, Any] = {"runs": 10, "spread": 0.02}


def tip_height(plant: Plant[Any], x: FloatArray) -> FloatArray:
    """Height of the second link's tip above the shoulder [m], (n,) for states (n, 4)."""
    p = plant.params
    x = np.atleast_2d(x)
    l1, l2 = float(p.link_length_1), float(p.link_length_2)  # type: ignore[attr-defined]
    return -l1 * np.cos(x[:, 0]) - l2 * np.cos(x[:, 0] + x[:, 1])  # type: ignore[no-any-return]


def performance_criteria(plant: Plant[Any], x: FloatArray, u: FloatArray, dt: float,
                         duration: float = PERFORMANCE_DURATION) -> dict[str, float]:  # fmt: skip
    """The performance score's criteria, its success and score, of one run.

    ``x`` (N, 4): the state before each control period; ``u`` (N,): the torque applied over
    it, on the plant's actuated joint (the other joint's torque is 0).  As the board's
    functions on its trajectory file: sums over the first ``N - 1`` periods; swung up when
    the tip is above :data:`TIP_HEIGHT` of the length at the second-to-last sample and has
    been since the swing-up time, which must come before the last sample; a run shorter
    than 99 % of ``duration`` (it diverged) is not swung up.
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    n = len(x)
    t = dt * np.arange(n)
    p = plant.params
    length = float(p.link_length_1) + float(p.link_length_2)  # type: ignore[attr-defined]
    up = tip_height(plant, x) > TIP_HEIGHT * length if n else np.zeros(0, dtype=bool)
    if n < 3 or t[-1] < 0.99 * duration or not np.all(np.isfinite(x)):
        time = np.inf
    elif not up[n - 2]:
        time = t[-1]
    else:
        down = np.flatnonzero(~up[1 : n - 1])  # the board's loop: from n-2 down to 1
        time = t[down[-1] + 2] if len(down) else t[1]
    success = bool(np.isfinite(time) and time < t[-1])
    joint = int(plant.input_joint)  # type: ignore[attr-defined]  # the double pendulums'
    dtk = np.diff(t)
    crit = {
        "swingup_time": float(time),
        "energy": float(np.sum(np.abs(np.diff(x[:, joint]) * u[:-1]))) if n > 1 else 0.0,
        "torque_cost": float(np.sum(u[:-1] ** 2 * dtk)),
        "torque_smoothness": float(np.std(np.diff(u))) if n > 1 else 0.0,
        "velocity_cost": float(np.sum((x[:-1, 2] ** 2 + x[:-1, 3] ** 2) * dtk)),
    }
    penalty = np.mean([np.tanh(np.pi * crit[k] / v) for k, v in PERFORMANCE_NORMS.items()])
    crit["success"] = float(success)
    crit["score"] = float(success) * (1.0 - float(penalty)) if success else 0.0
    return crit


def swingup_work(plant: Plant[Any]) -> float:
    """The least work [J] a swing-up does: the potential energy from hanging to upright."""
    up, down = plant.upright, plant.hanging  # type: ignore[attr-defined]
    return float(plant.potential(up)[0] - plant.potential(down)[0])  # type: ignore[attr-defined]


def performance_ceiling(plant: Plant[Any], smoothness: float) -> float:
    r"""The highest performance score any swing-up of ``plant`` can reach at ``smoothness``.

    ``smoothness``: the run's torque smoothness [N m].  From hanging to upright at rest on
    the nominal (frictionless) plant the motor does the work ``W`` (:func:`swingup_work`),
    so the energy criterion (``sum |dq u|`` on the actuated joint) is at least ``W``;
    by Cauchy-Schwarz, ``W^2 <= (int u^2 dt) (int qdot_j^2 dt)``, so the torque cost times
    the velocity cost is at least ``W^2``; the swing-up time's term is at least 0.  Hence

    .. math::

        S \le 1 - \frac{1}{5}\Big(\tanh\frac{\pi s}{n_s} + \tanh\frac{\pi W}{n_E}
            + \min_{T > 0}\big[\tanh\frac{\pi T}{n_T} + \tanh\frac{\pi W^2}{T n_V}\big]\Big)

    (up to the sampling of the sums).  :func:`performance_criteria` of a swing-up obeys it.
    """
    n = PERFORMANCE_NORMS
    work = swingup_work(plant)
    cost = np.geomspace(1e-4, 1e4, 20_001) * work  # torque costs [N^2 m^2 s]
    pair = np.tanh(np.pi * cost / n["torque_cost"])
    pair += np.tanh(np.pi * work**2 / (cost * n["velocity_cost"]))
    penalty = (np.tanh(np.pi * float(smoothness) / n["torque_smoothness"])
               + np.tanh(np.pi * work / n["energy"]) + float(pair.min()))  # fmt: skip
    return float(1.0 - penalty / 5.0)


def run_performance(plant: Plant[Any], controller: Any, estimator: Any = None,
                    duration: float = PERFORMANCE_DURATION, *, runs: int = 1,
                    spread: float = 0.0, seed: int = 0) -> dict[str, float]:  # fmt: skip
    """The performance board's run: ``duration`` s from hanging on the nominal ``plant``.

    ``estimator``: between the sensor and ``controller`` (None: the state); nothing
    disturbs the run.  Returns :func:`performance_criteria` of it.

    ``runs`` > 1 with ``spread`` > 0 (the validation split's, :data:`VALIDATION_PERFORMANCE`):
    that many runs, row ``i`` started ``U(-spread, spread)`` off hanging on every channel
    from ``seeding.np_random(seed + i)``; then each criterion is the mean over the runs
    that swung up (NaN if none did), ``success`` the fraction that did, ``score`` the mean
    score, ``runs`` their number and ``spread`` theirs.
    """
    from hppo.disturbances import Disturbance
    from hppo.envs.rollout import Trajectory, evaluation_batch, run_episodes, seed_rows
    from hppo.task_spec import TaskSpec
    from hppo.validation import count

    runs = count("performance runs", runs)
    if not 0 <= spread < np.inf or (runs > 1) != (spread > 0):
        raise ValueError(f"performance runs {runs} with start spread {spread}: one run from "
                         "hanging, or several with a spread > 0")  # fmt: skip
    spec = TaskSpec(name="swingup_balance", duration=duration, hold_window=duration,
                    start_spread=float(spread))  # fmt: skip
    batch = evaluation_batch(plant, spec, Disturbance(), runs, estimator)
    seed_rows(batch, int(seed), None if spread > 0 else np.zeros(4))
    steps = batch.task.max_steps
    traj = Trajectory.empty(runs, steps)
    ends = run_episodes(batch, controller, steps, trajectory=traj)
    each = [performance_criteria(plant, traj.x[i, :k], traj.u[i, :k], plant.dt, duration)
            for i, k in enumerate(ends.steps.astype(int))]  # fmt: skip
    if runs == 1:
        return each[0]
    up = [c for c in each if c["success"]]
    out = {k: float(np.mean([c[k] for c in up])) if up else float("nan")
           for k in PERFORMANCE_NORMS}  # fmt: skip
    out["success"] = float(np.mean([c["success"] for c in each]))
    out["score"] = float(np.mean([c["score"] for c in each]))
    out["runs"], out["spread"] = float(runs), float(spread)
    return out
