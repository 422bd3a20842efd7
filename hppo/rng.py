"""Draws from NumPy generators inside compiled code, number for number as NumPy draws them.

A compiled loop that needs random numbers (a start state, sensor or torque
noise) draws them from the *same* ``np.random.Generator`` the Python code
would use, one per batch row, through NumPy's ``BitGenerator.ctypes``
interface: the C functions ``next_uint64`` and ``next_double`` called on each
row's ``state_address``.  The generator's state advances as if NumPy had
drawn, so Python and compiled code can take turns on one generator.

- :func:`uniform` is ``rng.random()`` (``next_double``);
- :func:`standard_normal` is ``rng.standard_normal()``: NumPy's ziggurat
  (``random_standard_normal`` of ``numpy/random/src/distributions``), with
  the ziggurat tables numba ships for its own ``Generator`` support, so the
  same seed gives the same numbers (tested against NumPy).

:class:`Draws` carries the addresses: :func:`draws_of` builds it from one
generator per row (all of one bit-generator kind, so one pair of functions).
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numba.np.random._constants import (  # NumPy's ziggurat tables, as numba copies them
    fi_double,
    ki_double,
    wi_double,
    ziggurat_nor_inv_r,
    ziggurat_nor_r,
)

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)


class Draws(NamedTuple):
    """Where compiled code draws row ``i``'s numbers: ``fn(states[i])``."""

    #: address of the bit generator's ``double next_double(void *)``
    next_double: int
    #: address of its ``uint64_t next_uint64(void *)``
    next_uint64: int
    #: each row's ``state_address`` (n,)
    states: np.ndarray


def draws_of(rngs: Sequence[np.random.Generator]) -> Draws | None:
    """The :class:`Draws` of one generator per row, or None if they are of several kinds.

    Generators of several kinds have different C functions; compiled code then cannot draw
    for them.
    """
    iface = [r.bit_generator.ctypes for r in rngs]
    doubles = {ctypes.cast(c.next_double, ctypes.c_void_p).value for c in iface}
    uint64s = {ctypes.cast(c.next_uint64, ctypes.c_void_p).value for c in iface}
    if len(doubles) != 1 or len(uint64s) != 1:
        return None
    states = np.array([c.state_address for c in iface], dtype=np.int64)
    return Draws(next_double=int(doubles.pop() or 0), next_uint64=int(uint64s.pop() or 0),
                 states=states)  # fmt: skip


def _raw_call(ret: Any) -> Any:
    """An intrinsic calling ``ret fn(void *state)`` at integer addresses ``fn``, ``state``."""

    def impl(typingctx: Any, fn: Any, state: Any) -> Any:
        sig = ret(types.int64, types.int64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            void_p = ir.IntType(8).as_pointer()
            llret = context.get_value_type(ret)
            fnty = ir.FunctionType(llret, [void_p])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            return builder.call(f, [builder.inttoptr(args[1], void_p)])

        return sig, codegen

    return intrinsic(impl)


#: ``next_double(fn, state)``: the bit generator's next double in [0, 1), advancing it
next_double = _raw_call(types.float64)
#: ``next_uint64(fn, state)``: its next 64 random bits
next_uint64 = _raw_call(types.uint64)


@njit(cache=True, inline="always")
def uniform(fn: int, state: int) -> float:  # pragma: no cover - compiled
    """``rng.random()``: a double in [0, 1) from the generator at ``state``."""
    return next_double(fn, state)  # type: ignore[no-any-return]


@njit(cache=True)
def standard_normal(d_fn: int, u_fn: int, state: int) -> float:  # pragma: no cover - compiled
    """``rng.standard_normal()``: NumPy's ziggurat on the generator at ``state``.

    ``d_fn``, ``u_fn``: its ``next_double`` and ``next_uint64`` (:class:`Draws`).
    """
    while True:
        r = next_uint64(u_fn, state)
        idx = r & 0xFF
        r >>= 8
        sign = r & 0x1
        rabs = (r >> 1) & 0x000FFFFFFFFFFFFF
        x = rabs * wi_double[idx]
        if sign & 0x1:
            x = -x
        if rabs < ki_double[idx]:
            return x  # type: ignore[no-any-return]
        if idx == 0:
            while True:
                xx = -ziggurat_nor_inv_r * np.log1p(-next_double(d_fn, state))
                yy = -np.log1p(-next_double(d_fn, state))
                if yy + yy > xx * xx:
                    if (rabs >> 8) & 0x1:
                        return -(ziggurat_nor_r + xx)  # type: ignore[no-any-return]
                    return ziggurat_nor_r + xx  # type: ignore[no-any-return]
        elif (fi_double[idx - 1] - fi_double[idx]) * next_double(d_fn, state) + fi_double[
            idx
        ] < np.exp(-0.5 * x * x):
            return x  # type: ignore[no-any-return]


@njit(cache=True)
def normal_rows(d_fn: int, u_fn: int, states: np.ndarray, k: int) -> np.ndarray:  # pragma: no cover
    """``np.stack([rng.standard_normal(k) for rng in rows])``, shape (n, k) (for tests)."""
    out = np.empty((states.shape[0], k))
    for i in range(states.shape[0]):
        for j in range(k):
            out[i, j] = standard_normal(d_fn, u_fn, states[i])
    return out
