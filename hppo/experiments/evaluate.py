"""``hppo evaluate``: run a controller on a task under a disturbance, many episodes at once.

Three layers, usable without Hydra:

- :func:`simulate` steps ``N`` episodes as one :class:`~hppo.envs.core.EpisodeBatch`
  (row ``i`` seeded with ``seed + i``, exactly like the vector env) and
  records what the metrics need;
- :func:`episode_metrics` turns the record into one row per episode;
- :func:`~hppo.reports.tables.summarize` gives mean +- 95 % CI per metric.

:func:`run_evaluate` is the Hydra task on top: config -> objects -> files.

Sampling convention (zero-order hold): sample ``k`` (``t_k = k dt``) holds
the true state ``x_k`` *before* the ``k``-th control step and the input
``u_k`` (and controller mode ``m_k``) applied over ``[t_k, t_k + dt)``.  An
episode that ended after ``L`` steps has states ``x_0 .. x_L`` and inputs
``u_0 .. u_{L-1}``; later samples are NaN.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from gymnasium.utils import seeding
from omegaconf import DictConfig, OmegaConf

from hppo.disturbances import Combined, Disturbance, Impulse
from hppo.envs.core import EpisodeBatch
from hppo.envs.tasks import END_REASONS, Task, TaskSpec
from hppo.experiments import builders
from hppo.plants.base import Plant
from hppo.reports.stats import mean_ci, wilson
from hppo.reports.tables import summarize
from hppo.reports.tables import summary_markdown as to_markdown
from hppo.types import FloatArray

#: all |angle errors| below this count as swung up [deg]
SWINGUP_ANGLE = 20.0
#: recovery tolerance on every angle error after a push [deg]
RECOVERY_TOLERANCE = 0.5
#: a hold needs verticality above this ...
HOLD_VERTICALITY = 0.9
#: ... and every angle error below this [deg]
HOLD_ANGLE = 2.0
OUTPUT_FILES: tuple[str, ...] = ("episodes.csv", "trajectories.csv", "summary.csv", "summary.md")
PLOT_FILES: tuple[str, ...] = ("angles.png", "cart.png", "input.png", "verticality.png")
FLOAT_FORMAT = "%.6g"
UNITS: dict[str, str] = {
    "duration_s": "s",
    "swingup_time_s": "s",
    "rms_angle_error_deg": "deg",
    "late_max_error_deg": "deg",
    "recovery_time_s": "s",
    "recovery_steps": "steps",
    "verticality_score": "1",
    "longest_hold_s": "s",
    "mean_abs_u": "N or N m",
    "rms_u": "N or N m",
    "tv_u_per_s": "(N or N m)/s",
    "max_abs_x": "m",
    "switch_time_s": "s",
    "n_switches": "1",
    "steps": "steps",
    "success_rate": "1",
}


@dataclasses.dataclass
class EvalResult:
    """What :func:`simulate` recorded; ``n`` episodes, ``K = max_steps + 1`` samples.

    Attributes
    ----------
    dt : float
        Control period [s]; ``t = arange(K) * dt``.
    angle_errors : ndarray (n, K, n_angles)
        Wrapped angle errors from upright of the *true* state [rad].
    verticality : ndarray (n, K)
    u : ndarray (n, K)
        Applied input (after the actuator disturbance and saturation) over
        ``[t_k, t_k + dt)``; NaN from sample ``L`` on.
    cart_x : ndarray (n, K) or None
        Cart position [m] (cart–pole only).
    mode : ndarray (n, K)
        Controller mode used for ``u_k`` (NaN where unknown or after the end).
    steps : ndarray (n,) of int
        Episode lengths ``L`` in control steps.
    end_reason : ndarray (n,) of str
    success : ndarray (n,) of bool
    switched : bool
        The controller switches between sub-controllers (has ``n_switches``).
    impulse : (start, end) in s, or None
        The push window, if the disturbance has one.
    states : ndarray (record, K, 4)
        Full true states of the first ``record`` episodes (NaN after the end).
    seeds : ndarray (n,) of int
        Seed of each row (``seed + i``).
    state_names, angle_names : tuple of str
    """

    dt: float
    angle_errors: FloatArray
    verticality: FloatArray
    u: FloatArray
    cart_x: FloatArray | None
    mode: FloatArray
    steps: np.ndarray
    end_reason: np.ndarray
    success: np.ndarray
    switched: bool = False
    impulse: tuple[float, float] | None = None
    states: FloatArray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 4)))
    seeds: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    state_names: tuple[str, ...] = ()
    angle_names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return int(self.verticality.shape[0])

    @property
    def t(self) -> FloatArray:
        return np.arange(self.verticality.shape[1], dtype=np.float64) * self.dt

    @property
    def valid(self) -> np.ndarray:
        """(n, K) True for the samples ``0 .. L`` of each episode."""
        k = np.arange(self.verticality.shape[1])
        return k[None, :] <= np.asarray(self.steps)[:, None]  # type: ignore[no-any-return]


def find_impulse(disturbance: Disturbance) -> tuple[float, float] | None:
    """The push window ``(start, end)`` [s] of an impulse (also inside ``combined``)."""
    parts = disturbance.parts if isinstance(disturbance, Combined) else [disturbance]
    for p in parts:
        if isinstance(p, Impulse):
            return p.start, p.start + p.duration
    return None


def simulate(
    plant: Plant[Any],
    task_spec: TaskSpec,
    disturbance: Disturbance,
    controller: Any,
    *,
    episodes: int,
    seed: int,
    record: int = 3,
    start_states: FloatArray | None = None,
) -> EvalResult:
    """Run ``episodes`` episodes batched and record what the metrics need.

    Row ``i`` draws from ``gymnasium.utils.seeding.np_random(seed + i)``, so
    it reproduces a single :class:`~hppo.envs.env.HppoEnv` reset with
    ``seed=seed + i`` and stepped with the same controller.  The controller
    sees the *measured* observations (sensor noise); the record holds the
    *true* states.  Rows that have ended keep being stepped (their actions
    zeroed) until every row has ended, but nothing after their end is kept.

    Parameters
    ----------
    plant : Plant
        The nominal plant (the controller's model).
    task_spec : TaskSpec
    disturbance : Disturbance
    controller : SB3-style policy
        Anything with ``predict(obs, state, episode_start, deterministic)``;
        a ``mode`` attribute (per row) is recorded when present.
    episodes : int
        Number of episodes ``N >= 1`` (one batch row each).
    seed : int
    record : int
        Full states are kept for the first ``record`` episodes.
    start_states : array_like (4,) or (N, 4), optional
        Start states instead of the task's draw (the disturbance's
        ``reset_rows`` still applies, e.g. ``random_init``).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if record < 0:
        raise ValueError(f"record must be >= 0, got {record}")
    # Every controller's predict returns the normalised input u / limit (a discrete
    # policy's push left/right is -1/+1), so the episodes run on the continuous
    # input: the same physical forces as the discrete action space.
    task = Task(plant, dataclasses.replace(task_spec, action="continuous"))
    batch = EpisodeBatch(plant, task, disturbance, episodes)
    batch.rngs = [seeding.np_random(seed + i)[0] for i in range(episodes)]
    rows = np.arange(episodes)
    batch.reset_rows(rows, None if start_states is None else np.asarray(start_states, float))
    n, T, K = episodes, task.max_steps, task.max_steps + 1
    n_ang = len(plant.angle_index)
    rec = min(record, n)
    err = np.full((n, K, n_ang), np.nan)
    vert = np.full((n, K), np.nan)
    u = np.full((n, K), np.nan)
    mode = np.full((n, K), np.nan)
    states = np.full((rec, K, plant.n_state), np.nan)
    is_cart = plant.name == "cartpole"
    cart_x = np.full((n, K), np.nan) if is_cart else None
    steps = np.full(n, T, dtype=np.int64)
    reason = np.full(n, END_REASONS.index("time_limit"), dtype=np.int64)
    success = np.zeros(n, dtype=bool)
    running = np.ones(n, dtype=bool)
    has_mode = hasattr(controller, "mode")

    def store(k: int, live: np.ndarray) -> None:
        x = batch.x
        err[live, k] = plant.angle_errors(x[live])
        vert[live, k] = plant.verticality(x[live])
        if cart_x is not None:
            cart_x[live, k] = x[live, 0]
        r = live[:rec]
        states[:rec][r, k] = x[:rec][r]

    episode_start = np.ones(n, dtype=bool)
    for k in range(T):
        store(k, running)
        obs = batch.observe()
        with np.errstate(all="ignore"):
            actions, _ = controller.predict(obs, None, episode_start, deterministic=True)
        episode_start = np.zeros(n, dtype=bool)
        if has_mode:
            m = np.asarray(controller.mode, dtype=np.float64).reshape(n)
            mode[running, k] = m[running]
        actions = np.array(actions, copy=True).reshape(n, -1)
        actions[~running] = 0  # ended rows: a valid action (index 0 if discrete), not recorded
        _, terminated, truncated, why, ok = batch.step(actions)
        u[running, k] = batch.u[running]
        ended = running & (terminated | truncated)
        steps[ended] = k + 1
        reason[ended] = why[ended]
        success[ended] = ok[ended]
        running &= ~ended
        if not np.any(running):
            store(k + 1, ended)
            break
        store(k + 1, ended)  # the terminal state of rows that just ended
    else:
        store(T, running)
    return EvalResult(
        dt=plant.dt,
        angle_errors=err,
        verticality=vert,
        u=u,
        cart_x=cart_x,
        mode=mode,
        steps=steps,
        end_reason=np.array([END_REASONS[int(r)] for r in reason]),
        success=success,
        switched=hasattr(controller, "n_switches"),
        impulse=find_impulse(disturbance),
        states=states,
        seeds=seed + np.arange(n, dtype=np.int64),
        state_names=tuple(plant.state_names),
        angle_names=tuple(plant.state_names[i] for i in plant.angle_index),
    )


