"""The robustness protocol against cases with a known answer, its parameterisation against
RealAIGym's, and the command's files."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hppo.cli.main import main
from hppo.controllers.lqr import LQRController
from hppo.disturbances.sensor import default_sensor_std
from hppo.evaluation.protocol import (
    CATEGORIES,
    MODEL_PARAMETERS,
    Protocol,
    category_batch,
    model_levels,
    run_protocol,
)
from hppo.evaluation.realai import scores
from hppo.plants import make_plant
from hppo.plants.acrobot import realaigym_change
from hppo.reports.robustness import paired_difference
from hppo.reports.sweep_report import PAIRED_COLUMN, build_report


class Zero:
    """No torque, ever."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):  # type: ignore[no-untyped-def]
        return np.zeros((len(obs), 1)), None


def test_the_published_protocol_has_722_runs_in_six_categories() -> None:
    p = Protocol()
    runs = {c: p.runs(c) for c in CATEGORIES}
    assert runs == {"model": 210, "velocity_noise": 210, "torque_noise": 210,
                    "torque_response": 21, "delay": 21, "perturbation": 50}  # fmt: skip
    plant = make_plant("acrobot", "realaigym")
    for c in CATEGORIES:
        table, _ = category_batch(p, plant, c)
        assert len(table) == runs[c]


def test_zero_torque_scores_zero_everywhere() -> None:
    plant = make_plant("acrobot", "realaigym")
    # 0.4 s runs: without a law to compile, every control period of a zero controller runs
    # through Python, and it cannot end near upright from hanging at any duration (the
    # pulses 0.05 s apart to fit)
    runs = run_protocol(plant, Zero(), Protocol(levels=5, repeats=2, perturbation_runs=5,
                                                duration=0.4, pulse_gap=0.05))  # fmt: skip
    s = scores(runs).set_index("category")["score"]
    assert (s == 0).all(), s
    assert set(runs["category"]) == set(CATEGORIES)


def test_nominal_lqr_from_upright_succeeds_at_level_zero_of_every_category() -> None:
    """From upright with nothing wrong the LQR holds, so every category's undisturbed level
    succeeds; the first perturbation profile knocks it over (pulses up to 5 N m)."""
    plant = make_plant("acrobot", "realaigym")
    p = Protocol(levels=3, repeats=2, perturbation_runs=4, start=(np.pi, 0.0, 0.0, 0.0),
                 torque_response=(1.0, 2.0))  # level 0 of the response test: k = 1  # fmt: skip
    runs = run_protocol(plant, LQRController(plant), p)
    zero = runs[(runs["category"] != "perturbation")]
    nominal = zero[(zero["level"] == 0) | ((zero["category"] == "torque_response")
                                           & (zero["level"] == 1.0))]  # fmt: skip
    model_mid = zero[(zero["category"] == "model") & (zero["level_index"] == 1)
                     & zero["parameter"].isin(["m1r1", "I1", "m2r2", "m2", "I2"])]  # fmt: skip
    assert nominal["success"].all(), nominal[~nominal["success"]]
    assert model_mid["success"].all()  # x1.0 of the relative ranges is the nominal plant
    assert set(nominal["category"]) == set(CATEGORIES) - {"perturbation"}
    s = scores(runs)
    cats = s[s["category"] != "overall"]
    assert s.iloc[-1]["score"] == pytest.approx(cats["score"].mean())


def test_model_levels_keep_their_parameterisation() -> None:
    """Their inertias are about the joints: changing m1 r1 or m2 moves the centre of mass or
    the mass but not the inertia about the joint; I1 / I2 set that inertia."""
    plant = make_plant("acrobot", "realaigym")
    p = plant.params
    lv = model_levels(Protocol(), p)
    assert set(lv) == set(MODEL_PARAMETERS) and all(len(v) == 21 for v in lv.values())
    np.testing.assert_allclose(
        lv["m2"][[0, 10, 20]], np.array([0.75, 1.0, 1.25]) * 0.6255677234174437
    )
    np.testing.assert_allclose(lv["cf1"][[0, 10, 20]], [-0.2, 0.0, 0.2], atol=1e-15)
    for name, v in (("m1r1", lv["m1r1"][20]), ("m2", lv["m2"][0]), ("m2r2", lv["m2r2"][3])):
        q = p.replace(**realaigym_change(p, name, float(v)))
        assert q.link_inertia_pivot_1 == pytest.approx(p.link_inertia_pivot_1, rel=1e-12)
        assert q.link_inertia_pivot_2 == pytest.approx(p.link_inertia_pivot_2, rel=1e-12)
    q = p.replace(**realaigym_change(p, "m1r1", float(lv["m1r1"][20])))
    assert q.link_mass_1 * q.link_com_1 == pytest.approx(1.25 * p.link_mass_1 * p.link_com_1)
    q = p.replace(**realaigym_change(p, "I2", float(lv["I2"][0])))
    assert q.link_inertia_pivot_2 == pytest.approx(0.75 * p.link_inertia_pivot_2)
    assert (q.link_mass_2, q.link_com_2) == (p.link_mass_2, p.link_com_2)


