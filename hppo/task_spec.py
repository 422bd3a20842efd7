"""The settings of a task (:class:`TaskSpec`) and the names the compiled task code indexes.

Kept apart from :mod:`hppo.envs.tasks` (which re-exports every name here) so that a
task's settings are built and checked with numpy only: the task's compiled per-step
code (numba) is imported when an episode runs, and this module is outside the
:mod:`hppo.envs` package, whose import registers the Gymnasium ids (imports gymnasium).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

TASKS: tuple[str, ...] = ("balance", "swingup", "swingup_balance")
ACTIONS: tuple[str, ...] = ("continuous", "discrete")
#: Why an episode ended; index into this tuple is stored per row (0 = still running).
END_REASONS: tuple[str, ...] = (
    "running",
    "time_limit",
    "angle_limit",
    "track_limit",
    "swung_up",
    "diverged",
)
#: task kinds and end reasons by name, for the compiled code
BALANCE = TASKS.index("balance")
SWINGUP = TASKS.index("swingup")
SWINGUP_BALANCE = TASKS.index("swingup_balance")
RUNNING = END_REASONS.index("running")
TIME_LIMIT = END_REASONS.index("time_limit")
ANGLE_LIMIT = END_REASONS.index("angle_limit")
TRACK_LIMIT = END_REASONS.index("track_limit")
SWUNG_UP = END_REASONS.index("swung_up")
DIVERGED = END_REASONS.index("diverged")
#: a state channel beyond this in magnitude (or not finite) ends the episode ``diverged``
DIVERGENCE_BOUND = 1e6
_DEFAULT_DURATION = {"balance": 10.0, "swingup": 10.0, "swingup_balance": 20.0}


#: the longest episode [s] (more than a day of control periods: its step count overflows)
MAX_DURATION = 1e5
#: the widest start spread: U(-10, 10) on each channel already starts anywhere
MAX_START_SPREAD = 10.0


#: the swing-up reward's effort weight per plant when the task sets none (else 0).  The
#: pendubot's 2 (both presets) was chosen on the robustness protocol's validation split on
#: the realaigym preset, by the mean over four training seeds against 1 (the candidates and
#: their scores: benchmarks/README.md); the acrobot keeps eq. 15 as published.
PLANT_EFFORT_WEIGHT: dict[str, float] = {"pendubot": 2.0}


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """Settings of a task (SI units, angles in degrees for readability)."""

    name: Literal["balance", "swingup", "swingup_balance"] = "swingup_balance"
    action: Literal["continuous", "discrete"] = "continuous"
    #: episode length [s]; None = 10 s (balance, swingup) or 20 s (swingup_balance)
    duration: float | None = None
    #: swingup_balance: success window at the end of the episode [s]
    hold_window: float = 10.0
    #: swingup_balance: every angle error must stay below this in the window [deg]
    success_angle: float = 2.0
    #: balance: the episode ends when an angle error exceeds this [deg]
    angle_limit: float = 12.0
    #: half-width of the uniform spread of the start state around upright/hanging
    start_spread: float = 0.05
    #: swingup: success (and end) when the verticality reaches this
    swingup_verticality: float = 0.95
    #: acrobot reward weights a1..a4 (paper eq. 15, sign fixed)
    acrobot_weights: tuple[float, float, float, float] = (1.0, 0.05, 0.001, 0.001)
    #: acrobot and pendubot swing-up reward: minus this times ``(u / u_max)^2`` per period
    #: (ours; the cart-pole's is ``cartpole_weights[2]``), >= 0; None: the plant's
    #: (:data:`PLANT_EFFORT_WEIGHT`, else 0: eq. 15 as published)
    acrobot_effort_weight: float | None = None
    #: cart-pole swing-up reward weights (position, rate, effort)
    cartpole_weights: tuple[float, float, float] = (0.1, 0.001, 0.001)
    #: bonus per step when the first link / pole is within 5 deg of upright
    upright_bonus: float = 0.1
    #: swing-up rewards: each rate's penalty counts the rate up to this [rad/s] (> 0;
    #: None, the default: no cap, as published), so a runaway episode (a joint spun up by
    #: negative friction) costs a bounded amount
    rate_cap: float | None = None

    def __post_init__(self) -> None:
        """Check the name, action, duration, hold window, angles, spread and verticality.

        Each bad one raises a one-line ValueError naming it.
        """
        if self.name not in TASKS:
            raise ValueError(f"unknown task {self.name!r}; choose one of {list(TASKS)}")
        if self.action not in ACTIONS:
            raise ValueError(f"task action must be one of {list(ACTIONS)}, got {self.action!r}")
        if self.duration is not None and not 0 < self.duration < np.inf:
            raise ValueError(f"task duration must be > 0 s and finite, got {self.duration}")
        if self.duration is not None and self.duration > MAX_DURATION:
            raise ValueError(f"task duration must be at most {MAX_DURATION:g} s (an episode), "
                             f"got {self.duration}")  # fmt: skip
        if not 0 < self.hold_window <= MAX_DURATION:  # also where the task does not read it
            raise ValueError(
                f"task hold_window must be in (0, {MAX_DURATION:g}] s, got {self.hold_window}"
            )
        if not 0 < self.angle_limit <= 180:
            raise ValueError(f"task angle_limit must be in (0, 180] deg, got {self.angle_limit}")
        if not 0 < self.success_angle <= 180:
            raise ValueError(
                f"task success_angle must be in (0, 180] deg, got {self.success_angle}"
            )
        if not 0 <= self.start_spread <= MAX_START_SPREAD:
            raise ValueError(f"task start_spread must be in [0, {MAX_START_SPREAD:g}] (rad, m, "
                             f"rad/s on each state channel), got {self.start_spread}")  # fmt: skip
        if self.acrobot_effort_weight is not None and not 0 <= self.acrobot_effort_weight < np.inf:
            raise ValueError(f"task acrobot_effort_weight must be >= 0 and finite, got "
                             f"{self.acrobot_effort_weight}")  # fmt: skip
        for key in ("acrobot_weights", "cartpole_weights", "upright_bonus"):
            if not np.isfinite(np.asarray(getattr(self, key), dtype=float)).all():
                raise ValueError(f"task {key} must be finite, got {getattr(self, key)}")
        if self.rate_cap is not None and not self.rate_cap > 0:
            raise ValueError(f"task rate_cap must be > 0 (rad/s; null: no cap), "
                             f"got {self.rate_cap}")  # fmt: skip
        if not -1 < self.swingup_verticality <= 1:
            raise ValueError(
                f"task swingup_verticality must be in (-1, 1], got {self.swingup_verticality}"
            )

    def effort_weight(self, plant: str) -> float:
        """The swing-up reward's effort weight on ``plant``: the one set, else the plant's."""
        if self.acrobot_effort_weight is not None:
            return float(self.acrobot_effort_weight)
        return PLANT_EFFORT_WEIGHT.get(plant, 0.0)

    @property
    def episode_time(self) -> float:
        """The episode's length [s]: ``duration``, else the task's default."""
        return _DEFAULT_DURATION[self.name] if self.duration is None else float(self.duration)

    def max_steps(self, dt: float) -> int:
        """Control periods in an episode at period ``dt`` [s] (at least 1)."""
        return max(1, round(self.episode_time / dt))
