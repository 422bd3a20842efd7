"""Prototypes of library speed-ups, measured by the benchmarks; NOT library code.

``LeanBatchedVecEnv`` is :class:`hppo.envs.vector.BatchedVecEnv` with one
change in ``step_wait``: the per-row ``info`` dicts are built from arrays
computed once for the whole batch (one ``verticality`` call, one state copy,
``tolist()`` for the scalars) instead of ``EpisodeBatch.row_info(i)`` per
row, which calls ``plant.verticality`` (``np.atleast_2d`` + ``np.cos``) on a
single row ``n`` times per step.  Keys, values and types are unchanged
(``state`` becomes a row view of one fresh copy, still a float64 (4,) array
owned by nobody else).

``MinimalInfoBatchedVecEnv`` goes further: per-step infos carry only
``verticality`` (the one per-step key EpisodeLogger and run_episodes read);
``state``, ``input`` and ``time`` are only in the terminal rows' infos.  That
changes the info contract, so it would need an option (e.g. ``info="full" |
"minimal"``) in the library.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from hppo.envs.tasks import END_REASONS
from hppo.envs.vector import BatchedVecEnv


class LeanBatchedVecEnv(BatchedVecEnv):
    """BatchedVecEnv whose step infos are built batch-wise (same keys and values)."""

    minimal_info = False

    def _infos(self) -> list[dict[str, Any]]:
        b = self.batch
        vert = b.plant.verticality(b.x).tolist()
        if self.minimal_info:
            return [{"verticality": v} for v in vert]
        xs = b.x.copy()
        return [
            {"state": xs[i], "verticality": v, "input": u, "time": t}
            for i, (v, u, t) in enumerate(zip(vert, b.u.tolist(), b.t.tolist()))
        ]

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        reward, terminated, truncated, reason, success = self.batch.step(self._actions)
        self._actions = None
        done = terminated | truncated
        infos = self._infos()
        obs = self.batch.observe()
        rows = np.flatnonzero(done)
        if rows.size:
            b = self.batch
            for i in rows:
                inf = infos[i]
                if self.minimal_info:
                    inf.update(state=b.x[i].copy(), input=float(b.u[i]), time=float(b.t[i]))
                inf["terminal_observation"] = obs[i].copy()
                inf["TimeLimit.truncated"] = bool(truncated[i])
                inf["end_reason"] = END_REASONS[int(reason[i])]
                inf["is_success"] = bool(success[i])
            self.batch.reset_rows(rows)
            obs[rows] = self.batch.observe()[rows]
        return obs, reward.astype(np.float32), done, infos


class MinimalInfoBatchedVecEnv(LeanBatchedVecEnv):
    """Per-step infos with ``verticality`` only; full infos in terminal rows."""

    minimal_info = True
