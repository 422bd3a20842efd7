"""Stable-Baselines3 callbacks for ``hppo train``.

- :class:`EpisodeLogger`: one row per finished training episode into a CSV
  learning curve (``env_steps, wall_time, return, length, success,
  max_verticality, switched, switch_time``), a tqdm progress bar with the
  recent mean return and success rate, and ``train/...`` metrics.
- :class:`PeriodicEval`: every ``eval_every`` steps, deterministic episodes on
  a separate env with the current policy and observation statistics,
  logged as ``eval/...``.
- :class:`Checkpointer`: every ``every`` steps, ``checkpoints/step_<N>/``
  with ``model.zip``, ``vecnormalize.pkl`` and ``model_meta.json`` (a
  loadable model folder, and what ``resume=`` reads).

Returns are the raw task returns from :class:`~stable_baselines3.common.vec_env.VecMonitor`
(``info["episode"]``), never the normalised rewards PPO trains on.
Every callback returns True from ``_on_step``; :class:`EpisodeLogger` returns
False (stop) once ``max_episodes`` episodes have finished, if given.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

CURVE_COLUMNS: tuple[str, ...] = (
    "episode",
    "env_steps",
    "wall_time",
    "return",
    "length",
    "success",
    "max_verticality",
    "switched",
    "switch_time",
    "end_reason",
)


class EpisodeLogger(BaseCallback):
    """Learning-curve CSV, progress bar and ``train/...`` metrics.

    Parameters
    ----------
    csv_path : path
        Appended to if it exists (a resumed run copies the old rows first).
    total_steps : int
        For the progress bar.
    window : int
        Episodes in the running means shown and logged.
    progress : bool
        Show the tqdm bar (on stderr).
    max_episodes : int, optional
        Stop training after this many episodes (counting ``start_episode``).
    start_episode : int
        Episodes already in the CSV (resume).
    """

    def __init__(
        self,
        csv_path: str | Path,
        total_steps: int,
        *,
        window: int = 20,
        progress: bool = True,
        max_episodes: int | None = None,
        start_episode: int = 0,
    ) -> None:
        super().__init__()
        self.csv_path = Path(csv_path)
        self.total_steps = int(total_steps)
        self.window = int(window)
        self.progress = progress
        self.max_episodes = max_episodes
        self.episodes = int(start_episode)
        self.returns: deque[float] = deque(maxlen=self.window)
        self.successes: deque[float] = deque(maxlen=self.window)
        self._t0 = 0.0
        self._wall0 = 0.0
        self._max_v = np.zeros(0)
        self._file: Any = None
        self._writer: Any = None
        self._bar: Any = None
        self._steps0 = 0

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._max_v = np.full(n, -np.inf)
        new = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
        if not new:  # continue the wall clock of a resumed run
            with self.csv_path.open() as f:
                rows = list(csv.DictReader(f))
            self._wall0 = float(rows[-1]["wall_time"]) if rows else 0.0
        self._file = self.csv_path.open("a", newline="")
        self._writer = csv.writer(self._file)
        if new:
            self._writer.writerow(CURVE_COLUMNS)
        self._t0 = time.perf_counter()
        self._steps0 = self.num_timesteps
        if self.progress:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total_steps, initial=self.num_timesteps, unit="step",
                             dynamic_ncols=True, desc="train")  # fmt: skip

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals["infos"]
        dones = np.asarray(self.locals["dones"], dtype=bool)
        if "verticality" in infos[0]:  # per-step values (envs without an episode maximum)
            v = np.fromiter((i.get("verticality", np.nan) for i in infos), float, len(infos))
            self._max_v = np.fmax(self._max_v, v)
        wall = self._wall0 + time.perf_counter() - self._t0
        for i in np.flatnonzero(dones):
            info = infos[i]
            max_v = float(info.get("max_verticality", self._max_v[i]))
            ep = info.get("episode", {})
            # the task's return: VecMonitor's sum minus any hybrid shaping bonus
            ret = float(ep.get("r", np.nan)) - float(info.get("shaping_bonus", 0.0))
            length = int(ep.get("l", 0))
            success = bool(info.get("is_success", False))
            self.episodes += 1
            self.returns.append(ret)
            self.successes.append(float(success))
            st = info.get("switch_time", math.nan)
            self._writer.writerow([
                self.episodes, self.num_timesteps, f"{wall:.3f}", f"{ret:.6g}", length,
                int(success), f"{max_v:.6g}", int(bool(info.get("switched", False))),
                "" if st is None or not math.isfinite(st) else f"{st:.6g}",
                info.get("end_reason", ""),
            ])  # fmt: skip
            self._max_v[i] = -np.inf
        if dones.any():
            self._file.flush()
        if self._bar is not None:
            self._bar.update(self.num_timesteps - self._bar.n)
            if dones.any():
                self._bar.set_postfix(self.summary(), refresh=False)
        return self.max_episodes is None or self.episodes < self.max_episodes

    def summary(self) -> dict[str, Any]:
        """Episodes, and mean return / success rate over the last ``window`` episodes."""
        return {
            "episodes": self.episodes,
            "return": round(float(np.mean(self.returns)), 2) if self.returns else None,
            "success": round(float(np.mean(self.successes)), 2) if self.successes else None,
        }

    def _on_rollout_end(self) -> None:
        self.logger.record("train/episodes", self.episodes)
        if self.returns:
            self.logger.record("train/ep_return_mean", float(np.mean(self.returns)))
            self.logger.record("train/success_rate", float(np.mean(self.successes)))
        dt = time.perf_counter() - self._t0
        if dt > 0:
            self.logger.record("train/steps_per_second", (self.num_timesteps - self._steps0) / dt)

    def _on_training_end(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    @property
    def steps_per_second(self) -> float:
        dt = time.perf_counter() - self._t0
        return (self.num_timesteps - self._steps0) / dt if dt > 0 else math.nan


def run_episodes(
    predict: Callable[[np.ndarray], np.ndarray],
    venv: VecEnv,
    max_steps: int,
    seed: int | None = None,
) -> dict[str, np.ndarray]:
    """One episode per row of ``venv`` with ``predict(obs) -> actions``.

    Returns per-episode arrays ``return, length, success, max_verticality,
    switched`` (one entry per row; rows that finish early are then ignored).
    """
    n = venv.num_envs
    if seed is not None:
        venv.seed(seed)
    obs = venv.reset()
    ret = np.zeros(n)
    length = np.zeros(n, dtype=np.int64)
    success = np.zeros(n, dtype=bool)
    switched = np.zeros(n, dtype=bool)
    max_v = np.full(n, -np.inf)
    running = np.ones(n, dtype=bool)
    for _ in range(max_steps):
        step = venv.step(predict(np.asarray(obs)))
        obs, reward, dones, infos = step
        if "verticality" in infos[0]:
            v = np.fromiter((i.get("verticality", np.nan) for i in infos), float, n)
            max_v = np.where(running, np.fmax(max_v, v), max_v)
        ret += np.where(running, reward, 0.0)
        length += running
        for i in np.flatnonzero(np.asarray(dones) & running):
            success[i] = bool(infos[i].get("is_success", False))
            switched[i] = bool(infos[i].get("switched", False))
            max_v[i] = infos[i].get("max_verticality", max_v[i])
        running &= ~np.asarray(dones, dtype=bool)
        if not running.any():
            break
    return {"return": ret, "length": length, "success": success, "max_verticality": max_v,
            "switched": switched}  # fmt: skip


class PeriodicEval(BaseCallback):
    """Deterministic evaluation every ``eval_every`` steps, logged as ``eval/...``.

    Parameters
    ----------
    make_env : callable
        ``make_env(n) -> VecEnv`` builds the raw (un-normalised) evaluation env
        with ``n`` rows; observations are normalised with the training
        VecNormalize statistics at the time of each evaluation.
    eval_every, episodes : int
    max_steps : int
        The task's episode length in steps.
    seed : int
        Evaluation seed (fixed, so successive evaluations see the same starts).
    best_folder : path, optional
        Keep the model with the best evaluation so far there (success rate,
        then mean return), as SB3's ``EvalCallback`` keeps ``best_model``: PPO
        can get worse with more training, and the best evaluated policy is the
        one to use.
    meta : dict, optional
        Metadata saved with the best model.
    stop_when : callable, optional
        ``stop_when(evaluation) -> bool``: stop training once an evaluation
        passes it (see :func:`stop_when_at_least`); ``stopped`` then holds that
        evaluation with its step count and the wall time since training began.
    max_seconds : float, optional
        Stop training after this much wall time (``stopped`` records it).
    """

    def __init__(
        self,
        make_env: Callable[[int], VecEnv],
        eval_every: int,
        episodes: int,
        max_steps: int,
        seed: int = 10_000,
        best_folder: str | Path | None = None,
        meta: dict[str, Any] | None = None,
        stop_when: Callable[[dict[str, float]], bool] | None = None,
        max_seconds: float | None = None,
    ) -> None:
        super().__init__()
        self.stop_when = stop_when
        self.max_seconds = max_seconds
        self.stopped: dict[str, Any] | None = None
        self._t0 = math.nan
        self.best_folder = None if best_folder is None else Path(best_folder)
        self.meta = dict(meta or {})
        self.best: tuple[float, float] | None = None
        self.make_env = make_env
        self.eval_every = int(eval_every)
        self.episodes = int(episodes)
        self.max_steps = int(max_steps)
        self.seed = seed
        self._next = 0
        self._env: VecEnv | None = None
        self.history: list[dict[str, float]] = []

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()
        if self.eval_every > 0:
            self._next = (self.num_timesteps // self.eval_every + 1) * self.eval_every

    def _on_step(self) -> bool:
        wall = time.perf_counter() - self._t0
        if self.max_seconds is not None and wall > self.max_seconds:
            self.stopped = {"reason": "max_seconds", "env_steps": self.num_timesteps,
                            "wall_time": wall}  # fmt: skip
            return False
        if self.eval_every > 0 and self.episodes > 0 and self.num_timesteps >= self._next:
            self._next += self.eval_every
            out = self.evaluate()
            if self.stop_when is not None and self.stop_when(out):
                self.stopped = {"reason": "stop_when", "env_steps": self.num_timesteps,
                                "wall_time": time.perf_counter() - self._t0, **out}  # fmt: skip
                return False
        return True

    def evaluate(self) -> dict[str, float]:
        if self._env is None:
            self._env = self.make_env(self.episodes)
        norm = self.model.get_vec_normalize_env()

        def predict(obs: np.ndarray) -> np.ndarray:
            o = norm.normalize_obs(obs) if isinstance(norm, VecNormalize) else obs
            a, _ = self.model.predict(o, deterministic=True)
            return a  # type: ignore[no-any-return]

        r = run_episodes(predict, self._env, self.max_steps, self.seed)
        out = {
            "eval/mean_return": float(np.mean(r["return"])),
            "eval/success_rate": float(np.mean(r["success"])),
            "eval/mean_length": float(np.mean(r["length"])),
            "eval/max_verticality": float(np.mean(r["max_verticality"])),
            "eval/switch_rate": float(np.mean(r["switched"])),
        }
        for k, v in out.items():
            self.logger.record(k, v)
        self.logger.dump(self.num_timesteps)
        self.history.append({"env_steps": float(self.num_timesteps), **out})
        score = (out["eval/success_rate"], out["eval/mean_return"])
        if self.best_folder is not None and (self.best is None or score > self.best):
            self.best = score
            save_model(self.best_folder, self.model, {**self.meta, "best_eval": out})
        return out


EVAL_METRICS: tuple[str, ...] = (
    "eval/mean_return",
    "eval/success_rate",
    "eval/mean_length",
    "eval/max_verticality",
    "eval/switch_rate",
)


def stop_when_at_least(metric: str, bar: float) -> Callable[[dict[str, float]], bool]:
    """A ``stop_when`` predicate: the evaluation's ``metric`` is ``>= bar``.

    >>> stop_when_at_least("eval/mean_return", 475)({"eval/mean_return": 500.0})
    True
    """
    if metric not in EVAL_METRICS:
        raise ValueError(
            f"stop_metric: unknown metric {metric!r}; choose one of {list(EVAL_METRICS)}"
        )
    return lambda out: bool(out[metric] >= bar)


def save_model(
    folder: str | Path, model: Any, meta: dict[str, Any], num_timesteps: int | None = None
) -> Path:
    """Write ``model.zip``, ``vecnormalize.pkl`` (if any), ``model_meta.json`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    norm = model.get_vec_normalize_env()
    if norm is not None:
        norm.save(str(folder / "vecnormalize.pkl"))
    meta = {**meta, "num_timesteps": int(model.num_timesteps if num_timesteps is None
                                          else num_timesteps)}  # fmt: skip
    (folder / "model_meta.json").write_text(json.dumps(meta, indent=2, default=str))
    return folder


class Checkpointer(BaseCallback):
    """Save a loadable model folder every ``every`` steps under ``folder/step_<N>``."""

    def __init__(self, folder: str | Path, every: int, meta: dict[str, Any]) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.every = int(every)
        self.meta = meta
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every + 1) * self.every if self.every > 0 else 0

    def _on_step(self) -> bool:
        if self.every > 0 and self.num_timesteps >= self._next:
            self._next += self.every
            self.save()
        return True

    def save(self) -> Path:
        steps = self.model.num_timesteps  # also right when called outside on_step (Ctrl-C)
        return save_model(checkpoint_dir(self.folder, steps), self.model, self.meta)


def checkpoint_dir(folder: str | Path, steps: int) -> Path:
    return Path(folder) / f"step_{int(steps):010d}"


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The ``checkpoints/step_<N>`` folder with the most steps in a run folder, if any."""
    ck = sorted((Path(run_dir) / "checkpoints").glob("step_*/model.zip"))
    return ck[-1].parent if ck else None
