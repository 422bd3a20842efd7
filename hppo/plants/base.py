"""What every plant shares: validated parameters, the integration step, angle wrapping.

A plant is pure physics: parameters in, derivatives out, batched over states
shaped ``(n, 4)``.  Nothing here knows about RL, Hydra or files.  The compiled
kernels (:mod:`hppo.plants.kernels`, numba) are imported by the methods that run
them, so building a plant, and checking its parameters, needs numpy only.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np

from hppo.plants.integrators import INTEGRATORS
from hppo.plants.records import Integration, StepArgs
from hppo.types import FloatArray, FloatLike
from hppo.validation import count


def wrap_angle(a: FloatLike) -> FloatArray:
    """Wrap angles to (-pi, pi], vectorised."""
    a = np.asarray(a, dtype=np.float64)
    w = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return w  # type: ignore[no-any-return]


_NO_W = np.zeros((1, 2))
#: the longest integration step ``dt / substeps``, in time constants of the plant's fastest
#: linear mode (:meth:`Plant.fastest_mode`): one, ``h |lambda| <= 1``.  Classical RK4 is
#: stable up to ``h |lambda|`` = 2.785 on the real axis (2.83 on the imaginary one) and
#: explicit Euler up to 2 on the negative real axis, so this keeps a margin of 2 to 2.8 below
#: the step where the simulation explodes (the presets use 0.04 to 0.56)
STEP_BOUND = 1.0


def _round_down(x: float, digits: int = 3) -> float:
    """``x`` > 0 rounded down to ``digits`` significant digits (a bound that still holds)."""
    q = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.floor(x / q * (1 + 1e-12)) * q


def param_matrix(params: PlantParams, n: int) -> FloatArray:
    """``params.matrix()``, checked to have one row or ``n`` rows."""
    P = params.matrix()
    if P.shape[0] not in (1, n):
        raise ValueError(
            f"per-row plant parameters have {P.shape[0]} rows for a batch of {n} states"
        )
    return P


def external_forces(w: FloatArray, n: int) -> FloatArray:
    """Generalised forces as a contiguous (n, 2) float array of its own, writable.

    (A read-only array, as ``broadcast_to`` returns, is another type to numba: every
    compiled loop it reaches would be compiled a second time.)
    """
    return np.array(np.broadcast_to(np.asarray(w, dtype=np.float64), (n, 2)), order="C")


#: the largest magnitude of a physical parameter in its SI unit: no part of a bench-top
#: cart-pole or acrobot is a thousand tonnes or a thousand kilometres (a larger value
#: overflows the simulation instead of running it)
PARAM_MAX = 1e6
#: the longest control period [s] (also of a deployed controller, :mod:`hppo.deploy.schema`)
MAX_DT = 1.0
#: the largest input limit [N or N m]: 500 times the largest of the plants' presets
MAX_INPUT_LIMIT = 1e4
#: the most integration steps per control period
MAX_SUBSTEPS = 1000


def positive(unit: str, doc: str = "") -> dict[str, Any]:
    """Field metadata: the value must be > 0."""
    return {"unit": unit, "doc": doc, "min": 0.0, "strict": True}


def nonnegative(unit: str, doc: str = "") -> dict[str, Any]:
    """Field metadata: the value must be >= 0."""
    return {"unit": unit, "doc": doc, "min": 0.0, "strict": False}


def finite(unit: str, doc: str = "") -> dict[str, Any]:
    """Field metadata: any finite value (a sign the physics allows).

    E.g. friction that feeds energy in, as a robustness test varies it.
    """
    return {"unit": unit, "doc": doc, "min": -np.inf, "strict": False}


@dataclasses.dataclass(frozen=True)
class PlantParams:
    """Base for physical parameter sets; checks each field's bound on creation.

    A field may hold one value or one value per batch row (an array of shape
    ``(n,)``), so that each copy of a vector environment can have its own plant.
    """

    def __post_init__(self) -> None:
        """Check each field's bound (its metadata's ``min``); a ValueError names field and unit."""
        for f in dataclasses.fields(self):
            if "min" not in f.metadata:
                continue
            v = np.asarray(getattr(self, f.name), dtype=np.float64)
            lo = f.metadata["min"]
            bad = ~np.isfinite(v) | ((v <= lo) if f.metadata["strict"] else (v < lo))
            if np.any(bad):
                op = ">" if f.metadata["strict"] else ">="
                bound = "" if lo == -np.inf else f" and {op} {lo:g}"
                raise ValueError(
                    f"{type(self).__name__}.{f.name} must be finite{bound} "
                    f"[{f.metadata['unit']}], got {getattr(self, f.name)!r}"
                )
            if np.any(np.abs(v) > PARAM_MAX):
                raise ValueError(
                    f"{type(self).__name__}.{f.name} must be at most {PARAM_MAX:g} "
                    f"[{f.metadata['unit']}] in size (no part of the plant is that large), got "
                    f"{getattr(self, f.name)!r}"
                )

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The fields by name (scalars, or arrays per row)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def matrix(self) -> FloatArray:
        """The fields as a float matrix for :mod:`hppo.plants.kernels`: (1, k) or (n, k).

        Columns in field order; one row if every field is a scalar, else one
        row per batch row.  Computed once per (immutable) parameter set.
        """
        m = self.__dict__.get("_matrix")
        if m is None:
            cols = [np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in self.as_dict().values()]
            m = np.ascontiguousarray(np.stack(np.broadcast_arrays(*cols), axis=-1))
            if m.ndim != 2:
                raise ValueError(f"{type(self).__name__}: per-row values must be 1-d arrays")
            object.__setattr__(self, "_matrix", m)
        return m  # type: ignore[no-any-return]

    def row(self, i: int) -> Any:
        """The parameters of batch row ``i`` (scalars stay scalars)."""
        out = {}
        for k, v in self.as_dict().items():
            a = np.asarray(v)
            out[k] = float(a) if a.ndim == 0 else float(a[i])
        return type(self)(**out)


P = TypeVar("P", bound=PlantParams)


class Plant(ABC, Generic[P]):
    """A plant model with its actuator limit and integration settings.

    Parameters
    ----------
    params : PlantParams
        Physical parameters.
    dt : float
        Control period [s]; the input is held over it.
    integrator : {"rk4", "euler"}
    substeps : int
        Integration sub-steps per control period.
    input_limit : float
        Actuator limit (|u| <= input_limit), > 0.
    velocity_limit : tuple of float, optional
        Clip each rate after every step (Gymnasium's Acrobot-v1 does this).
    """

    name: ClassVar[str]
    #: the preset :func:`hppo.plants.make_plant` builds when none is named
    default_preset: ClassVar[str] = "paper"
    #: which equations :mod:`hppo.plants.kernels` integrates
    kernel: ClassVar[int]
    state_names: ClassVar[tuple[str, ...]]
    #: State indices that are angles (wrapped to (-pi, pi] after each step).
    angle_index: ClassVar[tuple[int, ...]]
    #: State indices that are rates, in the order of ``velocity_limit``.
    rate_index: ClassVar[tuple[int, ...]]
    input_name: ClassVar[str]
    input_unit: ClassVar[str]
    n_state: ClassVar[int] = 4
    #: parameter fields of bounded forces, left out of the step check (:meth:`fastest_mode`)
    BOUNDED_TERMS: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        params: P,
        *,
        dt: float,
        integrator: str = "rk4",
        substeps: int = 1,
        input_limit: float,
        velocity_limit: tuple[float, ...] | None = None,
        preset: str | None = None,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"plant dt must be > 0 s, got {dt}")
        if dt > MAX_DT:
            raise ValueError(f"plant dt must be at most {MAX_DT:g} s (a control period), got {dt}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"plant integrator must be one of {INTEGRATORS}, got {integrator!r}")
        substeps = count("plant substeps", substeps)
        if substeps > MAX_SUBSTEPS:
            raise ValueError(f"plant substeps must be at most {MAX_SUBSTEPS}, got {substeps}")
        if not (np.isfinite(input_limit) and input_limit > 0):
            raise ValueError(f"plant input_limit must be > 0 {self.input_unit}, got {input_limit}")
        if input_limit > MAX_INPUT_LIMIT:
            raise ValueError(f"plant input_limit must be at most {MAX_INPUT_LIMIT:g} "
                             f"{self.input_unit} (500 times the presets' largest), got "
                             f"{input_limit}")  # fmt: skip
        if velocity_limit is not None:
            velocity_limit = tuple(float(v) for v in velocity_limit)
            finite = all(np.isfinite(v) for v in velocity_limit)
            if (
                len(velocity_limit) != len(self.rate_index)
                or not finite
                or min(velocity_limit) <= 0
            ):
                raise ValueError(
                    f"plant velocity_limit must be {len(self.rate_index)} finite values > 0, "
                    f"got {velocity_limit}"
                )
        self.params = params
        self.dt = float(dt)
        self.integrator = integrator
        self.substeps = int(substeps)
        self.input_limit = float(input_limit)
        self.velocity_limit = velocity_limit
        self.preset = preset
        self._check_step()

    # -- physics, implemented per plant -------------------------------------------------
    @classmethod
    def dynamics(
        cls, t: float, x: FloatArray, u: FloatArray, p: Any, w: FloatArray | None = None
    ) -> FloatArray:
        """Derivatives ``dx/dt`` for states ``x`` (n, 4), inputs ``u`` (n, 1), parameters ``p``.

        ``w`` (n, 2): external generalised forces.  The equations are in each
        plant's module docstring and compiled in :mod:`hppo.plants.kernels`.
        """
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
        n = x.shape[0]
        u = np.ascontiguousarray(np.asarray(u, dtype=np.float64).reshape(n))
        W = _NO_W if w is None else external_forces(w, n)
        from hppo.plants import kernels

        return kernels.derivatives(cls.kernel, x, u, param_matrix(p, n), W, w is not None)  # type: ignore[no-any-return]

    @abstractmethod
    def energy(self, x: FloatArray, params: P | None = None) -> FloatArray:
        """Total mechanical energy [J] of each state (zero potential at the pivot)."""

    @abstractmethod
    def equilibria(self) -> dict[str, FloatArray]:
        """Named equilibrium states with zero input."""

    @abstractmethod
    def linearize(
        self, x0: FloatArray | str = "upright", params: P | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Analytic ``A, B`` of ``dx/dt = f(x, u)`` at an equilibrium with ``u = 0``."""

    @abstractmethod
    def angle_errors(self, x: FloatArray) -> FloatArray:
        """Wrapped angle errors from upright, shape (n, n_angles) [rad]."""

    @abstractmethod
    def verticality(self, x: FloatArray) -> FloatArray:
        """1 at upright, -1 hanging, shape (n,)."""

    def observe(self, x: FloatArray) -> FloatArray:
        """Observation vectors (angles as cos/sin) for states ``x``, float32.

        Computed by :func:`hppo.plants.kernels.observe`.
        """
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
        from hppo.plants import kernels

        return kernels.observe(self.kernel, x, np.inf)  # type: ignore[no-any-return]

    def state_from_obs(self, obs: FloatArray) -> FloatArray:
        """Invert :meth:`observe` (angles through ``atan2``).

        Computed by :func:`hppo.plants.kernels.from_obs`, the function compiled controllers
        use.
        """
        o = np.ascontiguousarray(np.atleast_2d(np.asarray(obs, dtype=np.float64)))
        from hppo.plants import kernels

        return kernels.from_obs(self.kernel, o)  # type: ignore[no-any-return]

    # -- shared ---------------------------------------------------------------------------
    def fastest_mode(self) -> tuple[float, str]:
        """The fastest mode of the plant's linearisations and the equilibrium it is at.

        ``max |eig(A)|`` [rad/s] of the continuous-time ``A`` of :meth:`linearize`
        (viscous friction included) over every equilibrium of :meth:`equilibria`, and
        over every row of per-row parameters.  The fields of :attr:`BOUNDED_TERMS` are
        left out: a bounded force (smooth Coulomb friction, ``|cf atan(k v)| < cf pi/2``)
        is stiff only in a band ``|v| < 1/k`` where a long step makes it chatter, not
        explode (RealAIGym simulates ``cf`` = 0.2 N m at dt = 0.002 s, ten times its
        linearised time constant).
        """
        rows = self.params.matrix().shape[0]
        sets = [self.params] if rows == 1 else [self.params.row(i) for i in range(rows)]
        sets = [p.replace(**dict.fromkeys(self.BOUNDED_TERMS, 0.0)) for p in sets]
        fastest, where = 0.0, ""
        for p in sets:
            for name, x0 in self.equilibria().items():
                lam = float(np.abs(np.linalg.eigvals(self.linearize(x0, p)[0])).max())
                if lam > fastest:
                    fastest, where = lam, name
        return fastest, where

    def _check_step(self) -> None:
        """Refuse an integration step too long for the fastest mode.

        Longer than :data:`STEP_BOUND` time constants of the fastest mode, the simulation
        would explode or be meaningless.
        """
        lam, where = self.fastest_mode()
        h = self.dt / self.substeps
        if h * lam <= STEP_BOUND:
            return
        tau = 1.0 / lam
        largest = _round_down(self.substeps * STEP_BOUND * tau)
        raise ValueError(
            f"plant dt={self.dt:g} s is too long for the {self.name} ({self.preset}): its "
            f"fastest mode is {lam:.3g} rad/s (time constant {tau:.3g} s, linearised at {where}) "
            f"and each {self.integrator} step (dt / substeps = {h:.3g} s) must not exceed that "
            f"time constant; use plant.dt <= {largest:.3g} s, or more plant.substeps"
        )

    @property
    def upright(self) -> FloatArray:
        """The upright equilibrium state (4,)."""
        return self.equilibria()["upright"]

    @property
    def hanging(self) -> FloatArray:
        """The hanging equilibrium state (4,), where the swing-up tasks start."""
        return self.equilibria()["hanging"]

    def _errors_and_verticality(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Angle errors (n, 2) and verticality (n,), from :mod:`hppo.plants.kernels`."""
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
        from hppo.plants import kernels

        return kernels.errors_rows(self.kernel, x)  # type: ignore[no-any-return]

    def derivatives(
        self, x: FloatArray, u: FloatArray, params: P | None = None, w: FloatArray | None = None
    ) -> FloatArray:
        """``dynamics`` with this plant's parameters, for a batch ``x`` (n, 4)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        u = np.asarray(u, dtype=np.float64).reshape(x.shape[0], 1)
        return self.dynamics(0.0, x, u, self.params if params is None else params, w)

    def step(
        self,
        x: FloatArray,
        u: FloatArray,
        *,
        t: float = 0.0,
        params: P | None = None,
        w: FloatArray | None = None,
    ) -> FloatArray:
        """Advance states ``x`` (n, 4) by one control period with ``u`` (n, 1) held.

        Angles are wrapped to (-pi, pi] and rates clipped to ``velocity_limit``.
        The input is *not* clipped here: saturation belongs to the caller.
        """
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
        n = x.shape[0]
        u = np.ascontiguousarray(np.asarray(u, dtype=np.float64).reshape(n))
        from hppo.plants import kernels

        return kernels.step(x, u, self.step_args(n, params, w).plain())  # type: ignore[no-any-return]

    def step_args(self, n: int, params: P | None = None, w: FloatArray | None = None) -> StepArgs:
        """The plant's integration step for ``n`` rows (:class:`hppo.plants.kernels.StepArgs`).

        ``params``: parameters other than the plant's own (one set, or one per
        row); ``w`` (n, 2): external generalised forces.
        """
        vlim = self.velocity_limit
        return StepArgs(
            params=param_matrix(self.params if params is None else params, n),
            forces=_NO_W if w is None else external_forces(w, n),
            integration=Integration(
                kind=self.kernel,
                has_forces=w is not None,
                dt=self.dt,
                substeps=self.substeps,
                euler=self.integrator == "euler",
                clip_rates=vlim is not None,
                rate_limit_1=0.0 if vlim is None else vlim[0],
                rate_limit_2=0.0 if vlim is None else vlim[1],
            ),
        )

    def nlsys_update(
        self, t: float, x: FloatArray, u: FloatArray, params: Any = None
    ) -> FloatArray:
        """python-control ``updfcn(t, x, u, params)`` for one state of shape (4,)."""
        xb = np.asarray(x, dtype=np.float64).reshape(1, -1)
        ub = np.asarray(u, dtype=np.float64).reshape(1, 1)
        return self.dynamics(t, xb, ub, self.params)[0]

    def describe(self) -> dict[str, Any]:
        """Parameters and settings as plain data, for reports and model metadata."""
        return {
            "plant": self.name,
            "preset": self.preset,
            "params": {k: float(np.asarray(v)) for k, v in self.params.as_dict().items()},
            "dt": self.dt,
            "integrator": self.integrator,
            "substeps": self.substeps,
            "input_limit": self.input_limit,
            "velocity_limit": list(self.velocity_limit) if self.velocity_limit else None,
        }
