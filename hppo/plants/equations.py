"""The plants' equations of motion, for one state, in plain Python: their only source.

:mod:`hppo.plants.kernels` compiles these functions with numba (inlined into every
compiled step), and :mod:`hppo.deploy` runs them as they are, with the ``math`` module
alone, so that an exported controller's model is the simulation's model without numba.

Each takes the state, the input ``u``, the generalised external forces ``(w0, w1)`` and
the parameters as scalars in the order of the plant's parameter dataclass fields (one
row of :meth:`hppo.plants.base.PlantParams.matrix`), and returns ``dx/dt``.  The
equations are those of each plant's module docstring (:mod:`hppo.plants.cartpole`,
:mod:`hppo.plants.acrobot`; the pendubot, :mod:`hppo.plants.pendubot`, is the acrobot's
with the input on the shoulder).
"""

from __future__ import annotations

import math

from hppo.plants.records import COULOMB_SLOPE


def cartpole(
    s0: float, s1: float, s2: float, s3: float, u: float, w0: float, w1: float, mc: float,
    mp: float, length: float, inertia: float, g: float, bx: float, bth: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Cart-pole derivatives; parameters in the order of the fields of its parameters.

    The order of :class:`~hppo.plants.cartpole.CartPoleParams` (cart and pole mass, pole
    length and inertia, gravity, cart and pole friction).
    """
    s, c = math.sin(s2), math.cos(s2)
    ml = mp * length
    m11 = mc + mp
    m12 = ml * c
    m22 = inertia + mp * length**2
    f1 = u - bx * s1 + ml * s3**2 * s + w0
    f2 = -bth * s3 - ml * g * s + w1
    det = m11 * m22 - m12 * m12
    return s1, (m22 * f1 - m12 * f2) / det, s3, (m11 * f2 - m12 * f1) / det


def acrobot(
    th1: float, th2: float, d1t: float, d2t: float, u: float, w0: float, w1: float, m1: float,
    m2: float, l1: float, l2: float, lc1: float, lc2: float, i1: float, i2: float, g: float,
    b1: float, b2: float, cf1: float, cf2: float, ir: float, gr: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Acrobot derivatives; parameters in the order of the fields of its parameters.

    The order of :class:`~hppo.plants.acrobot.AcrobotParams` (the second link's length
    ``l2`` is not in the equations).

    Spong's "book" form (as Gymnasium's Acrobot-v1): the first row of
    ``M qdd = f`` solved for ``qdd1`` and substituted into the second.  The
    rotor inertia ``Ir`` adds constants to ``M`` and Coulomb friction
    ``cf atan(COULOMB_SLOPE qdot)`` to the joint torques; at their default 0
    the rotor terms add exact zeros and the friction's ``atan`` is skipped, so the
    presets without them are unchanged bit for bit.
    """
    # atan only where there is Coulomb friction: it costs about a third of a derivative
    fc1 = cf1 * math.atan(COULOMB_SLOPE * d1t) if cf1 != 0.0 else 0.0
    fc2 = cf2 * math.atan(COULOMB_SLOPE * d2t) if cf2 != 0.0 else 0.0
    tau1 = -b1 * d1t - fc1 + w0
    tau2 = u - b2 * d2t - fc2 + w1
    c2, s2 = math.cos(th2), math.sin(th2)
    h = m2 * l1 * lc2
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2 + (1.0 + gr * gr) * ir
    d2 = m2 * (lc2**2 + l1 * lc2 * c2) + i2 - gr * ir
    d22 = m2 * lc2**2 + i2 + gr * gr * ir
    phi2 = m2 * lc2 * g * math.sin(th1 + th2)
    phi1 = (
        -h * d2t**2 * s2
        - 2 * h * d2t * d1t * s2
        + (m1 * lc1 + m2 * l1) * g * math.sin(th1)
        + phi2
        - tau1
    )
    dd2 = (tau2 + d2 / d1 * phi1 - h * d1t**2 * s2 - phi2) / (d22 - d2**2 / d1)
    dd1 = -(d2 * dd2 + phi1) / d1
    return d1t, d2t, dd1, dd2


def pendubot(
    th1: float, th2: float, d1t: float, d2t: float, u: float, w0: float, w1: float,
    *params: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Pendubot derivatives: :func:`acrobot` with no elbow torque and ``u`` on the shoulder.

    Parameters as :func:`acrobot`'s; the input is added to the shoulder's generalised
    force ``w0`` (:func:`hppo.plants.kernels._f` routes it alike in compiled code).
    """
    return acrobot(th1, th2, d1t, d2t, 0.0, w0 + u, w1, *params)
