"""The compiled loops' disk cache follows the content of every compiled module."""

from __future__ import annotations

import shutil
from pathlib import Path

import numba
import pytest

from hppo import _numba_cache
from hppo.envs import stepping


def test_the_cache_folder_is_keyed_by_every_compiled_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Numba checks a cached loop against its own file only, so a stepping.py loop inlining
    an older kernels.py would keep the old physics: a change to any compiled source must
    give a new folder (it did not: the robustness protocol's rotor and Coulomb rows ran
    without those terms from a cache compiled before the kernel gained them)."""
    assert Path(numba.config.CACHE_DIR) == _numba_cache.cache_dir()
    # every module with a cached compiled function is in the hash (a new one left out would
    # bring the stale-kernel bug back)
    root = _numba_cache.ROOT
    cached = {p.relative_to(root).as_posix() for p in root.rglob("*.py")
              if p.name != "_numba_cache.py" and "cache=True" in p.read_text()}  # fmt: skip
    # ... and so is the plain module the kernels compile (hppo.deploy runs it without numba)
    assert "from hppo.plants import equations" in (root / "plants/kernels.py").read_text()
    assert cached | {"plants/equations.py"} == set(_numba_cache.SOURCES)
    assert stepping.advance_rows._cache._cache_path.startswith(numba.config.CACHE_DIR)
    copy = tmp_path / "hppo"
    for s in _numba_cache.SOURCES:
        (copy / s).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(_numba_cache.ROOT / s, copy / s)
    before = _numba_cache.source_hash(copy)
    assert before == _numba_cache.source_hash()
    for s in _numba_cache.SOURCES:
        (copy / s).write_text((copy / s).read_text() + "\n# changed\n")
        after = _numba_cache.source_hash(copy)
        assert after != before, s
        before = after
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nb"))
    assert _numba_cache.cache_dir(copy) == tmp_path / "nb" / f"hppo-{after}"


def test_stale_lists_other_sources_folders_in_the_package_only(tmp_path: Path) -> None:
    """An upgrade leaves the old sources' folder behind (a few MB each); the warm-up removes
    what :func:`_numba_cache.stale` lists: the package's other ``numba-*`` folders, never the
    current one nor anything else in ``__pycache__``."""
    copy = tmp_path / "hppo"
    for s in _numba_cache.SOURCES:
        (copy / s).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(_numba_cache.ROOT / s, copy / s)
    assert _numba_cache.stale(copy) == []  # no __pycache__ yet
    pyc = copy / "__pycache__"
    current = pyc / f"numba-{_numba_cache.source_hash(copy)}"
    old = [pyc / "numba-0123456789abcdef", pyc / "numba-fedcba9876543210"]
    for d in (current, *old, pyc / "other"):
        d.mkdir(parents=True)
    (pyc / "numba-notafolder").write_text("")
    assert _numba_cache.stale(copy) == old
