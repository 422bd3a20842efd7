"""Argument checks with messages that name the argument, the bound and the value given.

The one home of the toolkit's "must be positive" checks (numpy only).
"""

from __future__ import annotations

import math
from typing import Any


def require(cond: bool, msg: str) -> None:
    """Raise ``ValueError(msg)`` unless ``cond``."""
    if not cond:
        raise ValueError(msg)


def positive(name: str, value: Any, unit: str = "", *, allow_zero: bool = False) -> float:
    """``float(value)`` if it is finite and > 0 (>= 0 with ``allow_zero``), else ValueError.

    >>> positive("phi", 0.5)
    0.5
    >>> positive("eta", -1.0, "N", allow_zero=True)
    Traceback (most recent call last):
    ...
    ValueError: eta must be finite and >= 0 [N], got -1.0
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        op = ">=" if allow_zero else ">"
        where = f" [{unit}]" if unit else ""
        raise ValueError(f"{name} must be finite and {op} 0{where}, got {value!r}")
    return v


#: the largest count a size may have: numpy's and the compiled loops' int64
INT64_MAX = 2**63 - 1


def count(name: str, value: Any, minimum: int = 1) -> int:
    """``int(value)`` if it is a whole number in ``[minimum, 2**63 - 1]``, else ValueError.

    For the sizes a user gives (episodes, seeds, copies, samples): a count
    beyond int64 cannot even index an array.

    >>> count("episodes", 20)
    20
    >>> count("seeds", 0)
    Traceback (most recent call last):
    ...
    ValueError: seeds must be a whole number from 1 to 9223372036854775807, got 0
    """
    try:
        whole = not isinstance(value, bool) and int(value) == value
    except (TypeError, ValueError, OverflowError):
        whole = False
    if not (whole and minimum <= int(value) <= INT64_MAX):
        raise ValueError(f"{name} must be a whole number from {minimum} to {INT64_MAX}, "
                         f"got {value!r}")  # fmt: skip
    return int(value)
