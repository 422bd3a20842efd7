"""Run a controller exported by ``hppo export`` on a robot: numpy and onnxruntime only.

    >>> import hppo.deploy
    >>> ctrl = hppo.deploy.load("outputs/export/<run>")     # doctest: +SKIP
    >>> u = ctrl.step(measurement)  # every ctrl.dt seconds  # doctest: +SKIP

:func:`load` checks the folder's ``controller.json`` against the schema of
:mod:`hppo.deploy.schema` (its docstring lists every field, its unit and its range:
e.g. ``plant.dt`` in (0, 1] s, ``plant.input_limit`` in (0, 1e4] N or N m,
``action_repeat`` a whole number >= 1 with ``action_repeat * dt <= 1 s``,
``policy.file`` a plain ``.onnx`` file name in the folder) and dry-runs the ONNX
policy; :meth:`~DeployedController.step` takes the state's 4 channels as finite
numbers.  What is refused raises :class:`DeployError` (a ``ValueError``) with one
line naming the field, the value and what is allowed; ``load(folder,
on_bad_measurement="zero")`` makes a bad measurement give the input 0 instead.  The
input returned is always finite and within ``±ctrl.input_limit``.

Importing this package loads neither torch, stable-baselines3, numba, scipy,
gymnasium nor hydra; of the rest of hppo only the numpy modules of :mod:`hppo.plants`,
whose equations of motion (:mod:`hppo.plants.equations`) the model here runs as the
simulation compiles them (tested in a fresh interpreter).
"""

from __future__ import annotations

from hppo.deploy.checks import DeployError
from hppo.deploy.runtime import DeployedController, load

__all__ = ["DeployError", "DeployedController", "load"]
