"""State errors from the upright equilibrium, shared by the balance controllers."""

from __future__ import annotations

from typing import Any

import numpy as np

from hppo.plants.base import Plant, wrap_angle
from hppo.types import FloatArray


def state_error(plant: Plant[Any], x: FloatArray) -> FloatArray:
    r"""Error ``e = x - x_upright`` with the angles wrapped to (-pi, pi], shape (n, 4).

    The error has the same order as the state, so the plant's linearisation
    ``A, B`` at upright is also the linear model ``de/dt = A e + B u``.

    .. math::

        e_i = \operatorname{wrap}(x_i - x^\star_i) \text{ for angles},\qquad
        e_i = x_i - x^\star_i \text{ otherwise}

    Cart–pole: ``(x, x_dot, wrap(theta - pi), theta_dot)``; acrobot:
    ``(wrap(theta1 - pi), wrap(theta2), theta1_dot, theta2_dot)``.

    Parameters
    ----------
    plant : Plant
        Gives the upright state and which indices are angles.
    x : array_like, shape (n, 4) or (4,)
        States.

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> e = state_error(make_plant("cartpole"), [0.5, 0.0, -np.pi + 0.1, 0.0])
    >>> np.round(e, 6).tolist()
    [[0.5, 0.0, 0.1, 0.0]]
    """
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    if x.ndim != 2 or x.shape[1] != plant.n_state:
        raise ValueError(f"x must have shape (n, {plant.n_state}), got {x.shape}")
    up = plant.upright
    e = x - up
    ai = list(plant.angle_index)
    e[:, ai] = wrap_angle(e[:, ai])
    return e