def _first_true(mask: np.ndarray) -> FloatArray:
    """Index of the first True per row, NaN if none, shape (n,)."""
    any_ = mask.any(axis=1)
    return np.where(any_, mask.argmax(axis=1), np.nan)


def _masked_mean(a: FloatArray, mask: np.ndarray) -> FloatArray:
    cnt = mask.sum(axis=1)
    tot = np.where(mask, a, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)  # type: ignore[no-any-return]


def _longest_run(c: np.ndarray) -> np.ndarray:
    """Length of the longest run of consecutive True per row, shape (n,)."""
    n, K = c.shape
    if K == 0:
        return np.zeros(n, dtype=np.int64)
    idx = np.arange(K)
    last_false = np.maximum.accumulate(np.where(~c, idx, -1), axis=1)
    return (idx - last_false).max(axis=1)  # type: ignore[no-any-return]


def episode_metrics(
    result: EvalResult,
    *,
    balanced_from: str = "auto",
    swingup_angle: float = SWINGUP_ANGLE,
    recovery_tolerance: float = RECOVERY_TOLERANCE,
    hold_verticality: float = HOLD_VERTICALITY,
    hold_angle: float = HOLD_ANGLE,
) -> pd.DataFrame:
    r"""One row per episode with the SPEC's metrics, made precise.

    Samples ``k = 0 .. L`` of an episode of ``L`` steps (see the module
    docstring), ``t_k = k dt``; ``e_{kj}`` the wrapped error of angle ``j``
    from upright, ``v_k`` the verticality.

    Columns
    -------
    success : bool
        The task's ``is_success`` at the episode's end.
    end_reason : str
        ``time_limit``, ``angle_limit``, ``track_limit``, ``swung_up``, ``non_finite``.
    steps, duration_s
        ``L`` and ``L dt`` [s].
    swingup_time_s
        First ``t_k`` with every ``|e_kj| < swingup_angle`` (20 deg); NaN if never.
    switch_time_s, n_switches
        First ``t_k`` whose input came from the balancer (mode 1) and the
        number of mode changes in the episode, for switching controllers;
        NaN and 0 for the others.
    rms_angle_error_deg
        :math:`\sqrt{\mathrm{mean}_{k \ge b, j}\, e_{kj}^2}` over the
        *balanced part* ``k = b .. L``: ``b`` = the switch sample for switching
        controllers, the swing-up sample otherwise, 0 for the ``balance`` task
        (``balanced_from="start"``); NaN if there is no balanced part.
    late_max_error_deg
        Max ``|e_kj|`` over the second half of the episode, ``k >= L / 2``
        (after 5 s of a 10 s episode): how well it holds once settled.
    verticality_score
        Mean ``v_k`` over the balanced part.
    longest_hold_s
        ``(m - 1) dt`` for the longest run of ``m`` consecutive samples with
        ``v_k > hold_verticality`` (0.9) and every ``|e_kj| < hold_angle``
        (2 deg); 0 if no sample qualifies.
    recovery_steps, recovery_time_s
        With a push only (NaN otherwise): ``r - p`` steps (times dt) where
        ``p`` is the first sample at or after the end of the pulse and ``r >= p``
        the first sample from which every ``|e_kj| < recovery_tolerance``
        (0.5 deg) holds until the episode's end; NaN if never (or the episode
        ended before the pulse did).
    mean_abs_u, rms_u
        Mean ``|u_k|`` and RMS ``u_k`` over ``k = 0 .. L-1`` [N or N m].
    tv_u_per_s
        Total variation :math:`\sum_k |u_{k+1} - u_k|` divided by ``L dt``.
    max_abs_x
        Max ``|x_k|`` of the cart [m]; NaN for the acrobot.

    Parameters
    ----------
    result : EvalResult
    balanced_from : {"auto", "start", "switch", "swingup"}
        Where the balanced part starts: ``auto`` = ``switch`` for switching
        controllers, else ``swingup``; ``run_evaluate`` passes ``start`` for
        the ``balance`` task.
    """
    if balanced_from not in ("auto", "start", "switch", "swingup"):
        raise ValueError(
            f"balanced_from must be auto, start, switch or swingup, got {balanced_from!r}"
        )
    n, K = result.verticality.shape
    dt = result.dt
    valid = result.valid
    k_idx = np.arange(K)[None, :]
    steps = np.asarray(result.steps, dtype=np.int64)
    abs_deg = np.rad2deg(np.abs(result.angle_errors))  # (n, K, a), NaN after the end
    with np.errstate(invalid="ignore"):
        swung = np.all(abs_deg < swingup_angle, axis=2) & valid
    swing_k = _first_true(swung)

    mode = result.mode
    with np.errstate(invalid="ignore"):
        bal_mode = (mode >= 1) & valid & (k_idx < steps[:, None])
    if result.switched:
        switch_k = _first_true(bal_mode)
        m = np.where(np.isfinite(mode) & (k_idx < steps[:, None]), mode, np.nan)
        prev = np.concatenate([np.zeros((n, 1)), m[:, :-1]], axis=1)
        prev = np.where(np.isfinite(prev), prev, 0.0)
        changes = np.isfinite(m) & (m != prev)
        n_switches = changes.sum(axis=1).astype(np.float64)
    else:
        switch_k = np.full(n, np.nan)
        n_switches = np.zeros(n)

    how = balanced_from
    if how == "auto":
        how = "switch" if result.switched else "swingup"
    b = {"start": np.zeros(n), "switch": switch_k, "swingup": swing_k}[how]
    with np.errstate(invalid="ignore"):
        bal = valid & np.isfinite(b)[:, None] & (k_idx >= np.nan_to_num(b, nan=K)[:, None])
    sq = np.where(bal[:, :, None], result.angle_errors, 0.0) ** 2
    cnt = bal.sum(axis=1) * result.angle_errors.shape[2]
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(cnt > 0, np.sqrt(sq.sum(axis=(1, 2)) / np.maximum(cnt, 1)), np.nan)
    rms_deg = np.rad2deg(rms)
    v_score = _masked_mean(result.verticality, bal)
    late = valid & (k_idx >= (steps / 2.0)[:, None])
    late_max = np.where(late[:, :, None], abs_deg, -np.inf).max(axis=(1, 2))
    late_max = np.where(np.isfinite(late_max), late_max, np.nan)

    with np.errstate(invalid="ignore"):
        hold = (result.verticality > hold_verticality) & np.all(abs_deg < hold_angle, axis=2)
    run = _longest_run(hold & valid)
    longest = np.where(run > 0, (run - 1) * dt, 0.0)

    rec_steps = np.full(n, np.nan)
    if result.impulse is not None:
        p = math.ceil(result.impulse[1] / dt - 1e-9)
        with np.errstate(invalid="ignore"):
            within = np.all(abs_deg < recovery_tolerance, axis=2)
        ok = within | ~valid
        stays = np.flip(np.cumprod(np.flip(ok, axis=1), axis=1), axis=1).astype(bool)
        cand = stays & valid & (k_idx >= p)
        r = _first_true(cand)
        rec_steps = np.where(steps >= p, r - p, np.nan)

    u_valid = k_idx < steps[:, None]
    u = np.where(u_valid, result.u, 0.0)
    nu = u_valid.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_abs_u = np.where(nu > 0, np.abs(u).sum(axis=1) / np.maximum(nu, 1), np.nan)
        rms_u = np.where(nu > 0, np.sqrt((u**2).sum(axis=1) / np.maximum(nu, 1)), np.nan)
        du = np.abs(np.diff(u, axis=1)) * (u_valid[:, 1:] & u_valid[:, :-1])
        tv = np.where(nu > 0, du.sum(axis=1) / np.maximum(steps * dt, 1e-300), np.nan)
    if result.cart_x is not None:
        max_x = np.where(valid, np.abs(np.nan_to_num(result.cart_x)), 0.0).max(axis=1)
    else:
        max_x = np.full(n, np.nan)

    return pd.DataFrame(
        {
            "success": np.asarray(result.success, dtype=bool),
            "end_reason": np.asarray(result.end_reason, dtype=str),
            "steps": steps,
            "duration_s": steps * dt,
            "swingup_time_s": swing_k * dt,
            "switch_time_s": switch_k * dt,
            "n_switches": n_switches,
            "rms_angle_error_deg": rms_deg,
            "late_max_error_deg": late_max,
            "verticality_score": v_score,
            "longest_hold_s": longest,
            "recovery_steps": rec_steps,
            "recovery_time_s": rec_steps * dt,
            "mean_abs_u": mean_abs_u,
            "rms_u": rms_u,
            "tv_u_per_s": tv,
            "max_abs_x": max_x,
        }
    )


