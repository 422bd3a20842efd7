"""Memory a command will hold, estimated from the sizes it is given, before it allocates.

Every command that allocates in proportion to a size a user sets checks here
first, and refuses with one line instead of a numpy ``MemoryError`` (or an
exhausted machine) later::

    episodes=1000000000000 of 2001 samples (20 s at plant.dt=0.01 s) would need about
    73 PiB of memory (78 KiB per episode); this machine has 22 GiB available: use ...

Each size becomes a :class:`Need` (how many units, bytes per unit);
:func:`require_memory` adds them up and compares the total with the memory
the machine has available (:func:`available_memory`).  The estimates are of
what each command holds at its peak:

- an evaluation episode (``hppo evaluate``, ``hppo compare``'s cells and
  noise figure, ``hppo linearize``'s hand-over samples): its record,
  :func:`~hppo.evaluation.simulate.recorded_values` float64 per sample, the
  working arrays of :func:`~hppo.evaluation.metrics.episode_metrics`
  (:data:`METRICS_VALUES` per sample) and what a row costs whatever its
  length (:data:`ROW_BYTES`: its generator, its state, its row of the tables);
- a training run (``hppo train``, each of ``hppo compare``'s): its env copies
  (:data:`ENV_ROW_BYTES` each), its evaluation episodes (:data:`ROW_BYTES`),
  the rollout buffer and the networks with their optimiser state.

``tests/runs/test_guards.py`` checks the evaluation estimate against
the tracemalloc peak of a real ``hppo evaluate`` (within a factor of 3).
"""

from __future__ import annotations

import dataclasses
import itertools
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hppo.config.base import ConfigError
from hppo.plants.base import Plant
from hppo.task_spec import TaskSpec
from hppo.validation import count

#: float64 values :func:`~hppo.evaluation.metrics.episode_metrics` holds per sample at its
#: peak besides the record (absolute errors, masks, the masked copies of the effort and
#: hold metrics); tracemalloc: 36-45 bytes per sample over the record's 40
METRICS_VALUES = 6
#: bytes an episode row holds whatever its length: its generator (a numpy Generator, PCG64
#: and SeedSequence), its state and the controller's and estimator's rows, its row of the
#: per-episode tables; tracemalloc: about 3 kB per row of 20 000 episodes of 0.02 s
ROW_BYTES = 4096
#: bytes a row of ``hppo compare``'s per-episode table holds (about 25 columns, copied
#: when the cells' tables are put together)
TABLE_ROW_BYTES = 1024
#: bytes a composed training config holds while ``hppo compare`` waits to train it
CONFIG_BYTES = 16 * 1024
#: bytes per sample of an episode whose trajectory is kept (``trajectories.csv``: about 15
#: columns, built once and copied once by pandas)
TRAJECTORY_BYTES = 2 * 15 * 8
#: bytes a training env copy holds: its generator, state, observation and info rows, the
#: monitor's and the hybrid's per-row arrays; tracemalloc: about 1 kB
ENV_ROW_BYTES = 4096
#: float32 values the rollout buffer keeps per transition besides the observation and
#: action (reward, return, episode start, value, log-probability, advantage), times the
#: copies PPO's update makes of the whole rollout (flattened, as tensors)
TRANSITION_SCALARS, ROLLOUT_COPIES = 6, 3
#: bytes per network parameter: float32 weight, gradient and Adam's two moments
PARAMETER_BYTES = 16
UNITS = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB", "ZiB", "YiB")


