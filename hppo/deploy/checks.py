"""The checks of :mod:`hppo.deploy.schema`: one error type, one-line messages.

Each check takes a value and the field it came from (``plant.dt``, ``balancer.K[2]``)
and returns the value as the runtime uses it, or raises :class:`DeployError` naming
the field, the value and what is allowed.  :func:`measurement` checks what
:meth:`hppo.deploy.DeployedController.step` is given.  numpy and the standard
library only.
"""

from __future__ import annotations

import math
from typing import Any, NoReturn

import numpy as np


class DeployError(ValueError):
    """A controller.json, policy file or measurement :mod:`hppo.deploy` refuses (one line)."""


def show(value: Any) -> str:
    """``repr(value)`` on one line (an array's too), cut to 60 characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def fail(field: str, allowed: str, value: Any) -> NoReturn:
    """Raise ``DeployError("<field> must be <allowed>, got <value>")``."""
    raise DeployError(f"{field} must be {allowed}, got {show(value)}")


def obj(value: Any, field: str) -> dict[str, Any]:
    """``value`` if it is a JSON object."""
    if not isinstance(value, dict):
        fail(field, "a JSON object", value)
    return value


def keys(d: dict[str, Any], field: str, required: tuple[str, ...],
         optional: tuple[str, ...] = ()) -> None:  # fmt: skip
    """Check that ``d`` has every ``required`` key and no key but those and ``optional``."""
    for k in required:
        if k not in d:
            raise DeployError(f"{field} is missing {k!r} (it needs {', '.join(required)})")
    extra = sorted(str(k) for k in d if k not in required and k not in optional)
    if extra:
        raise DeployError(f"{field} has the unknown key {extra[0]!r} (it takes "
                          f"{', '.join(required + optional)})")  # fmt: skip


def bounds(lo: float | None, hi: float | None, strict: bool, unit: str) -> str:
    """What :func:`number` allows, in words: "a finite number in (0, 1] [s]"."""
    u = f" [{unit}]" if unit else ""
    if lo is None and hi is None:
        return "a finite number" + u
    if hi is None:
        return f"a finite number {'>' if strict else '>='} {lo:g}{u}"
    if lo is None:
        return f"a finite number <= {hi:g}{u}"
    return f"a finite number in {'(' if strict else '['}{lo:g}, {hi:g}]{u}"


def number(v: Any, field: str, lo: float | None = None, hi: float | None = None,
           strict: bool = False, unit: str = "") -> float:  # fmt: skip
    """``float(v)`` if ``v`` is a finite number (no bool), >= ``lo`` (> if strict), <= ``hi``."""
    f = math.nan
    if isinstance(v, int | float) and not isinstance(v, bool):
        try:
            f = float(v)
        except OverflowError:  # a JSON integer beyond float
            f = math.inf
    ok = math.isfinite(f) and (lo is None or (f > lo if strict else f >= lo))
    if not (ok and (hi is None or f <= hi)):
        fail(field, bounds(lo, hi, strict, unit), v)
    return f


def integer(v: Any, field: str, lo: int, hi: int, why: str = "") -> int:
    """``v`` if it is a JSON integer in ``[lo, hi]`` (``why``: the bound's reason)."""
    if not (isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi):
        fail(field, f"a whole number from {lo} to {hi}{why}", v)
    return v


def listed(v: Any, field: str, n: int | None, what: str) -> list[Any]:
    """``v`` if it is a list (of ``n`` items, unless ``n`` is None)."""
    if not (isinstance(v, list) and (n is None or len(v) == n)):
        fail(field, f"a list of {'' if n is None else f'{n} '}{what}", v)
    return v


def vector(v: Any, field: str, n: int | None, lo: float | None = None,
           strict: bool = False) -> list[float]:  # fmt: skip
    """A list of ``n`` finite numbers (each >= ``lo``, > if ``strict``), as floats."""
    return [number(x, f"{field}[{i}]", lo, None, strict)
            for i, x in enumerate(listed(v, field, n, "numbers"))]  # fmt: skip


def matrix(v: Any, field: str, rows: int, cols: int) -> np.ndarray:
    """A list of ``rows`` lists of ``cols`` finite numbers, as a float64 array."""
    return np.array([vector(r, f"{field}[{i}]", cols)
                     for i, r in enumerate(listed(v, field, rows, f"rows of {cols} numbers"))],
                    dtype=np.float64).reshape(rows, cols)  # fmt: skip


def choice(v: Any, field: str, options: tuple[str, ...]) -> str:
    """``v`` if it is one of the strings ``options``."""
    if not (isinstance(v, str) and v in options):
        fail(field, "one of " + ", ".join(repr(o) for o in options), v)
    return v


def typed(v: Any, field: str, kind: type, what: str, none: bool = False) -> Any:
    """``v`` if it is a ``kind`` (or None, with ``none``); ``what`` names ``kind``."""
    if not (isinstance(v, kind) or (none and v is None)):
        fail(field, what + (" or null" if none else ""), v)
    return v


def kind_of(d: dict[str, Any], field: str, options: tuple[str, ...]) -> str:
    """The section ``d``'s ``kind``, one of ``options``."""
    keys(d, field, ("kind",), tuple(str(k) for k in d))
    return choice(d["kind"], f"{field}.kind", options)


def same(v: float, ref: float, field: str, what: str) -> None:
    """Check that ``v`` equals ``ref`` (relative 1e-9), ``what`` says what ``ref`` is."""
    if not math.isclose(v, ref, rel_tol=1e-9, abs_tol=1e-12):
        fail(field, f"{what}, {ref!r}", v)


def measurement(y: Any) -> np.ndarray:
    """The measurement ``y`` as float64 (4,): the state's 4 channels, each finite.

    Raises
    ------
    DeployError
        If it is not 4 real numbers (shape ``(4,)``) or one is not finite.
    """
    try:
        a = np.asarray(y)
    except (ValueError, TypeError):  # a ragged sequence
        a = np.asarray(None)
    if a.dtype.kind not in "iuf" or a.shape != (4,):
        raise DeployError(f"a measurement must be the state's 4 channels as finite numbers "
                          f"(shape (4,)), got {show(y)} (shape {a.shape}, dtype "
                          f"{a.dtype})")  # fmt: skip
    a = a.astype(np.float64)
    for i, v in enumerate(a.tolist()):  # math.isfinite: a tenth of np.isfinite's time here
        if not math.isfinite(v):
            raise DeployError(f"measurement channel {i} is not finite (the state's 4 channels "
                              f"must be finite numbers), got {show(y)}")  # fmt: skip
    return a
