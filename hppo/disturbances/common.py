"""What the scenario modules share: sizes checked, set per row and drawn; rows' draws.

Sizes checked, set per batch row, drawn per episode and described; draws from each row's
generator; one value per state channel.

A scenario's size (a noise's standard deviation, a delay, a parameter's value) is one value
for every row or one per row (:func:`_levels`, :func:`_per_row`), or a range from which each
episode draws its own (:func:`_level_range`, :func:`_draw_levels`).  Numpy only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hppo.disturbances.base import Rngs
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import require


def _normal_rows(rngs: Rngs, k: int) -> FloatArray:
    """One standard-normal draw of size ``k`` from each row's generator, shape (n, k)."""
    return np.stack([r.standard_normal(k) for r in rngs]) if len(rngs) else np.zeros((0, k))


def _uniform_rows(rngs: Rngs, k: int) -> FloatArray:
    """One U(-1, 1) draw of size ``k`` from each row's generator, shape (n, k)."""
    return np.stack([r.uniform(-1.0, 1.0, k) for r in rngs]) if len(rngs) else np.zeros((0, k))


def _levels(name: str, value: Any, *, low: float = 0.0, high: float = np.inf,
            low_open: bool = False) -> FloatArray:  # fmt: skip
    """``value`` as a float array (0-d, or 1-d: one per row), every element checked in range."""
    v = np.asarray(value, dtype=np.float64)
    lo_ok = (v > low) if low_open else (v >= low)
    op = ">" if low_open else ">="
    rng = f"{op} {low:g}" + ("" if high == np.inf else f" and <= {high:g}")
    require(v.ndim <= 1 and bool(np.all(np.isfinite(v) & lo_ok & (v <= high))),
            f"{name} must be finite and {rng} (one value, or one per row), "
            f"got {value!r}")  # fmt: skip
    return v  # type: ignore[no-any-return]


def _per_row(v: FloatArray, n: int, name: str) -> FloatArray:
    """A 0-d or (n,) level as an (n,) array for a batch of ``n`` rows."""
    require(v.ndim == 0 or v.shape[0] == n,
            f"{name} has {v.size} values for a batch of {n} rows")  # fmt: skip
    return np.broadcast_to(v, (n,)).copy()


def _span(name: str, value: Any, *, low: float = 0.0, high: float = np.inf,
          low_open: bool = False) -> tuple[float, float]:  # fmt: skip
    """A ``[low, high]`` pair, both ends checked as a level and ``low <= high``.

    The ends are checked by :func:`_levels`.
    """
    pair = np.asarray(value, dtype=np.float64)
    require(pair.shape == (2,) and bool(pair[0] <= pair[1]),
            f"{name} must be [low, high] with low <= high, got {value!r}")  # fmt: skip
    _levels(name, pair.tolist(), low=low, high=high, low_open=low_open)
    return float(pair[0]), float(pair[1])


def _level_range(name: str, value: Any, *, low: float = 0.0, high: float = np.inf,
                 low_open: bool = False) -> tuple[float, float] | None:  # fmt: skip
    """A range of per-episode levels (:func:`_span`; None: not given)."""
    return None if value is None else _span(name, value, low=low, high=high, low_open=low_open)


def _draw_levels(span: tuple[float, float], rngs: Rngs) -> FloatArray:
    """One level per row, uniform in ``span``, from each row's generator."""
    lo, hi = span
    return np.array([lo + (hi - lo) * r.random() for r in rngs])


def _plain(v: FloatArray) -> Any:
    """A level for ``describe``: a float, or a list when it varies by row."""
    return float(v) if v.ndim == 0 else [float(a) for a in v]


def _per_kind(plant: Plant[Any] | None, names: tuple[str, ...],
              values: tuple[Any, ...]) -> dict[str, Any]:  # fmt: skip
    """Values by channel kind (angle, rate, position, velocity), as the plant has them.

    Without the position and velocity kinds once bound to a plant that has no such channel
    (the acrobot).
    """
    out = dict(zip(names, values))
    if plant is not None and 2 * len(plant.angle_index) == plant.n_state:
        out = {k: v for k, v in out.items() if not k.startswith(("position", "velocity"))}
    return out


def _channel_vector(plant: Plant[Any], angle: float, rate: float, position: float,
                    velocity: float) -> FloatArray:  # fmt: skip
    """One value per state channel, by what the channel measures."""
    v = np.full(plant.n_state, position)
    v[list(plant.angle_index)] = angle
    coords = [i for i in range(plant.n_state) if i not in plant.rate_index]
    for c, r in zip(coords, plant.rate_index):  # the rate of coordinate c is channel r
        v[r] = rate if c in plant.angle_index else velocity
    return v
