"""Numba's on-disk cache of hppo's compiled loops, keyed by the content of their sources.

Numba checks a cached function against its *own* file only: a loop compiled in
``envs/stepping.py`` that inlines ``plants/kernels.py`` keeps running the old
kernel after ``kernels.py`` changes (an upgrade, a ``git pull``) until
``stepping.py`` changes too.  So the cache lives in a folder named after a hash
of every compiled module's source (:data:`SOURCES`): a change to any of them
starts a new cache.  Imported by each of those modules before its first
``@njit(cache=True)``; ``NUMBA_CACHE_DIR`` (if set) is the parent of the folder.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

#: the modules with cached compiled functions, relative to the package, and the plain
#: Python one they compile (``plants/equations.py``, inlined by ``plants/kernels.py``)
SOURCES: tuple[str, ...] = (
    "rng.py",
    "plants/equations.py",
    "plants/kernels.py",
    "controllers/laws.py",
    "controllers/rules.py",
    "disturbances/hooks.py",
    "estimation/filtering.py",
    "envs/stepping.py",
    "envs/tasks.py",
    "envs/chain.py",
    "rl/compiled_policy.py",
    "rl/compiled_rollouts.py",
    "rl/compiled_update.py",
    "rl/normalize.py",
)
ROOT = Path(__file__).resolve().parent


def source_hash(root: Path = ROOT) -> str:
    """sha256 (16 hex digits) over the compiled modules' sources and numba's version."""
    h = hashlib.sha256(numba.__version__.encode())
    for s in SOURCES:
        h.update(s.encode())
        h.update((root / s).read_bytes())
    return h.hexdigest()[:16]


def cache_dir(root: Path = ROOT) -> Path:
    """The folder the compiled loops are cached in.

    ``$NUMBA_CACHE_DIR/hppo-<hash>``, else ``<package>/__pycache__/numba-<hash>`` when
    writable, else ``~/.cache/hppo/numba-<hash>``.
    """
    key = source_hash(root)
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return Path(given) / f"hppo-{key}"
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hppo"
    for base in (root / "__pycache__", user):
        try:
            (base / f"numba-{key}").mkdir(parents=True, exist_ok=True)
            return base / f"numba-{key}"
        except OSError:
            continue
    return root / "__pycache__" / f"numba-{key}"  # numba falls back to its own locators


def stale(root: Path = ROOT) -> list[Path]:
    """The package's cache folders of other sources (an earlier checkout or version).

    ``<package>/__pycache__/numba-*`` but the current one.  Only there, never under
    ``NUMBA_CACHE_DIR`` or the user's cache, which other checkouts may share.
    """
    current = f"numba-{source_hash(root)}"
    folder = root / "__pycache__"
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.glob("numba-*") if p.is_dir() and p.name != current)


numba.config.CACHE_DIR = str(cache_dir())  # type: ignore[attr-defined]
