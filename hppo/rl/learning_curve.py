"""The learning curve of ``hppo train``: one CSV row per finished training episode.

- :class:`EpisodeLogger`: the callback that writes ``learning_curve.csv``
  (:data:`CURVE_COLUMNS`: ``episode, env_steps, wall_time, return, length, success,
  max_verticality, switched, switch_time, end_reason``), shows a tqdm progress bar
  with the recent mean return and success rate, and logs ``train/...`` metrics; it
  stops training (its ``_on_step`` returns False) once ``max_episodes`` episodes have
  finished, if given.
- :func:`copy_curve`: the rows a resumed run starts from (those up to its checkpoint).

Returns are the raw task returns from :class:`~stable_baselines3.common.vec_env.VecMonitor`
(``info["episode"]``), never the normalised rewards PPO trains on.
"""

from __future__ import annotations

import csv
import math
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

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
        """Environment steps per second of wall time since training started (NaN before)."""
        dt = time.perf_counter() - self._t0
        return (self.num_timesteps - self._steps0) / dt if dt > 0 else math.nan


def copy_curve(src: Path, dst: Path, max_steps: int) -> int:
    """Copy the learning-curve rows with env_steps <= ``max_steps``; returns their count."""
    if not src.is_file():
        return 0
    with src.open() as f:
        rows = [r for r in csv.DictReader(f) if int(r["env_steps"]) <= max_steps]
    with dst.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(CURVE_COLUMNS))
        w.writeheader()
        w.writerows(rows)
    return len(rows)