def test_robustness_command_writes_scores_and_refuses_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    small = ["protocol.levels=3", "protocol.repeats=2", "protocol.perturbation_runs=3"]
    code = main(["robustness", "controller=energy", *small, "estimator=kalman",
                 "progress=false", f"hydra.run.dir={out}"])  # fmt: skip
    assert code == 0
    first = capsys.readouterr().out.splitlines()[0]
    # the first line: the score, and why it is not the board's figure (the sizes given)
    assert first.startswith("robustness score ") and "not the board's figure" in first, first
    assert "protocol.levels=3 (the board's 21)" in first and "split" not in first, first
    for f in ("runs.csv", "units.csv", "scores.csv", "scores.md", "scores.png", "levels.png",
              "performance.csv"):  # fmt: skip
        assert (out / f).is_file(), f
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 3 * 10 + 3 * 2 * 2 + 3 + 3 + 3
    table = pd.read_csv(out / "scores.csv")
    assert list(table["category"]) == [*CATEGORIES, "overall"]
    # the units the score counts: a level per noise level (its repeats pooled), else a run
    units = pd.read_csv(out / "units.csv")
    per = units.groupby("category", sort=False)["passed"]
    cats = table.set_index("category").drop("overall")
    assert per.size().to_dict() == cats["units"].to_dict()
    np.testing.assert_allclose(per.mean().loc[cats.index], cats["score"], atol=1e-6)
    assert set(units.loc[units["category"] == "torque_noise", "repeat"]) == {-1}
    md = (out / "scores.md").read_text()
    assert "hppo robustness controller=energy" in md and "not their code" in md
    # the Kalman filter is described as bound (designed once, for the encoder sensor, never
    # a category's noise level), not as built (no sensor yet)
    est = next(line for line in md.splitlines() if "estimator" in line and "designed" in line)
    std = default_sensor_std(make_plant("acrobot", "realaigym"))
    assert std[0] > 0 and f"{std[0]:g}" in est and "design_sensor_std [0, 0, 0, 0]" not in est
    assert "designed once" in est and "velocity noise does not reach it" in est, est
    assert set(table["board_comparable"]) == {False} and set(table["estimator"]) == {"kalman"}
    perf = pd.read_csv(out / "performance.csv")
    assert len(perf) == 1 and 0 <= perf["score"].iloc[0] <= perf["success"].iloc[0]
    capsys.readouterr()
    code = main(["robustness", "controller=energy", "protocol.categories=[model,wind]",
                 f"hydra.run.dir={tmp_path / 'bad'}"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "unknown ['wind']" in err[0], err
    code = main(["robustness", "plant=cartpole", "controller=lqr",
                 f"hydra.run.dir={tmp_path / 'cp'}"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "defined for the acrobot" in err[-1] and "cartpole" in err[-1], err
    # a balancer alone, from hanging: a one-line refusal, not a silent score near 0
    code = main(["robustness", "controller=lqr", f"hydra.run.dir={tmp_path / 'lqr'}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "controller lqr only balances" in err[0], err


def test_robustness_on_validation_chooses_on_other_performance_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """protocol.split=validation: the performance line is the validation mean, labelled as
    for choosing, never the board's figure."""
    from hppo.evaluation.realai import VALIDATION_PERFORMANCE

    out = tmp_path / "v"
    code = main(["robustness", "controller=energy", "protocol.levels=2", "protocol.repeats=1",
                 "protocol.perturbation_runs=1", "protocol.split=validation", "plots=false",
                 "progress=false", f"hydra.run.dir={out}"])  # fmt: skip
    assert code == 0
    second = capsys.readouterr().out.splitlines()[1]
    n = int(VALIDATION_PERFORMANCE["runs"])
    assert second.startswith("performance score ") and "validation, for choosing" in second
    assert f"the mean over {n} runs" in second and "board's figure" not in second, second
    perf = pd.read_csv(out / "performance.csv")
    assert perf["runs"].iloc[0] == n and perf["split"].iloc[0] == "validation"
    assert not perf["board_comparable"].iloc[0]
    assert f"{perf['score'].iloc[0]:.3f}" in second


def test_compare_scores_every_controller_of_its_tables_on_the_protocol(tmp_path: Path) -> None:
    """compare's table: its own cells' controllers (tiny trained PPO and hybrid models), the
    learned ones per seed, on compare's acrobot preset."""
    from hppo.commands.compare.models import train_config
    from hppo.commands.compare.robustness import compare_robustness, robustness_markdown
    from hppo.commands.compare.run import run_compare  # noqa: F401  (compare's module loads)
    from hppo.commands.train import run_train
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    cfg = compose("compare", ["plant=acrobot", "seeds=1", "compare.acrobot.main.total_steps=256",
                              "compare.acrobot.main.n_envs=2", "compare.acrobot.main.eval_every=0",
                              "compare.acrobot.main.ppo_total_steps=256",
                              "robustness.levels=2", "robustness.repeats=1",
                              "robustness.categories=[delay,perturbation]",
                              "robustness.perturbation_runs=2"])  # fmt: skip
    models = {}
    for learner in ("ppo", "hybrid"):
        tcfg = train_config(cfg, "acrobot", learner, cfg.compare.acrobot.main, 0)
        run_train(tcfg, tmp_path / learner)
        models[("acrobot", learner, "main", 0)] = tmp_path / learner
    table = compare_robustness(cfg, "acrobot", models, 1)
    assert list(dict.fromkeys(table["controller"])) == list(paper_controllers())
    assert set(table["preset"]) == {"paper"}
    for _, g in table.groupby("controller"):
        cats = g[g["category"] != "overall"]
        assert list(cats["category"]) == ["delay", "perturbation"]
        assert g[g["category"] == "overall"]["score"].iloc[0] == pytest.approx(cats["score"].mean())
        assert g[g["category"] == "overall"]["runs"].iloc[0] == 2 + 2
    md = robustness_markdown(table, {"hybrid": "Hybrid PPO-SMC"})
    assert "## Robustness: acrobot (paper preset)" in md and "| Hybrid PPO-SMC |" in md


def paper_controllers() -> tuple[str, ...]:
    from hppo.config import paper

    return paper.CONTROLLERS


def test_a_sweep_over_controllers_ends_with_their_scores_side_by_side(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    small = ["protocol.levels=2", "protocol.repeats=1", "protocol.perturbation_runs=2",
             "protocol.categories=[torque_noise,delay]", "progress=false"]  # fmt: skip
    assert main(["robustness", "-m", "controller=energy", "controller.balancer.name=lqr,smc",
                 *small, f"hydra.sweep.dir={sweep}"]) == 0  # fmt: skip
    report = sweep / "report"
    wide = pd.read_csv(report / "robustness_scores.csv")
    by = "controller.balancer.name"
    assert sorted(set(wide[by])) == ["lqr", "smc"]
    for job, label in ((0, "lqr"), (1, "smc")):
        own = pd.read_csv(sweep / str(job) / "scores.csv")
        got = wide[wide[by] == label].set_index("category")["score"]
        np.testing.assert_allclose(got.loc[own["category"]].to_numpy(), own["score"].to_numpy())
    md = (report / "report.md").read_text()
    assert "## Robustness scores" in md
    assert "| energy, controller.balancer.name=lqr |" in md
    assert "| energy, controller.balancer.name=smc |" in md
    assert (report / "robustness_scores.png").is_file()
    assert md.count("](robustness_scores.png)") == 1  # linked once, beside its table
    # each job against the best, unit by unit: the difference is that of the overall scores
    paired = pd.read_csv(report / "robustness_paired.csv")
    overall = wide[wide["category"] == "overall"].set_index("job")["score"]
    best = int(overall.idxmax())
    assert set(paired["best_job"]) == {best}
    got = paired[paired["category"] == "overall"].set_index("job")
    np.testing.assert_allclose(got["difference"], overall.loc[got.index] - overall[best],
                               atol=1e-12)  # fmt: skip
    assert got.loc[best, "se"] == 0 and PAIRED_COLUMN in md and "| best |" in md
    # the board's rule is named, and the small protocol is not the board's figure
    assert "a noise level passes when more than half" in md
    assert "Not the board's figure: energy, controller.balancer.name=lqr" in md


def test_a_sweep_over_seeds_reports_each_seed_and_pairs_none(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    small = ["protocol.levels=2", "protocol.repeats=1", "protocol.perturbation_runs=2",
             "protocol.categories=[torque_noise,delay]", "progress=false"]  # fmt: skip
    assert main(["robustness", "-m", "controller=energy", "seed=0,1",
                 "protocol.split=validation", *small, f"hydra.sweep.dir={sweep}"]) == 0  # fmt: skip
    md = (sweep / "report" / "report.md").read_text()
    # one row per seed (before: the report failed on two jobs of one label)
    assert "| energy, seed=0 |" in md and "| energy, seed=1 |" in md
    # other seeds run other rows and, on validation, other levels: not paired
    assert "other units" in md
    first = [int(pd.read_csv(sweep / str(j) / "runs.csv")["seed"].min()) for j in (0, 1)]
    assert first == [Protocol(split="validation").seed(k) for k in (0, 1)]
    # jobs not told apart by their seed either: by their job number
    over = sweep / "1" / ".hydra" / "overrides.yaml"
    over.write_text(over.read_text().replace("seed=1", "seed=0"))
    build_report(sweep, sweep / "again")
    md = (sweep / "again" / "report.md").read_text()
    assert "| energy, job 0 |" in md and "| energy, job 1 |" in md


def test_a_paired_difference_counts_unit_by_unit_and_refuses_other_units() -> None:
    def table(delay: list[int], noise: list[int]) -> pd.DataFrame:
        return pd.DataFrame({"category": ["delay"] * 4 + ["torque_noise"] * 2,
                             "parameter": ["delay_s"] * 4 + ["torque_std"] * 2,
                             "level_index": [0, 1, 2, 3, 0, 1],
                             "repeat": [0, 0, 0, 0, -1, -1],
                             "seed": [0, 1, 2, 3, 0, 10],
                             "passed": [bool(v) for v in delay + noise]})  # fmt: skip

    base, other = table([1, 1, 0, 0], [1, 1]), table([1, 0, 1, 1], [1, 0])
    d = paired_difference(base, other)
    assert d is not None
    d = d.set_index("category")
    # delay: d = (0, -1, 1, 1), mean 1/4, std (ddof 1) sqrt(11/12), over sqrt(4)
    assert d.loc["delay", "difference"] == pytest.approx(0.25)
    assert d.loc["delay", "se"] == pytest.approx(np.sqrt(11 / 12) / 2)
    assert d.loc["torque_noise", "difference"] == pytest.approx(-0.5)
    assert d.loc["overall", "difference"] == pytest.approx((0.25 - 0.5) / 2)
    se = np.hypot(d.loc["delay", "se"], d.loc["torque_noise", "se"]) / 2
    assert d.loc["overall", "se"] == pytest.approx(se)
    same = paired_difference(base, base)
    assert same is not None and not same[["difference", "se"]].to_numpy().any()
    # shuffled rows pair by their keys, not their order
    back = paired_difference(other.iloc[::-1], base)
    assert back is not None
    assert back.set_index("category").loc["delay", "difference"] == pytest.approx(-0.25)
    # other levels (another protocol) or other rows (another seed or split): not paired
    moved = other.assign(level_index=other["level_index"] + 1)
    assert paired_difference(base, moved) is None
    assert paired_difference(base, other.assign(seed=other["seed"] + 10_000_000)) is None
    assert paired_difference(base, other.iloc[:-1]) is None


def test_a_bank_of_delays_ends_each_delay_run_on_the_member_of_its_delay() -> None:
    """``estimator.delays``: the delay category's runs at 0, 0.02 and 0.04 s, the energy
    swing-up's saturated torque telling the bank's members apart: each run's ``told_delay``
    is its own delay; a single filter writes no such column."""
    from hppo.config import builders
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose
    from hppo.evaluation.protocol import protocol_task

    register_configs()
    bank = ["controller=energy", "estimator=kalman", "estimator.delays=[0,0.02,0.04]"]
    cfg = compose("robustness", bank)
    plant = builders.build_plant(cfg.plant)
    protocol = Protocol(levels=3, categories=("delay",))
    ctrl = builders.config_controller(cfg, plant, protocol_task(protocol))
    for overrides in (bank, bank[:2]):
        est = compose("robustness", overrides).estimator
        factory = functools.partial(builders.build_estimator, est)
        runs = run_protocol(plant, ctrl, protocol, estimator_factory=factory)
        if overrides is bank:
            np.testing.assert_allclose(runs["level"], [0.0, 0.02, 0.04])
            np.testing.assert_allclose(runs["told_delay"], runs["level"])
    single = runs
    assert "told_delay" not in single.columns
