"""``hppo compare`` end to end at toy size: files, tables, model reuse, same bytes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hppo.commands.compare.learning import learning_curves, learning_curves_figure
from hppo.commands.compare.outputs import _facts, budget_table, convergence_rules, representative
from hppo.commands.compare.run import convergence_table
from hppo.config import paper
from hppo.evaluation.convergence import convergence_summary
from hppo.evaluation.simulate import EvalResult
from hppo.reports.paper_tables import build_table

TINY = [
    "plant=cartpole", "seeds=1", "episodes=2", "workers=1", "scenarios=[none,impulse]",
    "compare.cartpole.convergence.total_steps=512", "compare.cartpole.convergence.n_envs=4",
    "compare.cartpole.main.total_steps=512", "compare.cartpole.main.n_envs=4",
    "gif_seconds=0.5", "noise_episodes=2", "noise_scales=[1,30]",
]  # fmt: skip


def _compare(cwd: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hppo.cli.main", "compare", *TINY, *extra],
        cwd=cwd, capture_output=True, text=True, timeout=600, env=dict(os.environ),
    )  # fmt: skip


def test_compare_writes_tables_figures_report_and_reuses_models(tmp_path: Path) -> None:
    first = _compare(tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "training 4 models" in first.stdout
    runs = sorted((tmp_path / "outputs" / "compare").iterdir())
    run = runs[0]
    for name in ("table1.csv", "table1.md", "table1.tex", "episodes.csv", "report.md",
                 "cartpole_learning_curves.png", "cartpole_trajectories.png",
                 "cartpole_push_response.png", "cartpole_hybrid_swingup.gif",
                 "cartpole_noise.png", "noise.csv"):  # fmt: skip
        assert (run / name).is_file(), name
    table = pd.read_csv(run / "table1.csv", dtype=str)
    assert {"PPO", "PPO: paper", "SMC (as printed)", "Hybrid PPO-SMC", "LQR"} <= set(table)
    # the paper's "after switching": beside the settled error
    row = table[(table.metric == "settled_rms_angle_error_deg") & (table.scenario == "none")]
    row = row.iloc[0]
    assert row["PPO: paper"] == "0.8" and "[" in row["LQR"]  # mean [95 % CI]
    episodes = pd.read_csv(run / "episodes.csv")
    # 6 controllers x 2 scenarios x 1 seed x 2 episodes
    assert len(episodes) == 24
    assert set(episodes.controller) == {"ppo", "smc_paper", "smc", "hybrid", "lqr", "energy"}
    report = (run / "report.md").read_text()
    assert "Table 1" in report and "![cartpole_trajectories.png]" in report
    assert "The GIF shows the hybrid's episode " in report
    noise = pd.read_csv(run / "noise.csv")
    # 6 controllers x (kalman, raw) x 2 levels x 2 episodes, the levels 30x apart
    assert len(noise) == 48 and set(noise.estimator) == {"kalman", "none"}
    stds = sorted(set(noise.angle_std_rad))
    assert np.isclose(stds[1], 30 * stds[0])
    # held is the balance task's bar: the balancers' held is their success; it never
    # fails where the 2 deg success bar passes
    balancers = noise[noise.controller.isin(["lqr", "smc", "smc_paper"])]
    assert (balancers.held == balancers.success).all()
    assert not (noise.success & ~noise.held).any()
    # the Gym balance protocol: the mean return bar; the paper's (swing-up) rule is n/a
    conv = pd.read_csv(run / "convergence.csv")
    assert {"episodes", "paper_episodes"} <= set(conv) and conv["paper_episodes"].isna().all()
    paper_row = table[table.metric == "paper_convergence_episodes"].iloc[0]
    assert paper_row["PPO"] == "n/a (balance task)"
    assert "rolling mean return >= 475" in report and "the paper's definition" in report
    # every row says what it is over; the claims ledger: every claim, a verdict each, the
    # acrobot's not run here
    assert set(table["n"].dropna()) >= {"2 (1 seed x 2)"}
    claims = pd.read_csv(run / "claims.csv")
    assert len(claims) >= 14 and len(claims) == len(paper.CLAIMS)
    assert set(claims.verdict) <= {"holds", "does not hold", "not comparable"}
    assert claims.reason.notna().all()
    acrobot = claims[claims.plant == "acrobot"]
    assert (acrobot.verdict == "not comparable").all()
    assert acrobot.reason.str.startswith("not run").all()
    measured = claims[(claims.plant == "cartpole") & claims.measured.notna()]
    assert len(measured) and measured.n.str.contains("episodes|seed").all()
    assert "## Claims ledger" in report and "Verdict rule:" in report

    # the same training configs (the noise figure and the GIF off): models from the cache
    second = _compare(tmp_path, "noise_episodes=0", "gif=false")
    assert second.returncode == 0, second.stderr[-3000:]
    assert "all models found in the cache" in second.stdout
    run2 = sorted((tmp_path / "outputs" / "compare").iterdir())[1]
    for name in ("table1.csv", "episodes.csv", "claims.csv"):
        assert (run / name).read_bytes() == (run2 / name).read_bytes(), name


def test_claim_only_cells_run_the_paper_s_smc_from_where_its_claims_start() -> None:
    """SMC alone from within 10 deg (a balance task) and from hanging (the swing-up task),
    for the claims ledger: undisturbed, and only for the controllers the claims name."""
    from hppo.commands.compare.cells import cell_config, claim_cells
    from hppo.config import builders
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    assert claim_cells("acrobot", "smc_paper") == ["start_10deg", "from_hanging"]
    assert claim_cells("acrobot", "lqr") == [] and claim_cells("cartpole", "smc_paper") == []
    cfg = compose("compare", [])
    near = cell_config(cfg, "acrobot", "smc_paper", "start_10deg")
    assert near.task.name == "balance" and np.isclose(near.task.start_spread, np.deg2rad(10))
    assert near.disturbance.name == "none"
    hanging = cell_config(cfg, "acrobot", "smc_paper", "from_hanging")
    assert hanging.task.name == "swingup_balance" and hanging.disturbance.name == "none"
    # a balancer from hanging is refused, unless asked for on purpose
    with pytest.raises(ValueError, match="only balances"):
        builders.build_evaluation(hanging)
    spec = builders.build_evaluation(hanging, balancer_from_hanging=True)[1]
    assert spec.name == "swingup_balance"


def test_compare_rejects_bad_scenarios(tmp_path: Path) -> None:
    r = _compare(tmp_path, "scenarios=[none,wind]")
    assert r.returncode == 2
    assert "compare.scenarios" in r.stderr and "Traceback" not in r.stderr


MAIN = {"task": "swingup_balance", "preset": "paper", "action": "continuous",
        "eval_every": 50_000, "eval_early": [5_000, 10_000, 25_000], "eval_episodes": 25,
        "eval_scenarios": ["none", "random_init"]}  # fmt: skip


def _run(folder: Path, task: str, success: list[int], verticality: float,
         evals: list[tuple[int, float]] = (), stopped: dict | None = None,
         budget: int = 200_000) -> Path:  # fmt: skip
    """A hand-made training run folder: its learning curve, evaluations and summary."""
    folder.mkdir(parents=True)
    curve = pd.DataFrame({"episode": np.arange(1, len(success) + 1), "success": success,
                          "env_steps": 1000 * np.arange(1, len(success) + 1),
                          "max_verticality": verticality, "return": 0.0})  # fmt: skip
    curve.to_csv(folder / "learning_curve.csv", index=False)
    evaluations = [{"env_steps": float(k), "eval/success_rate": r} for k, r in evals]
    summary = {
        **convergence_summary(curve, "acrobot", task, 2000, evaluations, stopped),
        "num_timesteps": 1000 * len(success),
        "evaluations": evaluations,
        "stopped_early": stopped,
        "stop_score": None if not stopped else {"value": 0.97, "episodes": 400},
    }
    (folder / "train_summary.json").write_text(json.dumps(summary))
    (folder / "model_meta.json").write_text(json.dumps({"config": {"total_steps": budget}}))
    return folder


def test_convergence_rows_text_and_figure_from_the_summaries(tmp_path: Path) -> None:
    # PPO: successes from episode 31 (converges at 48), the hybrid never succeeds; both
    # get near upright every episode, so the paper's rule is met at the first window (20).
    # By the evaluations: PPO reaches 0.9 at 30k and stays at 50k; the hybrid's 0.95 at
    # 40k drops at 50k, its 0.96 at 60k is its last, confirmed by its stop rule
    stop = {"reason": "stop_when", "env_steps": 60_000.0,
            "confirmed": {"eval/success_rate": 0.97}}  # fmt: skip
    models = {
        ("acrobot", "ppo", "main", 0): _run(tmp_path / "p", "swingup_balance",
                                             [0] * 30 + [1] * 30, 0.99,
                                             [(10_000, 0.2), (30_000, 0.9), (50_000, 0.95)]),
        ("acrobot", "hybrid", "main", 0): _run(tmp_path / "h", "swingup_balance", [0] * 60, 0.99,
                                                [(40_000, 0.95), (50_000, 0.5), (60_000, 0.96)],
                                                stop),
        ("acrobot", "hybrid", "main", 1): _run(tmp_path / "h1", "swingup_balance", [0] * 60,
                                                0.99, [(40_000, 0.95)], budget=800_000),
    }  # fmt: skip
    conv = convergence_table(models)
    ppo, hybrid = (conv[conv.controller == c].iloc[0] for c in ("ppo", "hybrid"))
    assert (ppo["episodes"], ppo["paper_episodes"]) == (48.0, 20.0)
    assert np.isnan(hybrid["episodes"]) and hybrid["paper_episodes"] == 20.0
    # (c): steps, and the training episodes finished by then (one per 1000 steps)
    assert (ppo["eval_convergence_steps"], ppo["eval_convergence_episodes"]) == (30_000, 30)
    assert (hybrid["eval_convergence_steps"], hybrid["eval_convergence_episodes"]) == (60_000, 60)
    never = conv[(conv.controller == "hybrid") & (conv.seed == 1)].iloc[0]
    assert np.isnan(never["eval_convergence_steps"]) and never["eval_budget"] == 800_000
    assert ppo["episodes_rule"].startswith("(b) training success")
    assert ppo["paper_episodes_rule"].startswith("(a) the paper's")
    assert ppo["eval_rule"].startswith("(c) evaluations")
    protocol = {"main": MAIN}
    rules = convergence_rules("acrobot", models, protocol)
    assert rules["rule"]["column"] == "success" and rules["paper"]["column"] == "max_verticality"
    episodes = pd.DataFrame(columns=["plant", "controller", "scenario"])
    table = build_table("acrobot", paper.ROWS["acrobot"][:4], episodes, conv,
                        controllers=paper.CONTROLLERS, labels=paper.LABELS, claims=paper.PAPER,
                        claimed=paper.CLAIMED).set_index("metric")  # fmt: skip
    assert table.loc["convergence_episodes", "PPO"].startswith("48 (median of 1")
    assert table.loc["convergence_episodes", "Hybrid PPO-SMC"] == "never (median of 2, 2 never)"
    assert table.loc["paper_convergence_episodes", "Hybrid PPO-SMC"].startswith("20 (")
    # the evaluation rows: a seed that never got there says its budget
    assert table.loc["eval_convergence_steps", "PPO"].startswith("30000 (median of 1")
    hyb = table.loc["eval_convergence_steps", "Hybrid PPO-SMC"]
    assert hyb.startswith("never (median of 2, 1 never within 800,000 steps")
    assert table.loc["eval_convergence_episodes", "SMC (designed)"] == "n/a"
    # the paper's claims sit beside the paper's definition
    assert table.loc["paper_convergence_episodes", "PPO: paper"] == "1200"
    ran = {"scenarios": {}, "tasks": {}, "plant": type("P", (), {"dt": 0.01})()}
    facts = _facts(ran, rules)
    assert facts["convergence"].startswith("(b) the training success rate: ")
    assert "20-episode rolling rate of the task's success >= 0.9" in facts["convergence"]
    assert facts["paper_convergence"].startswith("(a) the paper's definition: ")
    assert "max_verticality > 0.9" in facts["paper_convergence"]
    assert facts["eval_convergence"].startswith("(c) by the evaluations")
    assert "at 5,000, 10,000, 25,000 steps, then every 50,000 steps" in facts["eval_convergence"]
    # the figure: the evaluations and the training episodes, against environment steps
    curves = learning_curves("acrobot", models)
    evals = curves.dropna(subset=["eval_success"])
    assert len(evals) == 7 and set(evals["job"]) == {"ppo-0", "hybrid-0", "hybrid-1"}
    assert curves["success"].notna().sum() == 180
    png = learning_curves_figure(tmp_path, "acrobot", models, MAIN, paper.LABELS,
                                 {"ppo": "tab:blue", "hybrid": "tab:red"}, 20)  # fmt: skip
    assert png is not None and png.stat().st_size > 0
    # the budgets line reports the confirmed score
    budgets = budget_table(models)
    assert budgets["confirmed"].notna().sum() == 1


def test_representative_episode_is_a_typical_one_of_the_majority_outcome() -> None:
    n, K = 5, 4
    err = np.zeros((n, K, 1))
    err[:, :, 0] = np.array([0.1, 0.5, 0.3, 9.0, 0.2])[:, None]  # mean |error| per episode
    r = EvalResult(dt=0.1, angle_errors=err, verticality=np.ones((n, K)), u=np.zeros((n, K)),
                   cart_x=None, mode=np.zeros((n, K)), steps=np.full(n, K - 1),
                   end_reason=np.array(["time_limit"] * n),
                   success=np.array([True, True, True, False, True]),
                   seeds=np.arange(100, 105))  # fmt: skip
    k, label = representative(r)
    # held like 4 of 5; their errors 0.1, 0.5, 0.3, 0.2: the median-ranked is 0.2 (episode 4)
    assert k == 4 and label == "episode 4 (seed 104), held like 4 of 5"
    r.success[:] = [True, False, False, False, True]
    k, label = representative(r)
    # failed like 3 of 5; errors 0.5, 0.3, 9.0: the median is 0.5 (episode 1)
    assert k == 1 and label.endswith("failed like 3 of 5")


def test_each_protocol_trains_with_its_own_stop_rule() -> None:
    """compare's cart-pole learners stop on the worst scenario, the acrobot's on the mix
    (conf/compare.yaml), and a misspelt stop metric is refused before any training."""
    from hppo.commands.compare.models import train_config
    from hppo.config.builders import check_compare
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    cfg = compose("compare", [])
    for plant, metric, bar in (("cartpole", "eval/min_success_rate", 0.92),
                               ("acrobot", "eval/success_rate", 0.95)):  # fmt: skip
        for learner in ("ppo", "hybrid"):
            tcfg = train_config(cfg, plant, learner, cfg.compare[plant].main, 0)
            assert (tcfg.stop_metric, tcfg.stop_at) == (metric, bar), (plant, learner)
            # standalone PPO with its own searched settings, the hybrid's PPO with tuned
            alone = cfg.compare[plant].main.ppo_alone
            want = alone if learner == "ppo" and alone else "tuned"
            assert (
                train_config(cfg, plant, learner, cfg.compare[plant].main, 0).ppo
                == compose("train", [f"ppo={want}"]).ppo
            ), (plant, learner)
    # paper_full: the acrobot's learners plateau on the return (PPO alone never holds)
    full = compose("compare", ["experiment=paper_full"])
    for learner in ("ppo", "hybrid"):
        tcfg = train_config(full, "acrobot", learner, full.compare.acrobot.main, 0)
        assert (tcfg.stop_at, tcfg.plateau_evals) == (None, 8)
        assert (tcfg.plateau_metric, tcfg.plateau_delta) == ("eval/mean_return", 10.0)
    tcfg = train_config(full, "cartpole", "ppo", full.compare.cartpole.main, 0)
    assert tcfg.plateau_metric is None and tcfg.plateau_delta == 0.01
    bad = compose("compare", ["compare.acrobot.main.stop_metric=eval/succes_rate"])
    with pytest.raises(ValueError, match=r"compare\.acrobot\.main\.stop_metric: unknown metric"):
        check_compare(bad)


def test_compare_s_compose_is_hydras_compose(monkeypatch: pytest.MonkeyPatch) -> None:
    # compose keeps Hydra's composition of the group overrides and applies the value
    # overrides to a copy: each config compare builds must be the one Hydra composes
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from omegaconf import OmegaConf

    from hppo.commands.compare import models as model_cache
    from hppo.commands.compare.cells import cell_config
    from hppo.config import compose as composing
    from hppo.config.commands import register_configs

    register_configs()
    monkeypatch.setattr(composing, "_BASES", {})
    calls: list[tuple[str, list[str]]] = []
    real = composing._compose

    def recorded(name: str, overrides: list[str]) -> object:
        calls.append((name, list(overrides)))
        return real(name, overrides)

    monkeypatch.setattr(composing, "_compose", recorded)
    cfg = composing.compose("compare", ["+extra_key=1"])  # an add goes with the groups
    assert cfg.extra_key == 1
    plant = "acrobot"
    for learner in model_cache.LEARNERS:
        for seed in (0, 1):
            model_cache.train_config(cfg, plant, learner, cfg.compare[plant].main, seed)
    for name in ("hybrid", "lqr"):  # a learned one (its overrides) and a balance-only one
        for scenario in ("none", "sensor_noise"):
            cell_config(cfg, plant, name, scenario)
        for scale in (3.0, 30.0):
            cell_config(cfg, plant, name, "sensor_noise", [f"disturbance.scale={scale}",
                                                           "estimator=none"])  # fmt: skip
    # the groups were composed once per choice of groups: compare's, a learner's (its seeds
    # share it), a cell's per (controller, scenario, estimator) (the noise scales share it) ...
    assert len(calls) == 1 + 2 * 2 + 2 * 4
    assert len(composing._BASES) == 1 + 2 + 2 * 3
    # ... and every config is Hydra's, values, types and struct flag alike
    with initialize_config_module("hppo.conf", version_base="1.3"):
        for name, overrides in calls:
            ours, hydras = real(name, overrides), hydra_compose(name, overrides=overrides)
            assert OmegaConf.to_yaml(ours) == OmegaConf.to_yaml(hydras), overrides
            assert OmegaConf.is_struct(ours) and OmegaConf.is_struct(hydras)
