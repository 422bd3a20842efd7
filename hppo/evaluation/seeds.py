"""The start seeds of the three sets of episodes a trained model is judged on, kept apart.

An evaluation of ``n`` episodes from seed ``s`` runs row ``i`` from
``gymnasium.utils.seeding.np_random(s + i)`` (:func:`hppo.envs.rollout.seed_rows`), so a
set of episodes is the seed range ``[s, s + n)``.  A model is judged three times:

- ``hppo train``'s evaluations (:func:`train_eval_seed`): the best model (``best/``) is
  chosen and the stop rule fires on them, from ``seed + TRAIN_EVAL_OFFSET`` (its
  ``eval_seed``, unless given);
- the stop rule's confirmation (:func:`confirm_seed`): fresh episodes from
  ``eval_seed + CONFIRM_OFFSET``, so a pass is confirmed on starts the choice never saw;
- ``hppo compare``'s tables (:func:`table_seed`): training seed ``s``'s cells from
  ``TABLE_STRIDE * s``.

The robustness protocol (:func:`protocol_seed`): seed ``s``'s rows start at
``PROTOCOL_SEED_STRIDE * s``, its validation split's ``PROTOCOL_VALIDATION_OFFSET`` above
its test split's.

Chosen on one set, reported on another: :func:`overlap` says whether compare's tables
would reuse any start of its training runs' evaluations or confirmations, and ``hppo
compare`` refuses such a config.
"""

from __future__ import annotations

#: hppo train's evaluations start at the training seed plus this (``eval_seed``'s default)
TRAIN_EVAL_OFFSET = 10_000
#: the stop rule's confirmation starts at ``eval_seed`` plus this
CONFIRM_OFFSET = 10_000
#: hppo compare: training seed ``s``'s table cells start at ``TABLE_STRIDE * s``
TABLE_STRIDE = 1000
#: the robustness protocol's validation split starts its rows this far above its test
#: split's (a protocol's category has fewer rows: :class:`~hppo.evaluation.protocol.Protocol`)
PROTOCOL_VALIDATION_OFFSET = 1_000_000
#: the robustness protocol's rows of seed ``s`` start at ``s`` times this, so two seeds
#: share no row seed (a stride of 1 would give seed 1 the rows of seed 0 moved by one)
PROTOCOL_SEED_STRIDE = 10_000_000


def train_eval_seed(seed: int, eval_seed: int | None = None) -> int:
    """The first start seed of ``hppo train``'s evaluations: ``eval_seed``, or seed + 10000."""
    return int(seed) + TRAIN_EVAL_OFFSET if eval_seed is None else int(eval_seed)


def confirm_seed(eval_seed: int) -> int:
    """The first start seed of the stop rule's confirmation: ``eval_seed + 10000``."""
    return int(eval_seed) + CONFIRM_OFFSET


def table_seed(seed: int) -> int:
    """The first start seed of ``hppo compare``'s cells of training seed ``seed``."""
    return TABLE_STRIDE * int(seed)


def protocol_seed(seed: int, split: str) -> int:
    """The first row seed of the robustness protocol's ``split`` (test at seed 0: 0).

    ``seed`` times :data:`PROTOCOL_SEED_STRIDE`, plus :data:`PROTOCOL_VALIDATION_OFFSET`
    on validation.
    """
    offset = PROTOCOL_VALIDATION_OFFSET if split == "validation" else 0
    return int(seed) * PROTOCOL_SEED_STRIDE + offset


def overlap(seeds: int, episodes: int, eval_episodes: int, confirm: int) -> str | None:
    """Where compare's tables would reuse a start of its training evaluations, or None.

    ``seeds`` training seeds ``0 .. seeds - 1``, each run evaluated on ``eval_episodes``
    and confirmed on ``confirm`` episodes per scenario, its table cells ``episodes`` each.

    >>> overlap(5, 20, 25, 100) is None
    True
    >>> overlap(12, 20, 25, 100)
    'seed 10: the tables start at 10000-10019, the training evaluations of seed 0 at 10000-10024'
    """
    # seed t's evaluations are [lo + t, lo + t + n): over t = 0 .. seeds - 1 their union is
    # [lo, lo + seeds - 1 + n); the first table cell meeting it, then the first such t
    hits = []
    first = train_eval_seed(0)
    sets = (("training evaluations", first, eval_episodes),
            ("stop confirmations", confirm_seed(first), confirm))  # fmt: skip
    for what, lo, n in sets:
        if n <= 0 or seeds <= 0:
            continue
        hi = lo + seeds - 1 + n
        s = max(0, -(-(lo - episodes + 1) // TABLE_STRIDE))  # ceil
        if s < seeds and table_seed(s) < hi and episodes > 0:
            c0 = table_seed(s)
            t = max(0, c0 - n - lo + 1)
            hits.append((s, what, t, (lo + t, lo + t + n), (c0, c0 + episodes)))
    if not hits:
        return None
    s, what, t, r, cell = min(hits, key=lambda h: h[0])
    return (f"seed {s}: the tables start at {cell[0]}-{cell[1] - 1}, the {what} of "
            f"seed {t} at {r[0]}-{r[1] - 1}")  # fmt: skip