def available_memory() -> int | None:
    """Bytes this machine can still give, or None if nothing says.

    ``MemAvailable`` of ``/proc/meminfo``, else the free physical pages (``os.sysconf``);
    None if neither says.
    """
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units, to two significant digits.

    >>> format_bytes(3.2e13), format_bytes(1536), format_bytes(12), format_bytes(1e30)
    ('29 TiB', '1.5 KiB', '12 B', '8.3e+05 YiB')
    """
    v, k = float(n), 0
    while v >= 1024 and k < len(UNITS) - 1:
        v, k = v / 1024, k + 1
    if v >= 10_000:  # beyond the largest unit
        return f"{v:.2g} {UNITS[k]}"
    return f"{v:.0f} {UNITS[k]}" if v >= 10 or k == 0 else f"{v:.1f} {UNITS[k]}"


@dataclasses.dataclass(frozen=True)
class Need:
    """Memory a command holds in proportion to one size it was given."""

    #: the size as the user sets it, e.g. ``episodes=1000``, and what each unit is
    size: str
    count: float
    #: bytes per unit
    each: float
    #: the unit (``episode``, ``training env``), for the message
    unit: str
    #: what to do if it does not fit, e.g. ``use fewer episodes``
    fix: str

    @property
    def total(self) -> float:
        """The bytes held in all: ``count`` times ``each``."""
        return self.count * self.each


def require_memory(needs: Sequence[Need], available: int | None = None) -> float:
    """The total of ``needs`` [bytes], refused if the machine has not that much available.

    :class:`ConfigError` naming the largest if the total is more than the machine has
    available (``available``: :func:`available_memory`).

    Without a figure for the available memory nothing is refused.
    """
    total = sum(n.total for n in needs)
    avail = available_memory() if available is None else available
    if avail is None or total <= avail or not needs:
        return total
    worst = max(needs, key=lambda n: n.total)
    raise ConfigError(
        f"{worst.size} would need about {format_bytes(total)} of memory "
        f"({format_bytes(worst.each)} per {worst.unit}); this machine has "
        f"{format_bytes(avail)} available: {worst.fix}"
    )


# -------------------------------------------------------------------------- evaluation
def samples(plant: Plant[Any], spec: TaskSpec) -> int:
    """Samples an evaluation episode records (``max_steps + 1``)."""
    return int(spec.max_steps(plant.dt)) + 1


def episode_bytes(plant: Plant[Any], spec: TaskSpec, *, metrics: bool = True) -> float:
    """What one evaluation episode of ``spec`` on ``plant`` holds.

    Its record, the metrics' working arrays (``metrics``) and its row.
    """
    from hppo.evaluation.simulate import recorded_values  # the simulation's modules: numba

    values = recorded_values(plant)[0] + (METRICS_VALUES if metrics else 0)
    return samples(plant, spec) * 8.0 * values + ROW_BYTES


def _episode_size(name: str, n: int, plant: Plant[Any], spec: TaskSpec) -> str:
    """``episodes=20 of 2001 samples (20 s at plant.dt=0.01 s)``."""
    K = samples(plant, spec)
    return (f"{name}={n} of {K if K < 10**7 else f'{K:.3g}'} samples ({spec.episode_time:g} s "
            f"at plant.dt={plant.dt:g} s)")  # fmt: skip


def evaluation_needs(
    plant: Plant[Any], spec: TaskSpec, episodes: int, trajectories: int, *,
    size: str = "episodes", metrics: bool = True,
    fix: str = "a shorter task.duration or a longer plant.dt",
) -> list[Need]:  # fmt: skip
    """What ``episodes`` episodes of :func:`~hppo.evaluation.simulate.simulate` hold.

    The first ``trajectories`` with their full states, and (``metrics``) their metrics.

    ``size``: the name the user sets the number of episodes by; ``fix``: what else
    shortens an episode.
    """
    from hppo.evaluation.simulate import recorded_values

    K = samples(plant, spec)
    kept = min(trajectories, episodes)
    return [
        Need(_episode_size(size, episodes, plant, spec), episodes,
             episode_bytes(plant, spec, metrics=metrics), "episode", f"use fewer {size}, {fix}"),
        Need(f"experiment.trajectories={trajectories}", kept,
             K * (8.0 * recorded_values(plant)[1] + TRAJECTORY_BYTES), "kept trajectory",
             "keep fewer trajectories"),
    ]  # fmt: skip


# ---------------------------------------------------------------------------- training
def network_parameters(inputs: int, layers: Sequence[int], outputs: int) -> int:
    """Weights and biases of a fully connected network.

    >>> network_parameters(5, [64, 64], 1)
    4609
    """
    sizes = [inputs, *layers, outputs]
    return sum((a + 1) * b for a, b in itertools.pairwise(sizes))


def training_needs(plant: Plant[Any], settings: Any, *, n_envs: int, eval_episodes: int,
                   scenarios: int, envs_key: str = "experiment.n_envs",
                   eval_key: str = "eval_episodes") -> list[Need]:  # fmt: skip
    """What a training run holds: env copies, evaluation episodes, rollout buffer, networks.

    ``n_envs`` env copies, ``eval_episodes`` evaluation episodes under each of
    ``scenarios``, the rollout buffer and the networks.

    ``settings``: its :class:`~hppo.rl.ppo.PPOSettings`; ``envs_key``, ``eval_key``: where
    the two sizes sit in the user's config (``compare.cartpole.main.n_envs`` for
    ``hppo compare``'s runs).
    """
    obs = len(plant.observe(plant.hanging)[0])
    per_transition = 4 * ROLLOUT_COPIES * (obs + 1 + TRANSITION_SCALARS)
    pi, vf = list(settings.pi_layers), list(settings.vf_layers)
    params = network_parameters(obs, pi, 1) + network_parameters(obs, vf, 1)
    widths = sum(pi) + sum(vf)
    return [
        Need(f"{envs_key}={n_envs}", n_envs, ENV_ROW_BYTES, "training env", "use fewer envs"),
        Need(f"{eval_key}={eval_episodes} (x {scenarios} scenarios)", eval_episodes * scenarios,
             ROW_BYTES, "evaluation episode", f"use a smaller {eval_key}"),
        Need(f"ppo.rollout_batch={settings.rollout_batch}", settings.rollout_batch,
             per_transition, "transition", "use a smaller ppo.rollout_batch"),
        Need(f"ppo.pi_layers={pi} ppo.vf_layers={vf}", params, PARAMETER_BYTES,
             "network parameter", "use narrower or fewer layers"),
        Need(f"ppo.batch_size={settings.batch_size}", settings.batch_size, 4.0 * 4 * widths,
             "minibatch sample", "use a smaller ppo.batch_size"),
    ]  # fmt: skip


#: train's budget keys :func:`check_training` checks
BUDGET_KEYS = ("total_steps", "checkpoint_every", "eval_every")


def check_training(plant: Plant[Any], settings: Any, n_envs: Any, eval_episodes: Any,
                   scenarios: int, *, total_steps: Any = 1, checkpoint_every: Any = 0,
                   eval_every: Any = 0) -> None:  # fmt: skip
    """``hppo train``'s sizes: whole numbers in range, and memory for them (one line if not).

    ``total_steps`` at least 1 (a budget of none would write an untrained model);
    ``checkpoint_every`` and ``eval_every`` at least 0 (0: off).
    """
    count("total_steps", total_steps, 1)
    count("checkpoint_every", checkpoint_every, 0)
    count("eval_every", eval_every, 0)
    needs = training_needs(plant, settings, n_envs=count("experiment.n_envs", n_envs),
                           eval_episodes=count("eval_episodes", eval_episodes, 0),
                           scenarios=max(1, scenarios))  # fmt: skip
    require_memory(needs)