def trajectory_table(result: EvalResult) -> pd.DataFrame:
    """Tidy per-step table of the recorded episodes: ``episode, step, t``, the
    true state channels, angle errors [deg] (``<angle>_error_deg``), ``u``,
    ``verticality`` and ``mode``."""
    frames = []
    rec = result.states.shape[0]
    for i in range(rec):
        L = int(result.steps[i])
        k = np.arange(L + 1)
        d: dict[str, Any] = {"episode": i, "step": k, "t": k * result.dt}
        for j, nm in enumerate(result.state_names):
            d[nm] = result.states[i, : L + 1, j]
        for j, nm in enumerate(result.angle_names):
            d[f"{nm}_error_deg"] = np.rad2deg(result.angle_errors[i, : L + 1, j])
        d["u"] = result.u[i, : L + 1]
        d["verticality"] = result.verticality[i, : L + 1]
        d["mode"] = result.mode[i, : L + 1]
        frames.append(pd.DataFrame(d))
    if not frames:
        cols = ["episode", "step", "t", *result.state_names]
        cols += [f"{a}_error_deg" for a in result.angle_names] + ["u", "verticality", "mode"]
        return pd.DataFrame(columns=cols)
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- Hydra task
def controller_label(cfg: Any) -> str:
    """``smc_paper`` for the paper's SMC variant, else the controller's name."""
    name = str(cfg.name)
    variant = cfg.get("variant") if hasattr(cfg, "get") else None
    return f"{name}_{variant}" if variant not in (None, "designed") else name


