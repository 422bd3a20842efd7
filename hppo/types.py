"""Typed aliases shared across hppo (one module, as in Stable-Baselines3)."""

from __future__ import annotations

from typing import Union

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
#: A parameter that is either one value or one value per batch row.
FloatLike = Union[float, FloatArray]
