"""Stable-Baselines3 PPO built from :class:`~hppo.rl.settings.PPOSettings` (presets there).

:class:`HppoPPO` is SB3's PPO, compiled by default (``ppo.update``);
:func:`build_ppo` builds it for a vector env.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

from hppo.rl.settings import (
    PRESETS,
    SCHEDULES,
    UPDATES,
    PPOSettings,
    _check_update,
)

#: the policies' activations, by name (:data:`hppo.rl.settings.ACTIVATION_NAMES`)
ACTIVATIONS: dict[str, type[torch.nn.Module]] = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}
__all__ = ["ACTIVATIONS", "PRESETS", "SCHEDULES", "UPDATES", "HppoPPO", "PPOSettings",
           "build_ppo", "linear_schedule", "one_torch_thread"]  # fmt: skip


def one_torch_thread() -> None:
    """Run torch and the BLAS libraries on one thread, as every hppo command does.

    The networks here are tiny (2 x 64): a second intra-op thread saves
    nothing and, on a machine whose cores are busy with a sweep or a second
    job, spin-waiting threads make each small matmul slow (an earlier
    session's profile: ``benchmarks/README.md``, "Measurement history").  The
    compiled update's matrix products go to NumPy's and SciPy's OpenBLAS
    (through numba), which start a thread per core unless told otherwise:
    ``threadpoolctl`` limits them to one.  It can only limit a library that is
    loaded, so SciPy's BLAS (what numba's compiled matrix products call) is
    loaded first: left to itself it ran a second thread that spun at some 40 %
    of a core beside every training process.
    """
    torch.set_num_threads(1)
    import scipy.linalg.cython_blas  # noqa: F401  (loads SciPy's OpenBLAS to limit it)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")


def linear_schedule(initial: float) -> Callable[[float], float]:
    """``progress_remaining * initial``: SB3's schedule for a linear decay to 0.

    >>> linear_schedule(1e-3)(0.25)
    0.00025
    """
    return functools.partial(_scaled, float(initial))


def _scaled(initial: float, progress_remaining: float) -> float:
    return initial * progress_remaining


class HppoPPO(PPO):
    """Stable-Baselines3's PPO with the same algorithm, compiled by default.

    ``update="compiled"`` (``ppo.update=compiled``, :class:`PPOSettings`' default)
    collects rollouts with the compiled forward pass
    (:func:`hppo.rl.compiled_rollouts.collect_rollouts`) and replaces SB3's update by
    :func:`hppo.rl.compiled_update.train_compiled`: the same algorithm in numba
    loops, equal to float32 rounding rather than bit for bit; its learning results
    match SB3's over seeds (``benchmarks/update_equivalence.py``) and its speed is
    measured by ``benchmarks/ppo_throughput.py``.

    ``update="torch"`` is SB3's own code, with two changes that leave every number
    as SB3 computes it (the parameters after training are bit-identical, checked in
    the tests):

    - Adam runs its ``foreach`` implementation (one call over all tensors
      instead of a Python loop over them; :func:`build_ppo` sets it);
    - inside :meth:`train`, torch does not re-validate the distribution
      built for every minibatch (``Distribution.set_default_validate_args``);
      the rollouts, where a NaN policy would first show, keep validation.

    Its ``save`` still writes an ordinary PPO zip (``PPO.load`` reads it), but
    hppo stores models with :func:`hppo.rl.model_io.save_model`, which pickles
    nothing.  (Its speed against SB3's PPO, from an earlier session:
    ``benchmarks/README.md``, "Measurement history".)
    """

    def __init__(self, *args: Any, update: str = "torch", **kwargs: Any) -> None:
        self.update = _check_update(update)
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_flat_policy"]

    def collect_rollouts(self, env: VecEnv, callback: Any, rollout_buffer: Any,
                         n_rollout_steps: int) -> bool:  # fmt: skip
        """SB3's ``collect_rollouts``; ``update="compiled"``: the policy's forward pass compiled.

        The compiled one is :func:`hppo.rl.compiled_rollouts.collect_rollouts`.
        """
        if self.update == "compiled":
            from hppo.rl.compiled_rollouts import collect_rollouts

            return collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps)
        return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)

    def train(self) -> None:
        """SB3's ``train``, the minibatches' distributions not validated; or the compiled update.

        ``update="compiled"``: :func:`hppo.rl.compiled_update.train_compiled`.
        """
        if self.update == "compiled":
            from hppo.rl.compiled_update import train_compiled

            train_compiled(self)
            return
        validate = torch.distributions.Distribution._validate_args
        torch.distributions.Distribution.set_default_validate_args(False)
        try:
            super().train()
        finally:
            torch.distributions.Distribution.set_default_validate_args(validate)


def build_ppo(
    venv: VecEnv,
    settings: PPOSettings,
    seed: int | None = None,
    tensorboard_log: str | Path | None = None,
    *,
    dt: float = 0.02,
    verbose: int = 0,
    plain: bool = False,
) -> PPO:
    """A fresh SB3 PPO (:class:`HppoPPO`) on ``venv`` (already wrapped in VecNormalize if wanted).

    Parameters
    ----------
    venv : VecEnv
    settings : PPOSettings
    seed : int, optional
    tensorboard_log : path, optional
        Folder for TensorBoard event files.
    dt : float
        The plant's control period, for ``gamma=None`` (see :meth:`PPOSettings.gamma_for`).
    plain : bool
        SB3's own ``PPO`` class and Adam settings instead of :class:`HppoPPO`
        (``settings.update`` is then SB3's): the baseline of the benchmarks.
    """
    s = settings
    n_steps = s.n_steps(venv.num_envs)
    if (n_steps * venv.num_envs) % s.batch_size:
        raise ValueError(
            f"ppo batch_size ({s.batch_size}) should divide the rollout batch "
            f"({n_steps * venv.num_envs}); SB3 would train on a truncated minibatch"
        )
    lr: float | Callable[[float], float] = s.learning_rate
    clip: float | Callable[[float], float] = s.clip_range
    if s.schedule == "linear":  # SB3 passes progress_remaining: 1 at the start, 0 at the end
        lr, clip = linear_schedule(s.learning_rate), linear_schedule(s.clip_range)
    policy_kwargs = {
        "net_arch": {"pi": list(s.pi_layers), "vf": list(s.vf_layers)},
        "activation_fn": ACTIVATIONS[s.activation],
    }
    cls: type[PPO] = PPO
    kw: dict[str, Any] = {}
    if not plain:  # SB3's Adam eps (its default), in the foreach implementation
        policy_kwargs["optimizer_kwargs"] = {"eps": 1e-5, "foreach": True}
        cls, kw = HppoPPO, {"update": s.update}
    return cls(
        "MlpPolicy",
        venv,
        learning_rate=lr,
        n_steps=n_steps,
        batch_size=s.batch_size,
        n_epochs=s.n_epochs,
        gamma=s.gamma_for(dt),
        gae_lambda=s.gae_lambda,
        clip_range=clip,
        ent_coef=s.ent_coef,
        vf_coef=s.vf_coef,
        max_grad_norm=s.max_grad_norm,
        target_kl=s.target_kl,
        policy_kwargs=policy_kwargs,
        tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
        seed=seed,
        device=s.device,
        verbose=verbose,
        **kw,
    )