def build_evaluation(cfg: DictConfig) -> tuple[Plant[Any], TaskSpec, Disturbance, Any]:
    """Plant, task, disturbance and controller of an ``evaluate`` config, checked.

    Raises :class:`~hppo.experiments.builders.ConfigError` when the controller
    cannot drive the task (e.g. a classical controller on discrete actions)
    or PPO/hybrid lack ``hppo.rl`` or a model.
    """
    plant = builders.build_plant(cfg.plant)
    spec = builders.build_task(cfg.task)
    disturbance = builders.build_disturbance(cfg.disturbance)
    name = str(cfg.controller.name)
    if name in ("ppo", "hybrid"):
        from hppo.rl.policy import load_controller

        model = cfg.get("model") or cfg.controller.get("model")
        if model is None:
            raise builders.ConfigError(
                f"controller {name} needs a trained model: model=<path to .zip or run folder>"
            )
        controller = load_controller(plant, spec, cfg.controller, Path(str(model)))
    else:
        controller = builders.build_controller(plant, cfg.controller, action=spec.action)
    kinds = getattr(controller, "action_kinds", None)
    if kinds is not None and spec.action not in kinds:
        raise builders.ConfigError(
            f"controller {name!r} drives {list(kinds)} action spaces, not task.action="
            f"{spec.action!r}"
        )
    return plant, spec, disturbance, controller


