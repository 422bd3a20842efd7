r"""The switch rules, compiled: a row's new mode (swing-up or balance) from its state.

Every switch rule's ``update`` (:mod:`hppo.controllers.switching`: the rules' classes,
which hold and check their settings) is a function of one state here, compiled with
numba, on the wrapped error of :func:`hppo.controllers.laws.error`.  The episode loop
that runs a whole control period in one compiled call (:mod:`hppo.envs.chain`) calls
the very same functions, so the two paths switch bit for bit alike.

A rule crosses into compiled code as a :class:`Rule` record: a kind, a float vector of
its gains and the plant's kernel id; :data:`NO_RULE_RECORD` (kind ``NO_RULE``) is a
single law, no switch.

Gains by kind (``Rule.gains``): ``VERTICALITY``: ``threshold, release, latch`` (1 =
latched); ``LEVELSET``: ``c, release_c`` (inf = latched), then ``P`` (16, row
major).  ``Rule.carry`` is the hand-over's (any kind): the factor by which the
difference carried at a switch to the balancer shrinks each control period (0: none,
the balancer's action at once; see :func:`carried`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.controllers.laws import error, states
from hppo.plants import kernels
from hppo.types import FloatArray

#: rule kinds (``NO_RULE``: a single law, no switch)
NO_RULE = 0
VERTICALITY = 1
LEVELSET = 2


class Rule(NamedTuple):
    """A switch rule as compiled code reads it (module docstring)."""

    kind: int
    gains: FloatArray
    #: the plant's kernel id (:data:`hppo.plants.kernels.CARTPOLE`, ``ACROBOT``)
    plant: int
    #: per control period, the factor of the difference carried over at a switch to the
    #: balancer (``exp(-dt / handover)``; 0: no hand-over)
    carry: float = 0.0


NO_RULE_RECORD = Rule(NO_RULE, np.zeros(0), 0)


@njit(cache=True, inline="always")
def carried(a_balancer: float, carry: float) -> float:  # pragma: no cover - compiled
    """The action applied in a balancing period: the balancer's plus what is still carried.

    ``carry`` is the difference between the action applied when the balancer took over
    and the balancer's first; clipped to [-1, 1] and rounded to float32, as every action.
    """
    return np.float64(np.float32(min(max(a_balancer + carry, -1.0), 1.0)))


@njit(cache=True)
def levelset_value(
    g: FloatArray, pk: int, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    """``e' P e`` with ``P`` in ``g[2:18]`` (row major) and ``e`` the wrapped error."""
    e = error(pk, s0, s1, s2, s3)
    v = 0.0
    for a in range(4):
        row = 0.0
        for b in range(4):
            row += g[2 + 4 * a + b] * e[b]
        v += e[a] * row
    return v


@njit(cache=True)
def rule_update(
    kind: int, g: FloatArray, pk: int, balancing: bool, s0: float, s1: float, s2: float,
    s3: float,
) -> bool:  # fmt: skip  # pragma: no cover - compiled
    """The new mode (True = balance) of a row in mode ``balancing`` at state ``s``."""
    if kind == VERTICALITY:
        _, _, v = kernels.errors_and_verticality(pk, s0, s1, s2, s3)
        on = v > g[0]
        if g[2] != 0.0:  # latched
            return balancing or on
        return v >= g[1] if balancing else on
    if kind == LEVELSET:
        V = levelset_value(g, pk, s0, s1, s2, s3)
        on = V < g[0]
        if math.isinf(g[1]):
            return balancing or on
        return V <= g[1] if balancing else on
    return balancing


def rule_batch(rule: Rule, x: Any, balancing: Any) -> np.ndarray:
    """The new modes (n,) of ``rule`` for states ``x`` (n, 4) in modes ``balancing`` (n,)."""
    x = states(x)
    b = np.asarray(balancing, dtype=bool).reshape(-1)
    if b.shape != (x.shape[0],):
        raise ValueError(f"balancing must have shape ({x.shape[0]},) to match x, got {b.shape}")
    return _rule_rows(rule.kind, rule.gains, rule.plant, x, np.ascontiguousarray(b))  # type: ignore[no-any-return]


@njit(cache=True)
def _rule_rows(
    kind: int, g: FloatArray, pk: int, x: FloatArray, balancing: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """:func:`rule_update` of every row."""
    out = np.empty(x.shape[0], dtype=np.bool_)
    for i in range(x.shape[0]):
        out[i] = rule_update(kind, g, pk, balancing[i], x[i, 0], x[i, 1], x[i, 2], x[i, 3])
    return out


@njit(cache=True)
def levelset_rows(g: FloatArray, pk: int, x: FloatArray) -> FloatArray:  # pragma: no cover
    """:func:`levelset_value` of every row."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = levelset_value(g, pk, x[i, 0], x[i, 1], x[i, 2], x[i, 3])
    return out


@njit(cache=True)
def carried_rows(a_balancer: FloatArray, carry: FloatArray) -> FloatArray:  # pragma: no cover
    """:func:`carried` of every row (the Python path's)."""
    out = np.empty(a_balancer.shape[0])
    for i in range(a_balancer.shape[0]):
        out[i] = carried(a_balancer[i], carry[i])
    return out
