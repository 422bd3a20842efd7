"""A seeded fuzz of the command line: random overrides over every command, no traceback.

Each case is ``hppo <command> <cheap base> <1-3 random overrides>`` run in
this process through :func:`hppo.cli.main.main`, with the file descriptors
captured.  The overrides are drawn from the command's own composed config
(every leaf key and config group) plus unknown keys, deletions and additions,
with values that are wrong in type, sign, size or syntax, and some that are
valid.  A case passes when it exits 0 (it ran), 2 (one line ``hppo <cmd>:
error: ...``) or 1 (``hppo report`` found nothing to read), prints no
``Traceback`` and, when it fails, says why in one line.  The base keeps a
valid case cheap (small budgets, a time limit for training); keys that only
set how long a valid run takes are fuzzed with wrong values only.

``pytest -m slow tests/cli/test_fuzz.py`` runs the full fuzz (``N_FULL`` cases);
the default suite runs the first ``N_DEFAULT`` (``HPPO_FUZZ_CASES`` sets another number).
"""

from __future__ import annotations

import json
import os
import signal
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from omegaconf import OmegaConf

from hppo.cli.main import main

#: a valid case of each command stays small: (base overrides, keys fuzzed with bad values only)
BASE: dict[str, tuple[list[str], tuple[str, ...]]] = {
    "train": (["plant=cartpole", "task=balance", "disturbance=none", "controller=ppo",
               "total_steps=2048", "max_seconds=3", "eval_every=0", "eval_episodes=0",
               "experiment.n_envs=4", "progress=false", "checkpoint_every=0"],
              ("total_steps", "max_seconds", "eval_every", "eval_episodes", "experiment.n_envs",
               "task.duration", "checkpoint_every", "experiment.episodes")),
    "evaluate": (["episodes=2"],
                 ("episodes", "task.duration", "experiment.episodes", "experiment.trajectories")),
    "linearize": (["region_samples=4"], ("region_samples",)),
    "compare": (["plant=cartpole", "seeds=1", "episodes=1", "workers=1", "scenarios=[none]",
                 "compare.cartpole.convergence.total_steps=256",
                 "compare.cartpole.convergence.ppo_total_steps=256",
                 "compare.cartpole.convergence.n_envs=4", "compare.cartpole.main.total_steps=256",
                 "compare.cartpole.main.ppo_total_steps=256", "compare.cartpole.main.n_envs=4",
                 "compare.cartpole.main.eval_every=0", "compare.acrobot.main.total_steps=256",
                 "compare.acrobot.main.ppo_total_steps=256", "compare.acrobot.main.n_envs=4",
                 "compare.acrobot.main.eval_every=0", "gif=false", "noise_episodes=0",
                 "robustness.levels=2", "robustness.repeats=1", "robustness.perturbation_runs=2",
                 "robustness.categories=[delay]"],
                ("seeds", "episodes", "noise_episodes", "total_steps", "ppo_total_steps",
                 "n_envs", "eval_every", "eval_episodes", "gif_seconds", "experiment.seeds",
                 "experiment.episodes", "duration", "noise_scales", "workers", "levels",
                 "repeats", "perturbation_runs")),
    "robustness": (["controller=energy", "protocol.levels=2", "protocol.repeats=1",
                    "protocol.perturbation_runs=2", "protocol.categories=[delay,perturbation]",
                    "progress=false", "plots=false"],
                   ("protocol.levels", "protocol.repeats", "protocol.perturbation_runs",
                    "protocol.duration", "protocol.categories")),
    "export": (["controller=lqr"], ()),
}  # fmt: skip

#: values that are wrong for most keys (type, sign, size, syntax)
BAD: tuple[str, ...] = (
    "-1", "0", "-0.5", "1e-12", "1e12", "1000000000000", "1e400", "nan", "inf", "-inf",
    "abc", "''", "null", "[]", "[1,2]", "[nope]", "{a: 1}", "true", "'é'", "x" * 300,
    "${nope}", "1,2", "[", "'", "=", "%s", "\\", "1.5", "99999999999999999999999",
)  # fmt: skip
#: extra override shapes: unknown keys, deletions, additions, bad groups
SHAPES: tuple[str, ...] = (
    "nope=1", "plant.nope=1", "~plant", "+extra=1", "plant=nope", "task=nope", "controller=nope",
    "disturbance=nope", "estimator=nope", "experiment=nope", "ppo=nope", "hydra.nope=1",
    "=1", "plant.=1", "plant..m=1", "hydra/launcher=nope",
)  # fmt: skip
GROUPS = ("plant", "task", "controller", "disturbance", "estimator", "experiment", "ppo")