def _run_id(cfg: DictConfig) -> str:
    """A deterministic id of the resolved config (no timestamp): ``evaluate-<8 hex>``."""
    d = {k: cfg[k] for k in cfg if k != "hydra"}
    text = OmegaConf.to_yaml(OmegaConf.create(d), resolve=True, sort_keys=True)
    return "evaluate-" + hashlib.sha1(text.encode()).hexdigest()[:8]


def write_csv(df: pd.DataFrame, path: Path) -> None:
    """Deterministic CSV: no index, ``%.6g`` floats, ``\\n`` line ends, exclusive create."""
    with open(path, "x", newline="") as f:
        df.to_csv(f, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")


def _command(command: str | None) -> str:
    from hppo.experiments.runs import command_line

    return command if command is not None else command_line()


def _describe(obj: Any) -> str:
    d = getattr(obj, "describe", None)
    return str(d()) if callable(d) else type(obj).__name__


def _write_plots(run_dir: Path, traj: pd.DataFrame, df: pd.DataFrame, plant: Plant[Any],
                 title: str) -> list[Path]:  # fmt: skip
    from hppo.reports.figures import plot_time_series

    if traj.empty:
        return []
    switch = dict(zip(df["episode"].astype(int), df["switch_time_s"].astype(float)))
    angles = [c for c in traj.columns if c.endswith("_error_deg")]
    out = [
        plot_time_series(traj, angles, [f"{c[: -len('_error_deg')]} − upright [deg]"
                                        for c in angles], run_dir / "angles.png",
                         title=title, switch_times=switch, reference=[0.0] * len(angles)),
        plot_time_series(traj, ["u"], [f"{plant.input_name} [{plant.input_unit}]"],
                         run_dir / "input.png", title=title, switch_times=switch),
        plot_time_series(traj, ["verticality"], ["verticality [1]"],
                         run_dir / "verticality.png", title=title, switch_times=switch,
                         reference=[HOLD_VERTICALITY]),
    ]  # fmt: skip
    if plant.name == "cartpole":
        lim = float(getattr(plant, "track_limit", np.nan))
        out.append(plot_time_series(traj, ["x"], [f"cart position [m] (track ±{lim:g} m)"],
                                    run_dir / "cart.png", title=title, switch_times=switch,
                                    reference=[0.0]))  # fmt: skip
    return out


def run_evaluate(cfg: DictConfig, run_dir: Path, command: str | None = None) -> dict[str, Any]:
    """The ``hppo evaluate`` task: simulate, write CSVs, summary and plots into ``run_dir``.

    Files (never overwritten: fails before simulating if any exists):
    ``episodes.csv`` (one row per episode: ``run, plant, preset, task,
    controller, scenario, seed, episode`` + :func:`episode_metrics`),
    ``trajectories.csv`` (per step of the first ``experiment.trajectories``
    episodes), ``summary.csv`` and ``summary.md`` (mean +- 95 % CI, with the
    command line and the plant's settings) and, if ``plots``, ``angles.png``,
    ``cart.png`` (cart–pole), ``input.png``, ``verticality.png``.

    Returns the headline figures: ``success_rate`` with ``success_ci``, and the
    mean of every metric.
    """
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    run_dir = Path(run_dir)
    files = list(OUTPUT_FILES) + (list(PLOT_FILES) if cfg.get("plots", True) else [])
    existing = [f for f in files if (run_dir / f).exists()]
    if existing:
        raise FileExistsError(
            f"{run_dir} already holds {existing}; evaluate never overwrites, use a new folder"
        )
    episodes = cfg.get("episodes")
    episodes = int(cfg.experiment.episodes if episodes is None else episodes)
    if episodes < 1:
        raise builders.ConfigError(f"episodes must be >= 1, got {episodes}")
    plant, spec, disturbance, controller = build_evaluation(cfg)
    seed = int(cfg.seed)
    result = simulate(plant, spec, disturbance, controller, episodes=episodes, seed=seed,
                      record=int(cfg.experiment.trajectories))  # fmt: skip
    metrics = episode_metrics(result, balanced_from="start" if spec.name == "balance" else "auto")
    run_id = _run_id(cfg)
    ctrl = controller_label(cfg.controller)
    ids: dict[str, Any] = {
        "run": run_id,
        "plant": plant.name,
        "preset": str(plant.preset),
        "task": spec.name,
        "controller": ctrl,
        "scenario": disturbance.name,
        "seed": result.seeds,
        "episode": np.arange(episodes),
    }
    df = pd.concat([pd.DataFrame(ids), metrics], axis=1)
    traj = trajectory_table(result)
    for j, k in enumerate(("run", "controller", "scenario")):
        traj.insert(j, k, ids[k])
    if not traj.empty:
        traj.insert(list(traj.columns).index("episode") + 1, "seed", seed + traj["episode"])
    summary = summarize(df)

    run_dir.mkdir(parents=True, exist_ok=True)
    for name, table in (("episodes", df), ("trajectories", traj), ("summary", summary)):
        write_csv(table, run_dir / f"{name}.csv")

    cmd = _command(command)
    title = f"{plant.name} ({plant.preset}) · {spec.name} · {ctrl} · {disturbance.name}"
    desc = plant.describe()
    limits = f"|u| ≤ {plant.input_limit:g} {plant.input_unit}"
    if plant.name == "cartpole":
        limits += f", |x| ≤ {float(getattr(plant, 'track_limit', np.nan)):g} m"
    if plant.velocity_limit:
        limits += f", rate limits {list(plant.velocity_limit)} rad/s"
    bar = ""
    if spec.name == "swingup_balance":
        bar = f", success = every angle error < {spec.success_angle:g}° over the last "
        bar += f"{spec.hold_window:g} s"
    md = [
        f"# Evaluation: {title}",
        "",
        f"Command: `{cmd}`",
        "",
        f"- run: `{run_id}` ({run_dir})",
        f"- plant: {plant.name}, preset `{plant.preset}`, dt = {plant.dt:g} s, "
        f"{plant.integrator} × {plant.substeps}, limits: {limits}",
        f"- plant parameters: {desc['params']}",
        f"- task: {spec.name}, {spec.action} actions, {spec.episode_time:g} s{bar}",
        f"- controller: {ctrl} — {_describe(controller)}",
        f"- disturbance: {_describe(disturbance)}",
        f"- episodes: {episodes}, seeds {seed} … {seed + episodes - 1}",
        "",
        "Mean ± half-width of the 95 % CI (Student t over episodes; success rate: Wilson).",
        "",
        to_markdown(summary, UNITS),
        "Metric definitions: see `hppo.experiments.evaluate.episode_metrics`.",
        "",
    ]
    (run_dir / "summary.md").write_text("\n".join(md))
    if cfg.get("plots", True):
        _write_plots(run_dir, traj, df, plant, title)

    print(title)
    print(f"{episodes} episodes, seed {seed}; command: {cmd}")
    for _, r in summary.iterrows():
        m, lo, hi = float(r["mean"]), float(r["ci_low"]), float(r["ci_high"])
        ci = f"[{lo:.4g}, {hi:.4g}]" if np.isfinite(lo) else "[n/a]"
        print(f"  {r['metric']:<22} {m:>10.4g}  95% CI {ci}  (n={int(r['n'])})")
    print(f"written to {run_dir}")

    n_ok = int(df["success"].sum())
    out: dict[str, Any] = {
        "run_dir": str(run_dir),
        "run": run_id,
        "episodes": episodes,
        "success_rate": n_ok / episodes,
        "success_ci": wilson(n_ok, episodes),
    }
    for c in metrics.columns:
        if c not in ("success", "end_reason"):
            out[c] = mean_ci(metrics[c].to_numpy(dtype=np.float64))[0]
    out["end_reasons"] = {str(a): int(b) for a, b in df["end_reason"].value_counts().items()}
    return out
