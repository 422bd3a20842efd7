"""The plain records and ids of the plants' compiled step (:mod:`hppo.plants.kernels`).

Kept apart from the kernels so that building and checking a plant (its parameters,
``dt``, limits) needs numpy only: numba is imported with :mod:`hppo.plants.kernels`,
when a plant first steps.  The kernels module re-exports every name here.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from hppo.types import FloatArray

CARTPOLE = 0  #: kernel id of :class:`hppo.plants.cartpole.CartPole`
ACROBOT = 1  #: kernel id of :class:`hppo.plants.acrobot.Acrobot`
#: kernel id of :class:`hppo.plants.pendubot.Pendubot`: the acrobot's equations, the input on
#: the shoulder
PENDUBOT = 2
#: slope of the smooth Coulomb friction ``cf atan(COULOMB_SLOPE qdot)`` at rest [s/rad],
#: as the RealAIGym ``double_pendulum`` package models it (its torque tends to
#: ``cf pi / 2``, not ``cf``, at speed)
COULOMB_SLOPE = 100.0


class Integration(NamedTuple):
    """How a plant's step integrates: the scalars of :class:`StepArgs`.

    The per-row helpers take this record and the arrays separately: a record
    holding arrays, passed into a helper inside the row loop, costs a
    reference count increment and decrement of each array per row.
    """

    #: which equations: :data:`CARTPOLE`, :data:`ACROBOT` or :data:`PENDUBOT`
    kind: int
    #: whether the external forces of :attr:`StepArgs.forces` act
    has_forces: bool
    #: control period [s]; the input is held over it
    dt: float
    substeps: int
    #: explicit Euler sub-steps, else classical RK4
    euler: bool
    #: clip the two rates to +-``rate_limit_1``, +-``rate_limit_2`` after each period
    clip_rates: bool
    rate_limit_1: float
    rate_limit_2: float


class StepArgs(NamedTuple):
    """One plant's integration step for a batch.

    What :func:`hppo.plants.kernels.step` needs besides ``x`` and ``u``.

    Built by :meth:`hppo.plants.base.Plant.step_args`; compiled code takes
    :meth:`plain` (see :mod:`hppo.plants.kernels`) and splits it with
    :func:`hppo.plants.kernels.parts`.
    """

    #: parameter matrix, (1, k) for every row or (n, k) one row each
    params: FloatArray
    #: external generalised forces (n, 2), read only if ``integration.has_forces``
    forces: FloatArray
    integration: Integration

    def plain(self) -> tuple[Any, ...]:
        """The record as plain tuples, the form compiled entry points take."""
        return self.params, self.forces, tuple(self.integration)