def _leaves(cmd: str) -> dict[str, Any]:
    """Every leaf key of the command's composed config and its default value."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    from hppo.config.commands import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose(cmd, overrides=BASE[cmd][0])
    GlobalHydra.instance().clear()
    out: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}{k}.")
        else:
            out[prefix[:-1]] = node

    walk(OmegaConf.to_container(cfg, resolve=False), "")
    return out


def _valid_values(default: Any) -> list[str]:
    if isinstance(default, bool):
        return ["true", "false"]
    if isinstance(default, (int, float)) and default:
        return [json.dumps(v) for v in (default, default * 2, default / 2)]
    if isinstance(default, list):
        return [json.dumps(default)]
    return []


def cases(n: int, seed: int = 2026) -> list[tuple[str, list[str]]]:
    """``n`` seeded cases (command, overrides), the base first."""
    rng = np.random.default_rng(seed)
    leaves = {cmd: _leaves(cmd) for cmd in BASE}
    groups = {
        "plant": ["cartpole", "acrobot"], "task": ["balance", "swingup", "swingup_balance"],
        "controller": ["lqr", "smc", "energy", "hybrid", "ppo"],
        "disturbance": ["none", "impulse", "sensor_noise", "random_init", "param_mismatch",
                        "robust", "torque_noise", "torque_response", "measurement_delay",
                        "pulses", "true_params"], "estimator": ["none", "kalman"],
        "experiment": ["default"], "ppo": ["paper", "tuned", "balance"],
    }  # fmt: skip
    weights = {"train": 0.25, "evaluate": 0.3, "linearize": 0.1, "compare": 0.1,
               "robustness": 0.1, "export": 0.05, "report": 0.1}  # fmt: skip
    names = list(weights)
    out = []
    for _ in range(n):
        cmd = str(rng.choice(names, p=list(weights.values())))
        if cmd == "report":  # SWEEP: a real sweep folder (_fuzz makes it)
            args = [str(rng.choice(["nope/", "--window=-1", "--metric=x", SWEEP, "--by", "''"]))]
            if args[0].startswith("--") and rng.random() < 0.5:
                args.insert(0, SWEEP)
            out.append((cmd, args))
            continue
        keys = leaves[cmd]
        ov = []
        for _ in range(int(rng.integers(1, 4))):
            r = rng.random()
            if r < 0.1:
                ov.append(str(rng.choice(SHAPES)))
            elif r < 0.25:
                g = str(rng.choice([g for g in GROUPS if cmd in ("train", "evaluate")
                                    or (cmd in ("robustness", "export")
                                        and g in ("controller", "estimator"))
                                    or g == "plant"]))  # fmt: skip
                ov.append(f"{g}={rng.choice(groups[g])}")
            else:
                key = str(rng.choice(sorted(keys)))
                capped = any(key == c or key.endswith("." + c) for c in BASE[cmd][1])
                valid = [] if capped else _valid_values(keys[key])
                pool = valid if valid and rng.random() < 0.4 else BAD
                ov.append(f"{key}={rng.choice(pool)}")
        out.append((cmd, ov))
    return out


class _Hang(BaseException):  # not an Exception: Hydra must not catch and print it
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Hang()


def run_case(cmd: str, ov: list[str], folder: Path, capfd: pytest.CaptureFixture[str]) -> dict:  # type: ignore[type-arg]
    """Run one case in this process; its exit code and what it printed."""
    args = [cmd, *ov] if cmd == "report" else [cmd, *BASE[cmd][0], *ov,
                                               f"hydra.run.dir={folder}",
                                               f"hydra.sweep.dir={folder}-m"]  # fmt: skip
    if cmd == "compare":
        args.append(f"model_cache={folder.parent / 'models'}")
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(120)
    try:
        with warnings.catch_warnings():  # as on the command line: warnings are printed
            warnings.simplefilter("default")
            code: Any = main(args)
    except SystemExit as e:
        code = e.code
    except _Hang:
        code = "hang"
    except BaseException as e:
        code = f"raised {type(e).__name__}: {e}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    out, err = capfd.readouterr()
    return {"args": args, "code": code, "out": out, "err": err}


def problems(result: dict) -> list[str]:  # type: ignore[type-arg]
    """What is wrong with a case's outcome (empty: it passed)."""
    bad = []
    text = result["out"] + result["err"]
    ok = (0, 1, 2) if result["args"][0] == "report" else (0, 2)
    if result["code"] not in ok:
        bad.append(f"exit {result['code']}")
    if "Traceback" in text or "Error executing job" in text:
        bad.append("traceback")
    if "internal error" in result["err"]:
        bad.append("internal error")
    if result["code"] == 2:
        lines = [ln for ln in result["err"].splitlines() if ": error: " in ln]
        if len(lines) != 1:
            bad.append("no one-line error")
    return bad


SWEEP = "sweep"


def _fuzz(n: int, tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "-m", "episodes=1,2", f"hydra.sweep.dir={SWEEP}"]) == 0
    capfd.readouterr()
    tally: Counter[str] = Counter()
    failures = []
    for i, (cmd, ov) in enumerate(cases(n)):
        result = run_case(cmd, ov, tmp_path / f"case{i:04d}", capfd)
        tally[f"{cmd} exit {result['code']}"] += 1
        bad = problems(result)
        if bad:
            failures.append((i, bad, result["args"], (result["err"] or result["out"])[-600:]))
    with capfd.disabled():  # the count, for the record (pytest -s shows it)
        print(f"\nfuzz: {n} cases, {len(failures)} with a traceback or an unclear failure; "
              f"{dict(sorted(tally.items()))}")  # fmt: skip
    assert not failures, "\n\n".join(f"case {i} {bad}: {' '.join(a)}\n{tail}"
                                     for i, bad, a, tail in failures[:10])  # fmt: skip


N_DEFAULT, N_FULL = 10, 400


def test_fuzz_of_the_command_line(tmp_path: Path, capfd: pytest.CaptureFixture[str],
                                  monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    _fuzz(int(os.environ.get("HPPO_FUZZ_CASES", N_DEFAULT)), tmp_path, capfd)


@pytest.mark.slow
def test_full_fuzz_of_the_command_line(tmp_path: Path, capfd: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    _fuzz(N_FULL, tmp_path, capfd)
