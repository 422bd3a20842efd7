"""Run a controller exported by ``hppo export`` on a robot: numpy and onnxruntime only.

    >>> import hppo.deploy
    >>> ctrl = hppo.deploy.load("outputs/export/<run>")     # doctest: +SKIP
    >>> u = ctrl.step(measurement)  # every ctrl.dt seconds  # doctest: +SKIP

Importing this package loads neither torch, stable-baselines3, numba, scipy,
gymnasium nor hydra; of the rest of hppo only the numpy modules of :mod:`hppo.plants`,
whose equations of motion (:mod:`hppo.plants.equations`) the model here runs as the
simulation compiles them (tested in a fresh interpreter).
"""

from __future__ import annotations

from hppo.deploy.runtime import DeployedController, load

__all__ = ["DeployedController", "load"]
