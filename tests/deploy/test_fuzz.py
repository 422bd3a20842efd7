"""A seeded fuzz of :mod:`hppo.deploy`: mutated controller.json files and measurements.

Each case takes one of the valid export folders (``conftest.py``) and leaves its
``controller.json`` as it is (a quarter of the cases), changes 1-3 of its nodes
(any field, section or list item: NaN, inf, 0, negative, huge, a wrong type,
missing, an extra key, one more level of nesting, ``[]``, ``null``; a number scaled
by 0.5 to 1e300; ``policy.file`` a path out of the folder) or replaces the whole
file, loads it and runs a dozen measurements (valid ones at every scale, and NaN,
inf, the wrong length, strings, ``None``, nesting), with the default
``on_bad_measurement="raise"`` or ``"zero"``.  A case passes when the load
either succeeds or raises :class:`~hppo.deploy.DeployError` with a one-line message,
and each step either returns a finite input within ``±input_limit`` (0 for a bad
measurement with ``"zero"``) or, for a bad measurement, raises that error in one
line; never another exception (numpy's warnings are errors in the tests).

``pytest -m slow tests/deploy/test_fuzz.py`` runs ``N_FULL`` cases; the default
suite ``N_DEFAULT`` (``HPPO_DEPLOY_FUZZ_CASES`` sets another number).
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hppo.deploy
from hppo.deploy import DeployError

#: values that are wrong for most fields
BAD: tuple[Any, ...] = (math.nan, math.inf, -math.inf, 0, 0.0, -1, -0.5, 1e308, -1e308, 10**400,
                        1e-300, "abc", "", True, False, [], {}, None, [1, 2], {"a": 1})  # fmt: skip
#: policy.file values: out of the folder, not plain, missing, and valid
FILES = ("/etc/passwd", "../x.onnx", "sub/x.onnx", "./policy.onnx", "", ".", "..", "x.onnx",
         "policy.onnx/", "policy.onnx\x00", "controller.json", "policy.onnx")  # fmt: skip
#: a whole controller.json that is not one
WHOLE: tuple[bytes, ...] = (b"[]", b"null", b"", b"{", b'"x"', b"1", b"[" * 100_000, b"\xff\xfe",
                            b'{"format": "hppo-controller"}')  # fmt: skip


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every node's path below ``node`` (dict keys and list indices)."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(
        node, list) else ()  # fmt: skip
    out = []
    for k, v in items:
        out.append((*prefix, k))
        out.extend(_paths(v, (*prefix, k)))
    return out


def _get(spec: Any, path: tuple[Any, ...]) -> Any:
    for k in path:
        spec = spec[k]
    return spec


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _mutate(spec: Any, rng: np.random.Generator) -> tuple[Any, str]:
    """``spec`` with one node changed, and what was done."""
    paths = _paths(spec)
    if isinstance(spec.get("policy"), dict) and rng.random() < 0.15:
        name = FILES[int(rng.integers(len(FILES)))]
        spec["policy"]["file"] = name
        return spec, f"policy.file={name!r}"
    if not paths:
        return spec, "nothing left"
    numbers = [p for p in paths if _is_number(_get(spec, p))]
    r = rng.random()
    if r < 0.3 and numbers:  # a number scaled: often still valid, a gain the laws must survive
        path = numbers[int(rng.integers(len(numbers)))]
    else:
        path = paths[int(rng.integers(len(paths)))]
    parent = _get(spec, path[:-1])
    key, old = path[-1], parent[path[-1]]
    if r < 0.3 and numbers:
        new: Any = old * float(rng.choice([2.0, 0.5, -1.0, 1.0 + 1e-6, 10.0, 1e3, 1e100, 1e300]))
    elif r < 0.6:
        new = copy.deepcopy(BAD[int(rng.integers(len(BAD)))])
    elif r < 0.7:
        new = [old] if rng.random() < 0.5 else {"x": old}
    elif r < 0.88:
        del parent[key]
        return spec, f"del {path}"
    else:
        target = old if isinstance(old, dict | list) else parent
        if isinstance(target, dict):
            target["extra"] = 1
        else:
            target.append(1)
        return spec, f"extra at {path}"
    parent[key] = new
    return spec, f"{path}={new!r}"[:120]


def _measurement(rng: np.random.Generator) -> tuple[Any, bool]:
    """A measurement and whether it is valid (4 finite numbers)."""
    if rng.random() < 0.7:
        scale = float(rng.choice([0.0, 0.01, 1.0, 1e3, 1e8, 1e300]))
        hanging = np.array([0.0, 0.0, 0.0, 0.0])
        return hanging + rng.standard_normal(4) * scale + rng.random() * np.pi, True
    bad = [[math.nan, 0, 0, 0], [0, 0, math.inf, 0], [0, 0, 0, -math.inf], [0.1, 0.2, 0.3],
           [0.0] * 5, [], ["1", "2", "3", "4"], "abcd", None, [[0.0] * 4], [0, [1], 2, 3],
           [True] * 4, {"x": 1}, np.zeros((2, 2)), [10**400] * 4]  # fmt: skip
    return bad[int(rng.integers(len(bad)))], False


def _one_line(e: DeployError, problems: list[str], where: str) -> None:
    text = str(e)
    if not text or "\n" in text or "\r" in text:
        problems.append(f"{where}: not one line: {text!r}")


def run_case(base: Path, folder: Path, rng: np.random.Generator) -> tuple[str, list[str]]:
    """One case in ``folder``: its outcome (for the tally) and what is wrong with it."""
    shutil.copytree(base, folder)
    (folder / "sub").mkdir()
    if (base / "policy.onnx").exists():
        shutil.copy(base / "policy.onnx", folder / "sub" / "x.onnx")
    spec = json.loads((base / "controller.json").read_text())
    r = rng.random()
    if r < 0.05:
        text, what = WHOLE[int(rng.integers(len(WHOLE)))], "whole file"
    else:  # a quarter valid as exported: the measurements' fuzz
        done = []
        for _ in range(0 if r < 0.3 else int(rng.choice([1, 1, 2, 3]))):
            spec, d = _mutate(spec, rng)
            done.append(d)
        text, what = json.dumps(spec).encode(), "; ".join(done) or "valid"
    (folder / "controller.json").write_bytes(text)
    problems: list[str] = []
    mode = "zero" if rng.random() < 0.3 else "raise"
    try:
        ctrl = hppo.deploy.load(folder, on_bad_measurement=mode)  # type: ignore[arg-type]
    except DeployError as e:
        _one_line(e, problems, f"{base.name} [{what}] load")
        if not any(s in str(e) for s in ("controller.json", "policy.file")):
            problems.append(f"{base.name} [{what}]: names no file: {e}")
        return "refused", problems
    except Exception as e:
        return "crashed", [f"{base.name} [{what}] load raised {type(e).__name__}: {e}"]
    for _ in range(12):
        y, valid = _measurement(rng)
        where = f"{base.name} [{what}] step {str(y)[:40]} ({mode})"
        try:
            u = ctrl.step(y)
        except DeployError as e:
            _one_line(e, problems, where)
            if valid or mode == "zero":
                problems.append(f"{where}: refused: {e}")
            continue
        except Exception as e:
            problems.append(f"{where}: raised {type(e).__name__}: {e}")
            continue
        if not (isinstance(u, float) and math.isfinite(u) and abs(u) <= ctrl.input_limit):
            problems.append(f"{where}: input {u!r} (limit {ctrl.input_limit})")
        if not valid and (mode == "raise" or u != 0.0):
            problems.append(f"{where}: a bad measurement gave {u!r}")
    return "ran", problems


def _fuzz(n: int, exports: dict[str, Path], tmp_path: Path) -> None:
    rng = np.random.default_rng(2026)
    (tmp_path / "x.onnx").write_bytes(b"")  # "../x.onnx" exists, out of the folder
    names = sorted(exports)
    tally: Counter[str] = Counter()
    failures: list[str] = []
    for i in range(n):
        base = exports[names[int(rng.integers(len(names)))]]
        outcome, problems = run_case(base, tmp_path / f"case{i:04d}", rng)
        tally[outcome] += 1
        failures += [f"case {i}: {p}" for p in problems]
        shutil.rmtree(tmp_path / f"case{i:04d}")
    print(f"\ndeploy fuzz: {n} cases, {len(failures)} problems; {dict(sorted(tally.items()))}")
    assert not failures, "\n".join(failures[:15])
    assert tally["ran"] and tally["refused"]  # both kinds of outcome were exercised


N_DEFAULT, N_FULL = 150, 3000


def test_fuzz_of_controller_json_and_measurements(exports: dict[str, Path],
                                                  tmp_path: Path) -> None:  # fmt: skip
    _fuzz(int(os.environ.get("HPPO_DEPLOY_FUZZ_CASES", N_DEFAULT)), exports, tmp_path)


@pytest.mark.slow
def test_full_fuzz_of_controller_json_and_measurements(exports: dict[str, Path],
                                                       tmp_path: Path) -> None:  # fmt: skip
    _fuzz(N_FULL, exports, tmp_path)
