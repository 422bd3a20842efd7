"""The exported ONNX policy at run time (onnxruntime), checked when it is loaded."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hppo.deploy.schema import DeployError


def _first_line(e: BaseException) -> str:
    text = (str(e).strip().splitlines() or [type(e).__name__])[0]
    return text if len(text) <= 200 else text[:197] + "..."


class Policy:
    """The ONNX policy: raw observation in, applied input out.

    Normalisation and the action's scaling are in the graph; it acts every
    ``action_repeat`` periods and holds.

    Raises
    ------
    DeployError
        If onnxruntime cannot load ``path``, or the graph does not map a float32
        observation ``(1, obs_dim)`` to one finite input.
    """

    def __init__(self, path: Path, action_repeat: int, input_limit: float, obs_dim: int) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise ImportError("hppo.deploy runs the policy with onnxruntime: "
                              "pip install 'hppo[deploy]'") from None  # fmt: skip

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 4  # a refused file is our one-line error, not a log
        zero = np.zeros((1, obs_dim), dtype=np.float32)
        try:  # onnxruntime's errors are its own types: all of them mean "not this policy"
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            inputs = self.session.get_inputs()
            self.input = inputs[0].name if len(inputs) == 1 else ""
            out = np.asarray(self.session.run(None, {self.input: zero})[0]) if self.input else None
        except Exception as e:
            raise DeployError(f"policy.file {path.name!r} is not an ONNX model onnxruntime "
                              f"can run: {_first_line(e)}") from None  # fmt: skip
        if out is None:
            got = f"a graph of {len(inputs)} inputs"
        elif out.size != 1 or out.dtype.kind not in "iuf":
            got = f"an output of shape {out.shape} and dtype {out.dtype}"
        else:
            got = "" if np.isfinite(float(out.reshape(-1)[0])) else f"{out.reshape(-1)[0]!r}"
        if got:
            raise DeployError(f"policy.file {path.name!r} must map one float32 observation "
                              f"(1, {obs_dim}) to one finite input, got {got}")  # fmt: skip
        self.repeat = int(action_repeat)
        self.input_limit = float(input_limit)
        self.count = 0
        self.held = 0.0

    def reset(self) -> None:
        """A new episode: the next :meth:`act` evaluates the policy."""
        self.count = 0

    def act(self, obs: np.ndarray) -> float:
        """The policy's action as a fraction of the input limit (float32, in [-1, 1])."""
        if self.count == 0:
            u = self.session.run(None, {self.input: obs.reshape(1, -1)})[0]
            self.held = float(
                np.float32(np.float32(u.reshape(-1)[0]) / np.float32(self.input_limit))
            )
        self.count = (self.count + 1) % self.repeat
        return self.held
