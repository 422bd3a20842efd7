"""RealAIGym's robustness protocol: a controller scored on its categories, batched.

The protocol is that of the RealAIGym acrobot simulation robustness leaderboard
(v2), re-implemented on this toolkit's plants and scenarios (not their code):
a run starts hanging at ``(0, 0, 0, 0)``, lasts 10 s, and succeeds when its
*final* true state lies within ``(0.35, 0.35, 1.0, 1.0)`` of upright
``(pi, 0, 0, 0)`` (angles wrapped, rad and rad/s).  Six categories, each at
21 levels; a category's score is its fraction of successful runs, the overall
score their mean:

- ``model``: one parameter of the simulated plant at a time, the controller
  keeping the nominal model (:class:`~hppo.disturbances.TrueParams`): motor
  inertia 0 .. 1e-4, m1 r1, I1, m2 r2, m2, I2 (inertias about the joints)
  x0.75 .. x1.25, viscous friction b1, b2 -0.1 .. 0.1, Coulomb friction cf1,
  cf2 -0.2 .. 0.2 (one run per level);
- ``velocity_noise``: Gaussian noise on the measured rates, sigma 0 .. 0.5
  rad/s (10 runs per level);
- ``torque_noise``: on the commanded torque, sigma 0 .. 1.1 N m (10 per level);
- ``torque_response``: ``u = u_prev + k (u_cmd - u_prev)``, k 0.1 .. 2 (one);
- ``delay``: positions and rates measured 0 .. 0.04 s late (one);
- ``perturbation``: 50 random profiles of 3 Gaussian torque pulses per joint,
  0.5 .. 5 N m, sigma 0.05 .. 0.1 s, centres at least 1 s apart.

Every level and repeat of a category runs as one batch
(:func:`hppo.envs.rollout.run_episodes`), row ``i`` seeded ``Protocol.seed(seed) + i``
(:func:`hppo.evaluation.seeds.protocol_seed`: no two seeds or splits share a row seed).

Two splits (``Protocol.split``): ``test``, the published levels (evenly spaced over each
range); ``validation``, the same ranges and sizes at levels drawn at random, one in each
of as many equal strata of the range and each seed its own (:func:`level_values`), and
rows seeded :data:`~hppo.evaluation.seeds.PROTOCOL_VALIDATION_OFFSET` above the test's,
to choose gains, switch levels and checkpoints on without seeing the test.  Scores:
:mod:`hppo.evaluation.realai`.
:func:`run_protocol` is usable without Hydra; :func:`hppo.commands.robustness.run_robustness`
is the ``hppo robustness`` command's task.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from hppo.controllers.errors import state_error
from hppo.disturbances import (
    Disturbance,
    MeasurementDelay,
    Pulses,
    SensorNoise,
    TorqueNoise,
    TorqueResponse,
    TrueParams,
)
from hppo.estimation import Estimator
from hppo.evaluation.seeds import PROTOCOL_VALIDATION_OFFSET, protocol_seed
from hppo.plants.acrobot import (
    REALAIGYM_COULOMB_FRICTION,
    REALAIGYM_MODEL_PARAMETERS,
    REALAIGYM_MODEL_SCALE,
    REALAIGYM_MOTOR_INERTIA,
    REALAIGYM_VISCOUS_FRICTION,
    AcrobotParams,
    realaigym_change,
    realaigym_ranges,
    realaigym_value,
)
from hppo.plants.base import Plant
from hppo.task_spec import END_REASONS, TaskSpec
from hppo.types import FloatArray
from hppo.validation import count, require

if TYPE_CHECKING:
    import pandas as pd  # imported where used: `hppo robustness` checks its config first

#: the categories, in the leaderboard's order
CATEGORIES: tuple[str, ...] = (
    "model",
    "velocity_noise",
    "torque_noise",
    "torque_response",
    "delay",
    "perturbation",
)
#: the model category's parameters, as RealAIGym names them (inertias about the joints)
MODEL_PARAMETERS: tuple[str, ...] = REALAIGYM_MODEL_PARAMETERS
#: the parameter each category varies (the model category names its own)
CATEGORY_PARAMETER: dict[str, str] = {
    "velocity_noise": "rate_std",
    "torque_noise": "torque_std",
    "torque_response": "k",
    "delay": "delay_s",
    "perturbation": "profile",
}
#: the plants the protocol is defined for (``hppo compare`` adds its table for these); the
#: pendubot's is RealAIGym's pendubot board: torque noise and response act on the input (its
#: shoulder: RealAIGym noises only actuated joints), the pulses push both joints
PROTOCOL_PLANTS: tuple[str, ...] = ("acrobot", "pendubot")
#: the protocol's splits: the published levels, and other draws to choose on
SPLITS: tuple[str, ...] = ("test", "validation")
#: the published bar of a run: final state within this of upright (rad, rad, rad/s, rad/s)
TOLERANCE = (0.35, 0.35, 1.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Protocol:
    """The protocol's settings (defaults: RealAIGym's acrobot robustness v2)."""

    #: levels per category
    levels: int = 21
    #: runs per level of the two noise categories
    repeats: int = 10
    #: runs (random pulse profiles) of the perturbation category
    perturbation_runs: int = 50
    #: run length [s]
    duration: float = 10.0
    #: start state (theta1, theta2, theta1_dot, theta2_dot)
    start: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    #: success: every |final state - upright| below this (angles wrapped)
    tolerance: tuple[float, ...] = TOLERANCE
    #: the categories run
    categories: tuple[str, ...] = CATEGORIES
    #: ``test``: the published levels and seeds; ``validation``: levels drawn at random in
    #: the same ranges, other seeds (choose on this, report the test)
    split: str = "test"
    #: the model category's relative range of m1 r1, I1, m2 r2, m2 and I2
    model_scale: tuple[float, float] = REALAIGYM_MODEL_SCALE
    motor_inertia: tuple[float, float] = REALAIGYM_MOTOR_INERTIA  #: [kg m^2]
    viscous_friction: tuple[float, float] = REALAIGYM_VISCOUS_FRICTION  #: [N m s/rad]
    coulomb_friction: tuple[float, float] = REALAIGYM_COULOMB_FRICTION  #: [N m]
    velocity_noise: tuple[float, float] = (0.0, 0.5)  #: sigma [rad/s]
    torque_noise: tuple[float, float] = (0.0, 1.1)  #: sigma [N m]
    torque_response: tuple[float, float] = (0.1, 2.0)  #: k
    delay: tuple[float, float] = (0.0, 0.04)  #: [s]
    pulses_per_joint: int = 3
    pulse_gap: float = 1.0  #: [s] at least between pulse centres
    pulse_width: tuple[float, float] = (0.05, 0.1)  #: sigma [s]
    pulse_amplitude: tuple[float, float] = (0.5, 5.0)  #: [N m]

    def __post_init__(self) -> None:
        """Check the sizes, duration, start, tolerance and categories; one-line ValueErrors."""
        count("protocol.levels", self.levels)
        count("protocol.repeats", self.repeats)
        count("protocol.perturbation_runs", self.perturbation_runs)
        require(np.isfinite(self.duration) and self.duration > 0,
                f"protocol.duration must be > 0 s, got {self.duration}")  # fmt: skip
        require(len(self.start) == 4 and all(np.isfinite(self.start)),
                f"protocol.start must be 4 finite numbers, got {list(self.start)}")  # fmt: skip
        require(len(self.tolerance) == 4 and all(t > 0 for t in self.tolerance),
                f"protocol.tolerance must be 4 numbers > 0, "
                f"got {list(self.tolerance)}")  # fmt: skip
        unknown = [c for c in self.categories if c not in CATEGORIES]
        require(not unknown and len(self.categories) > 0,
                f"protocol.categories: unknown {unknown}; "
                f"choose from {list(CATEGORIES)}")  # fmt: skip
        require(self.split in SPLITS,
                f"protocol.split must be one of {list(SPLITS)}, got {self.split!r}")  # fmt: skip
        rows = max(self.runs(c) for c in self.categories)
        require(rows < PROTOCOL_VALIDATION_OFFSET,
                f"protocol: {rows} runs in one category, the most its seeds keep apart is "
                f"{PROTOCOL_VALIDATION_OFFSET - 1}; use fewer protocol.levels or "
                "protocol.repeats")  # fmt: skip

    def seed(self, seed: int) -> int:
        """The first row seed of a run of this split from ``seed``."""
        return protocol_seed(seed, self.split)

    def runs(self, category: str) -> int:
        """Runs of ``category``."""
        if category == "model":
            return self.levels * len(MODEL_PARAMETERS)
        if category in ("velocity_noise", "torque_noise"):
            return self.levels * self.repeats
        if category == "perturbation":
            return self.perturbation_runs
        return self.levels


def level_values(protocol: Protocol, name: str, lo_hi: tuple[float, float],
                 seed: int = 0) -> FloatArray:  # fmt: skip
    """The ``protocol.levels`` values of the range ``lo_hi`` that ``name`` varies.

    ``test``: evenly spaced from ``lo`` to ``hi``, as published; ``validation``: one level
    drawn uniformly in each of ``n`` equal strata of ``[lo, hi]`` (ascending), from a
    generator of its own for each ``name`` and ``seed`` (each seed another validation set).
    Stratified, so the validation levels spread over the range as the test's do, its ends
    included: ``n`` plain uniform draws leave each end's stratum empty with probability
    ``(1 - 1/n)^n`` (about 1/e), and a choice made on them never sees the extreme levels
    the test always has.
    """
    lo, hi, n = float(lo_hi[0]), float(lo_hi[1]), protocol.levels
    if protocol.split == "test":
        return np.linspace(lo, hi, n)
    rng = np.random.default_rng([VALIDATION_LEVELS_SEED + int(seed), zlib.crc32(name.encode())])
    strata: FloatArray = (np.arange(n) + rng.uniform(0.0, 1.0, n)) / n
    return lo + (hi - lo) * strata


#: the generator of the validation split's levels (plus the run's seed; each parameter's
#: its own stream)
VALIDATION_LEVELS_SEED = 20261224


def model_levels(protocol: Protocol, params: AcrobotParams,
                 seed: int = 0) -> dict[str, FloatArray]:  # fmt: skip
    """The model category's values of each parameter, in RealAIGym's parameterisation.

    Relative ranges scale the nominal value (``linspace(0.75, 1.25, n) * x0``, as
    their ``get_par_list``); the others are absolute
    (:func:`hppo.plants.acrobot.realaigym_ranges`).  The validation split draws each
    parameter's levels (:func:`level_values`).
    """
    ranges = realaigym_ranges(protocol.model_scale, protocol.motor_inertia,
                              protocol.viscous_friction, protocol.coulomb_friction)  # fmt: skip
    return {k: realaigym_value(params, k, level_values(protocol, k, lo_hi, seed))
            for k, lo_hi in ranges.items()}  # fmt: skip


def category_batch(protocol: Protocol, plant: Plant[Any], category: str,
                   seed: int = 0) -> tuple[pd.DataFrame, Disturbance]:  # fmt: skip
    """The runs of ``category`` and the one disturbance that gives every row its level.

    A run is (parameter, level_index, level, repeat); ``seed``: the run's (the validation
    split's levels depend on it, :func:`level_values`).
    """
    import pandas as pd

    n, reps = protocol.levels, protocol.repeats
    if category == "model":
        require(isinstance(plant.params, AcrobotParams),
                f"the robustness protocol's model category is defined for the acrobot, not "
                f"the {plant.name}")  # fmt: skip
        params = plant.params
        assert isinstance(params, AcrobotParams)
        rows, values = [], []
        for name, levels in model_levels(protocol, params, seed).items():
            for i, v in enumerate(levels):
                rows.append({"parameter": name, "level_index": i, "level": float(v), "repeat": 0})
                values.append(realaigym_change(params, name, float(v)))
        fields = sorted({k for d in values for k in d})
        per_row = {f: np.array([d.get(f, float(getattr(params, f))) for d in values])
                   for f in fields}  # fmt: skip
        return pd.DataFrame(rows), TrueParams(per_row)
    if category == "perturbation":
        k = protocol.perturbation_runs
        runs = pd.DataFrame({"parameter": "profile", "level_index": np.arange(k),
                             "level": np.arange(k, dtype=float), "repeat": 0})  # fmt: skip
        pulses = Pulses(per_coordinate=protocol.pulses_per_joint, min_gap=protocol.pulse_gap,
                        width=protocol.pulse_width, amplitude=protocol.pulse_amplitude,
                        horizon=protocol.duration)  # fmt: skip
        return runs, pulses
    ranges = {"velocity_noise": protocol.velocity_noise, "torque_noise": protocol.torque_noise,
              "torque_response": protocol.torque_response, "delay": protocol.delay}  # fmt: skip
    levels = level_values(protocol, category, ranges[category], seed)
    r = reps if category in ("velocity_noise", "torque_noise") else 1
    level = np.repeat(levels, r)
    runs = pd.DataFrame({"parameter": CATEGORY_PARAMETER[category],
                         "level_index": np.repeat(np.arange(n), r), "level": level,
                         "repeat": np.tile(np.arange(r), n)})  # fmt: skip
    disturbance: Disturbance
    if category == "velocity_noise":
        zero = np.zeros_like(level)
        disturbance = SensorNoise(angle_std=zero, rate_std=level, position_std=zero,
                                  velocity_std=zero)  # fmt: skip
    elif category == "torque_noise":
        disturbance = TorqueNoise(level)
    elif category == "torque_response":
        disturbance = TorqueResponse(level)
    else:
        disturbance = MeasurementDelay(level, channels="all")
    return runs, disturbance


def final_errors(plant: Plant[Any], x: FloatArray) -> FloatArray:
    """``|x - upright|`` per channel, angles wrapped (:func:`state_error`), shape (n, 4)."""
    return np.abs(state_error(plant, x))  # type: ignore[no-any-return]


def protocol_task(protocol: Protocol) -> TaskSpec:
    """The episodes the protocol runs: swing-up-and-balance for ``duration``.

    No start spread (its success window is not used: success is judged on the final
    state).
    """
    return TaskSpec(name="swingup_balance", duration=protocol.duration,
                    hold_window=protocol.duration, start_spread=0.0)  # fmt: skip


def run_protocol(
    plant: Plant[Any],
    controller: Any,
    protocol: Protocol | None = None,
    *,
    estimator_factory: Callable[[], Estimator | None] = lambda: None,
    seed: int = 0,
    progress: Callable[[int], object] | None = None,
) -> pd.DataFrame:
    """Every run of the protocol's categories: one row each, batched by category.

    ``controller``: anything with ``predict`` (reset at each category's start);
    ``estimator_factory``: a new estimator per category (None: measurements), designed
    for the sensor it is told of, never a category's noise level (the levels vary by row),
    so every category's design is the same.  Row ``i`` of a category is seeded
    ``protocol.seed(seed) + i``.
    ``progress(k)``: called after every ``k`` control periods of a batch.

    Columns: ``category, parameter, level_index, level, repeat, seed, success,
    end_reason``, the final ``|error|`` of each state channel and, for the
    perturbation runs, ``largest_pulse`` (the largest |amplitude| of the profile); with a
    bank of delays (``estimator.delays``), ``told_delay``: the delay [s] its told member
    assumed at the run's end.
    ``attrs["estimators"]``: per category, the estimator as bound and designed for it
    (its ``describe()``; absent when measurements reach the controller).
    """
    import pandas as pd

    # the batched simulation (numba) here, not at the top: `hppo robustness` checks its
    # config without it
    from hppo.envs.rollout import evaluation_batch, run_episodes, seed_rows

    protocol = protocol or Protocol()
    spec = protocol_task(protocol)
    first = protocol.seed(seed)
    frames = []
    designed: dict[str, dict[str, Any]] = {}
    for category in protocol.categories:
        runs, disturbance = category_batch(protocol, plant, category, seed)
        batch = evaluation_batch(plant, spec, disturbance, len(runs), estimator_factory())
        if batch.estimator is not None:
            designed[category] = batch.estimator.describe()
        seed_rows(batch, first, np.asarray(protocol.start, dtype=np.float64))
        ends = run_episodes(batch, controller, batch.task.max_steps, progress=progress)
        err = final_errors(plant, batch.x)  # each run's last state: ended rows stop
        ok = np.all(err < np.asarray(protocol.tolerance), axis=1) & np.all(np.isfinite(err), 1)
        ok &= ends.reason != END_REASONS.index("diverged")
        runs.insert(0, "category", category)
        runs["seed"] = first + np.arange(len(runs))
        runs["success"] = ok
        runs["end_reason"] = ends.end_reasons
        if isinstance(disturbance, Pulses):  # the largest pulse of each run's profile
            runs["largest_pulse"] = np.abs(disturbance.amp).max(axis=(1, 2))
        for j, name in enumerate(plant.state_names):
            runs[f"final_abs_error_{name}"] = err[:, j]
        told = None if batch.estimator is None else batch.estimator.told_delays()
        if told is not None:  # a bank of delays: the one each run's estimate ended on
            runs["told_delay"] = told
        frames.append(runs)
    out = pd.concat(frames, ignore_index=True)
    out.attrs["estimators"] = designed
    return out
