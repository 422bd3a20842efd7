"""``hppo report`` on sweep folders built by hand: counting, failures, grouping, curves."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

from hppo.cli.report import report_main
from hppo.plants import PLANTS
from hppo.reports import figures
from hppo.reports.curves import CURVE_METHOD, curve_band
from hppo.reports.stats import METHOD_NAMES, format_ci
from hppo.reports.sweep import DELETED, expected_jobs, read_overrides, scan_sweep
from hppo.reports.sweep_markdown import compact_table
from hppo.reports.sweep_report import INPUT_UNITS, plant_unit
from hppo.reports.tables import interval_note, summarize
from hppo.runs.objective import write_job_error


def multirun_yaml(sweep: Path, task: list[str], params: dict[str, str] | None = None,
                  sweeper: str = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper",
                  **extra: object) -> None:  # fmt: skip
    doc = {"hydra": {"sweeper": {"_target_": sweeper, "params": params, **extra},
                     "overrides": {"task": task}}}  # fmt: skip
    sweep.mkdir(parents=True, exist_ok=True)
    (sweep / "multirun.yaml").write_text(yaml.safe_dump(doc))


def job(sweep: Path, num: int, overrides: list[str]) -> Path:
    d = sweep / str(num)
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    (d / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"job": {"num": num}}}))
    return d


def episodes(d: Path, n: int, error: float, ok: int) -> None:
    pd.DataFrame({
        "run": "evaluate-x", "plant": "cartpole", "controller": "smc", "seed": np.arange(n),
        "episode": np.arange(n), "success": np.arange(n) < ok,
        "rms_angle_error_deg": error + 0.1 * np.arange(n), "tv_u_per_s": 3.0,
    }).to_csv(d / "episodes.csv", index=False)  # fmt: skip


@pytest.mark.parametrize(
    ("task", "params", "n"),
    [
        (["plant=cartpole,acrobot", "seed=0,1,2"], None, 6),
        (["controller.phi=range(0.1,0.5,0.1)"], None, 4),
        (["+x=choice(a,b)", "y=[1,2],[3,4]"], None, 4),
        (["seed=1"], {"controller.switch.threshold": "0.8,0.9", "seed": "0,1,2"}, 2),
        (["a=glob(*)"], None, None),
        # what Hydra's grammar decides and a comma count gets wrong
        (["x='a,b',c"], None, 2),  # a quoted comma is text
        (["x=a\\,b"], None, 1),  # so is an escaped one
        (["y=[1,[2,3]],[4]", "z={a:1,b:2}"], None, 2),  # nested lists, a dict: one value each
        (["e=range(0,10,2)"], None, 5),
        (["e=range(0.2,0.8,0.2)"], None, 3),  # Hydra's decimal steps: 0.2, 0.4, 0.6
        (["e=range(start=1,stop=4)", "f=choice(a, b, c)"], None, 9),
        (["s=sort(3,1,2)", "t=shuffle(a,b)"], None, 6),
        (["+h=1,2", "~i"], None, 2),
        (["g=interval(0,1)"], None, None),  # a search space, not a list
        (["g=tag(log, interval(0.1, 1))"], None, None),
        (["e=range(0,1,0)"], None, None),
        (["bad=[1,2"], None, None),  # Hydra would refuse it too
    ],
)  # fmt: skip
def test_expected_jobs_of_the_basic_sweeper(
    tmp_path: Path, task: list[str], params: dict[str, str] | None, n: int | None
) -> None:
    multirun_yaml(tmp_path, task, params)
    assert expected_jobs(tmp_path) == n


def test_command_line_replaces_the_same_key_of_the_sweeper_params(tmp_path: Path) -> None:
    multirun_yaml(tmp_path, ["seed=0,1"], {"seed": "0,1,2,3", "lr": "1e-3,1e-4"})
    assert expected_jobs(tmp_path) == 2 * 2


def test_overrides_are_typed_as_hydra_types_them(tmp_path: Path) -> None:
    d = job(tmp_path, 0, ["lr=1e-3", "flag=yes", "on=true", "name='a,b'", "+ppo.pi_layers=[32, 32]",
                          "~gone", "x=null", "n=3", "t=a\\,b", "p=${oc.env:HOME}"])  # fmt: skip
    assert read_overrides(d) == {
        "lr": 0.001,  # YAML 1.1 would read the text '1e-3'
        "flag": "yes",  # and True here
        "on": True,
        "name": "a,b",
        "ppo.pi_layers": "[32,32]",  # one hashable cell, written as Hydra writes it
        "gone": DELETED,
        "x": None,
        "n": 3,
        "t": "a,b",
        "p": "${oc.env:HOME}",
    }


def test_expected_jobs_of_optuna_is_n_trials(tmp_path: Path) -> None:
    multirun_yaml(tmp_path, [], sweeper="hydra_plugins.hydra_optuna_sweeper.optuna_sweeper."
                  "OptunaSweeper", n_trials=7)  # fmt: skip
    assert expected_jobs(tmp_path) == 7
    assert expected_jobs(tmp_path / "nowhere") is None


def test_report_lists_failed_and_missing_jobs_and_groups_by_the_swept_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = tmp_path / "sweep"
    multirun_yaml(sweep, ["controller.phi=0.1,0.3", "seed=0,1"])
    episodes(job(sweep, 0, ["controller.phi=0.1", "seed=0"]), 3, 1.0, 3)
    episodes(job(sweep, 1, ["controller.phi=0.1", "seed=1"]), 3, 1.2, 2)
    # job 2 never started; job 3 failed with a reason
    bad = job(sweep, 3, ["controller.phi=0.3", "seed=1"])
    write_job_error(bad, ValueError("controller: phi must be > 0\n  (got 0.3)"))
    assert report_main([str(sweep)]) == 0
    err = capsys.readouterr().err
    assert "warning: 2 of 4 jobs failed" in err
    assert "job 3: failed: controller: phi must be > 0 (got 0.3)" in err
    assert "job 2: missing: no job folder (multirun.yaml implies 4 jobs)" in err

    out = sweep / "report"
    table = pd.read_csv(out / "episodes.csv")
    assert len(table) == 6 and set(table["job"]) == {0, 1}
    # seed= collides with the per-episode seed column: kept apart
    assert list(table["override.seed"].unique()) == [0, 1]
    assert list(table["seed"]) == [0, 1, 2, 0, 1, 2]
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["controller.phi"].unique()) == [0.1]  # grouped by phi, not seed
    rate = summary[summary["metric"] == "success_rate"].iloc[0]
    assert rate["mean"] == pytest.approx(5 / 6) and rate["n"] == 6
    err_row = summary[summary["metric"] == "rms_angle_error_deg"].iloc[0]
    assert err_row["n"] == 6 and err_row["mean"] == pytest.approx(1.2)
    jobs = pd.read_csv(out / "jobs.csv").set_index("job")
    assert list(jobs["status"]) == ["ok", "ok", "missing", "failed"]
    md = (out / "report.md").read_text()
    assert "| 3 | failed | controller: phi must be > 0 (got 0.3) |" in md
    # the note names the intervals summary.csv holds; the compact row shows those intervals
    assert f"- {interval_note(summary)}" in md and "Student t" not in md
    cells = [format_ci(r["mean"], r["ci_low"], r["ci_high"]) for r in (rate, err_row)]
    assert f"| 0.1 | {cells[0]} | {cells[1]} |" in md
    assert "rms_angle_error_deg_vs_controller.phi.png" in md
    assert (out / "rms_angle_error_deg_vs_controller.phi.png").stat().st_size > 0


def test_report_of_nothing_readable_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    multirun_yaml(tmp_path, ["seed=0,1"])
    job(tmp_path, 0, ["seed=0"])
    assert report_main([str(tmp_path), "--out", str(tmp_path / "r")]) == 1
    assert "error: no job results could be read" in capsys.readouterr().err
    assert report_main([str(tmp_path / "absent")]) == 2
    assert report_main(["--window", "0", str(tmp_path)]) == 2


def test_train_sweep_learning_curves_and_per_job_table(tmp_path: Path) -> None:
    multirun_yaml(tmp_path, ["shaping=true,false", "seed=0,1"])
    k = 0
    for shaping in (True, False):
        for seed in (0, 1):
            d = job(tmp_path, k, [f"shaping={str(shaping).lower()}", f"seed={seed}"])
            n = 30 + 10 * seed
            ret = np.arange(n, dtype=float) + (50.0 if shaping else 0.0) + seed
            pd.DataFrame({"episode": np.arange(n), "env_steps": 10 * np.arange(n),
                          "return": ret, "success": np.arange(n) % 2,
                          "max_verticality": 0.5}).to_csv(
                d / "learning_curve.csv", index=False)  # fmt: skip
            summary = {
                "episodes_to_converge": 25 if shaping else None,
                "converge_metric": {"column": "success", "bar": 0.9, "window": 20, "op": ">="},
                # the paper's rule: met from the first window (seed 0), or not applicable
                "paper_episodes_to_converge": 20 if seed == 0 else None,
                "paper_converge_metric": (
                    {"column": "max_verticality", "bar": 0.9, "window": 20, "op": ">"}
                    if seed == 0
                    else None
                ),
                "episodes": n,
                "last_eval": {"eval/mean_return": float(ret[-1])},
                "run_dir": str(d),
                # evaluations during training: seed 1 stopped after two
                "evaluations": [
                    {"env_steps": 100.0 * (i + 1), "eval/success_rate": 0.3 * i}
                    for i in range(3 - seed)
                ],
            }
            (d / "train_summary.json").write_text(json.dumps(summary))
            k += 1
    out = tmp_path / "r"
    assert report_main([str(tmp_path), "--out", str(out), "--window", "1"]) == 0
    jobs = pd.read_csv(out / "train_jobs.csv")
    assert len(jobs) == 4 and "run_dir" not in jobs.columns
    assert not any(c.startswith(("converge_metric", "paper_converge_metric")) for c in jobs)
    seed0 = jobs[jobs["seed"] == 0]
    assert (seed0["paper_episodes_to_converge"] == 20).all()
    assert (seed0["paper_converged"] == 1).all()
    seed1 = jobs[jobs["seed"] == 1]  # not applicable: neither a count nor "never"
    assert seed1["paper_episodes_to_converge"].isna().all()
    assert seed1["paper_converged"].isna().all()
    # the last window (1) of 0, 1, 0, 1, ...: seed 0 ends on episode 29 (1), seed 1 on 39 (1)
    assert (jobs["final_success"] == 1.0).all()
    summary = pd.read_csv(out / "summary.csv")
    conv = summary[summary["metric"] == "converged"].set_index("shaping")["mean"]
    assert conv[True] == 1.0 and conv[False] == 0.0
    paper = summary[summary["metric"] == "paper_converged"].set_index("shaping")
    assert (paper["mean"] == 1.0).all() and (paper["n"] == 1).all()  # seed 0 only
    curves = pd.read_csv(out / "learning_curves.csv")
    assert len(curves) == 2 * (30 + 40)
    # the evaluations: one row per job x evaluation, grouped by the sweep's overrides
    evals = pd.read_csv(out / "eval_curves.csv")
    assert len(evals) == 2 * (3 + 2) and set(evals["shaping"]) == {True, False}
    assert list(evals.loc[evals["job"] == 0, "eval_success"]) == pytest.approx([0.0, 0.3, 0.6])
    assert (out / "learning_curve_eval_success.png").stat().st_size > 0
    for col in ("return", "success", "max_verticality"):
        assert (out / f"learning_curve_{col}.png").stat().st_size > 0
    assert METHOD_NAMES[CURVE_METHOD] in (out / "report.md").read_text()

    band = curve_band(curves[curves["shaping"]], "return", window=1)
    assert len(band) == 40  # the longer seed's curve
    first = band.iloc[0]
    assert first["mean"] == pytest.approx(50.5) and first["n"] == 2  # seeds 0 and 1
    assert band.iloc[-1]["n"] == 1 and math.isnan(band.iloc[-1]["ci_low"])


def test_incomplete_train_job_is_read_and_flagged(tmp_path: Path) -> None:
    d = job(tmp_path, 0, ["seed=0"])
    pd.DataFrame({"episode": [0, 1], "return": [1.0, 2.0]}).to_csv(d / "learning_curve.csv")
    (jobs,) = scan_sweep(tmp_path)
    assert jobs.status == "incomplete" and jobs.kind == "train"
    assert report_main([str(tmp_path)]) == 0


def test_compact_table_marks_a_metric_a_group_lacks() -> None:
    df = pd.DataFrame({"k": [1, 1, 2, 2], "success": [True, False, True, True],
                       "swingup_time_s": [1.0, 2.0, np.nan, np.nan]})  # fmt: skip
    table = compact_table(summarize(df, by=["k"]), ["k"], ["success_rate", "swingup_time_s", "x"])
    head, _, one, two = table.splitlines()
    assert head == "| k | success_rate [1] | swingup_time_s [s] | n |"
    assert one.startswith("| 1 | 0.5 [") and one.endswith(" | 2 |")
    assert two.startswith("| 2 | 1 [") and " | n/a | 2 |" in two  # no swing-up: no mean


def test_report_never_writes_into_a_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--out`` an earlier run folder (or the sweep's own) is refused before anything is
    written (it overwrote that run's episodes.csv and summary.csv)."""
    sweep = tmp_path / "sweep"
    multirun_yaml(sweep, ["seed=0,1"])
    run = tmp_path / "run"
    run.mkdir()
    (run / "model_meta.json").write_text("{}")
    (run / "episodes.csv").write_text("the run's own episodes\n")
    assert report_main([str(sweep), "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds a run (model_meta.json)" in err[0], err
    assert (run / "episodes.csv").read_text() == "the run's own episodes\n"
    assert sorted(p.name for p in run.iterdir()) == ["episodes.csv", "model_meta.json"]
    # the sweep folder itself holds the sweep's multirun.yaml: refused too
    assert report_main([str(sweep), "--out", str(sweep)]) == 2
    assert "holds a run (multirun.yaml)" in capsys.readouterr().err


# ------------------------------------------------------------ units per plant
def test_the_reports_units_are_the_plants() -> None:
    assert INPUT_UNITS == {name: cls.input_unit for name, cls in PLANTS.items()}


@pytest.mark.parametrize(
    ("metric", "plants", "unit"),
    [
        ("mean_abs_u", ["cartpole"], "N"),
        ("rms_u", ["acrobot"], "N m"),
        ("tv_u_per_s", ["cartpole"], "N/s"),
        ("tv_u_per_s", ["acrobot"], "(N m)/s"),
        ("mean_abs_u", ["acrobot", "cartpole"], "N or N m"),  # one axis for both
        ("mean_abs_u", [], "N or N m"),
        ("rms_angle_error_deg", ["acrobot"], "deg"),
    ],
)
def test_plant_unit(metric: str, plants: list[str], unit: str) -> None:
    assert plant_unit(metric, plants) == unit


def _sweep(tmp_path: Path, plants: list[str]) -> Path:
    sweep = tmp_path / "sweep"
    multirun_yaml(sweep, ["controller.phi=0.1,0.3"])
    for i, (phi, plant) in enumerate(zip((0.1, 0.3), plants, strict=True)):
        d = job(sweep, i, [f"controller.phi={phi}"])
        pd.DataFrame({"run": "evaluate-x", "plant": plant, "controller": "smc",
                      "seed": np.arange(3), "episode": np.arange(3), "success": True,
                      "mean_abs_u": 1.0 + phi + np.arange(3), "rms_angle_error_deg": 2.0,
                      }).to_csv(d / "episodes.csv", index=False)  # fmt: skip
    return sweep


@pytest.mark.parametrize(
    ("plants", "label"),
    [(["acrobot", "acrobot"], "mean abs u [N m]"), (["cartpole", "cartpole"], "mean abs u [N]"),
     (["cartpole", "acrobot"], "mean abs u [N or N m]")],
)  # fmt: skip
def test_the_sweep_plot_is_labelled_with_the_plants_unit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plants: list[str], label: str
) -> None:
    made: list[Any] = []
    new = figures._new_figure

    def keep(*a: Any, **k: Any) -> Any:
        made.append(new(*a, **k))
        return made[-1]

    monkeypatch.setattr(figures, "_new_figure", keep)
    assert report_main([str(_sweep(tmp_path, plants))]) == 0
    labels = {fig.axes[0].get_title().split(" vs ")[0]: fig.axes[0].get_ylabel() for fig in made}
    assert labels["mean_abs_u"] == label
    assert labels["rms_angle_error_deg"] == "rms angle error deg [deg]"
