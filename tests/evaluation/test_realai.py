"""RealAIGym's published scores: the board's per-level rule, what makes a score the board's
figure, the performance score's criteria, and the validation split."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pandas as pd
import pytest

from hppo.evaluation.protocol import CATEGORIES, Protocol, category_batch, model_levels
from hppo.evaluation.realai import (
    PERFORMANCE_NORMS,
    board_differences,
    performance_criteria,
    run_performance,
    scores,
)
from hppo.evaluation.seeds import PROTOCOL_VALIDATION_OFFSET
from hppo.plants import make_plant


def _runs(category: str, success: np.ndarray) -> pd.DataFrame:
    """Runs of one category: ``success`` (levels, repeats)."""
    levels, reps = success.shape
    return pd.DataFrame({"category": category, "parameter": "p",
                         "level_index": np.repeat(np.arange(levels), reps),
                         "success": success.reshape(-1)})  # fmt: skip


def _their_noise_score(success: np.ndarray) -> float:
    """The board's ``get_measurement_noise_score``: the mean over repeats > 0.5, per level."""
    return float(np.mean(np.average(success, axis=1) > 0.5))


def test_noise_categories_score_levels_whose_majority_succeeds() -> None:
    rng = np.random.default_rng(3)
    # levels at 6, 5 and 4 of 10: only the first passes (more than half), 1 of 3 levels
    exact = np.zeros((3, 10), dtype=bool)
    exact[0, :6], exact[1, :5], exact[2, :4] = True, True, True
    random = rng.random((21, 10)) < rng.random((21, 1))
    for success in (exact, random):
        runs = pd.concat([_runs("velocity_noise", success), _runs("torque_noise", ~success),
                          _runs("delay", success[:, :1])], ignore_index=True)  # fmt: skip
        s = scores(runs).set_index("category")
        assert s.loc["velocity_noise", "score"] == pytest.approx(_their_noise_score(success))
        assert s.loc["torque_noise", "score"] == pytest.approx(_their_noise_score(~success))
        assert s.loc["velocity_noise", "fraction"] == pytest.approx(success.mean())
        # a category of single runs: the fraction of runs, as before
        assert s.loc["delay", "score"] == pytest.approx(success[:, 0].mean())
        assert s.loc["delay", "units"] == len(success)
        assert s.loc["overall", "score"] == pytest.approx(s["score"].iloc[:3].mean())
    assert scores(_runs("velocity_noise", exact))["score"].iloc[0] == pytest.approx(1 / 3)


def test_only_the_published_protocol_on_the_boards_robot_is_the_boards_figure() -> None:
    acrobot = make_plant("acrobot", "realaigym")
    assert board_differences(Protocol(), acrobot) == []
    designed = {c: {"estimator": "kalman", "measured": "positions"} for c in CATEGORIES}
    assert board_differences(Protocol(), acrobot, designed) == []  # one design for all
    cases = [
        (Protocol(levels=5), acrobot, "protocol.levels=5"),
        (Protocol(split="validation"), acrobot, "protocol.split=validation"),
        (Protocol(start=(np.pi, 0.0, 0.0, 0.0)), acrobot, "protocol.start"),
        (Protocol(categories=("model",)), acrobot, "protocol.categories"),
        (Protocol(), make_plant("acrobot", "paper"), "plant.preset=paper"),
        (Protocol(), make_plant("acrobot", "realaigym", link_mass_2=0.7), "plant.link_mass_2"),
        (Protocol(), make_plant("acrobot", "realaigym", input_limit=10.0), "input_limit"),
        (Protocol(), make_plant("cartpole"), "plant cartpole"),
    ]
    for protocol, plant, why in cases:
        diff = board_differences(protocol, plant)
        assert len(diff) == 1 and why in diff[0], (why, diff)
    designed["delay"] = {"estimator": "kalman", "measured": "all"}
    assert "designed differently" in board_differences(Protocol(), acrobot, designed)[0]


def _upright(n: int) -> np.ndarray:
    x = np.zeros((n, 4))
    x[:, 0] = np.pi
    return x


def test_performance_criteria_on_trajectories_with_known_answers() -> None:
    plant = make_plant("acrobot", "realaigym")
    dt, n = 0.002, 5000
    t = dt * np.arange(n)
    # upright throughout, no torque: swung up at the board's first sample checked (t[1])
    c = performance_criteria(plant, _upright(n), np.zeros(n), dt)
    assert c["success"] == 1.0 and c["swingup_time"] == pytest.approx(t[1])
    assert c["energy"] == c["torque_cost"] == c["torque_smoothness"] == c["velocity_cost"] == 0
    assert c["score"] == pytest.approx(1 - np.tanh(np.pi * t[1] / 20.0) / 5)
    # hanging, then upright from 2 s on, with the elbow turning at 1 rad/s under 1 N m
    x = _upright(n)
    x[t < 2.0, 0] = 0.0
    x[:, 1] = 1e-3 * np.sin(t)  # small: the tip stays above 0.9 of the length
    x[:, 3] = 1e-3 * np.cos(t)
    u = np.ones(n)
    c = performance_criteria(plant, x, u, dt)
    assert c["swingup_time"] == pytest.approx(2.0) and c["success"] == 1.0
    assert c["torque_cost"] == pytest.approx((n - 1) * dt)
    assert c["energy"] == pytest.approx(np.sum(np.abs(np.diff(x[:, 1]))))
    assert c["velocity_cost"] == pytest.approx(np.sum(x[:-1, 3] ** 2) * dt)
    expect = 1 - np.mean([np.tanh(np.pi * c[k] / v) for k, v in PERFORMANCE_NORMS.items()])
    assert c["score"] == pytest.approx(expect)
    # a torque alternating +-1: its changes have std 2 (the smoothness criterion)
    alt = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    assert performance_criteria(plant, x, alt, dt)["torque_smoothness"] == pytest.approx(2.0)
    # falling at the second-to-last sample, hanging throughout, or a short (diverged) run:
    # not swung up, score 0
    x_fall = _upright(n)
    x_fall[n - 2, 0] = 0.0
    for bad in (performance_criteria(plant, x_fall, u, dt),
                performance_criteria(plant, np.zeros((n, 4)), u, dt),
                performance_criteria(plant, _upright(n // 2), u[: n // 2], dt)):  # fmt: skip
        assert bad["success"] == 0.0 and bad["score"] == 0.0


def _energy_swingup(plant: str = "acrobot") -> tuple[Any, Any]:
    """``plant`` (its realaigym preset) and ``hppo robustness``'s energy + SMC controller."""
    from hppo.config import builders
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose
    from hppo.evaluation.protocol import protocol_task

    register_configs()
    cfg = compose("robustness", [f"plant={plant}", "controller=energy"])
    built = builders.build_plant(cfg.plant)
    return built, builders.config_controller(cfg, built, protocol_task(Protocol()))


def test_performance_run_of_the_energy_swingup_swings_up() -> None:
    plant, ctrl = _energy_swingup()
    c = run_performance(plant, ctrl)
    assert c["success"] == 1.0 and 0.0 < c["score"] < 1.0
    assert 0.0 < c["swingup_time"] < 10.0
    assert c["torque_cost"] <= plant.input_limit**2 * 10.0


@pytest.mark.parametrize("name", ["acrobot", "pendubot"])
def test_swingups_score_below_the_ceiling_at_their_smoothness(name: str) -> None:
    """The ceiling's premises hold on real swing-ups: the energy criterion is at least the
    potential energy gained, and the torque cost times the velocity cost at least its
    square; so the score is at most the ceiling at the run's smoothness, which falls as the
    torque gets rougher."""
    from hppo.evaluation.realai import performance_ceiling, swingup_work

    plant, ctrl = _energy_swingup(name)
    c = run_performance(plant, ctrl)
    work = swingup_work(plant)
    assert c["success"] == 1.0 and work > 0
    assert c["energy"] >= 0.99 * work
    assert c["torque_cost"] * c["velocity_cost"] >= 0.99 * work**2
    ceiling = performance_ceiling(plant, c["torque_smoothness"])
    assert c["score"] <= ceiling
    rough = [performance_ceiling(plant, s) for s in (0.0, 0.01, 0.03, 0.1, 1.0)]
    assert all(a > b for a, b in itertools.pairwise(rough)) and rough[0] < 1.0
    # a saturated smoothness term (1 N m: tanh(10 pi) = 1) costs exactly a fifth
    assert rough[0] - rough[-1] == pytest.approx(0.2, abs=1e-12)


def test_validation_performance_runs_other_starts_and_means_the_swung_up_ones() -> None:
    from hppo.evaluation.realai import VALIDATION_PERFORMANCE

    plant, ctrl = _energy_swingup()
    test = run_performance(plant, ctrl)
    n, spread = int(VALIDATION_PERFORMANCE["runs"]), VALIDATION_PERFORMANCE["spread"]
    first = Protocol(split="validation").seed(0)
    val = run_performance(plant, ctrl, runs=n, spread=spread, seed=first)
    again = run_performance(plant, ctrl, runs=n, spread=spread, seed=first)
    other = run_performance(plant, ctrl, runs=n, spread=spread, seed=1)
    assert val == again and val != other  # seeded by its rows, not by the test's start
    assert val["runs"] == n and 0.0 < val["success"] <= 1.0 and 0.0 < val["score"] < 1.0
    # other starts than the test's: another swing-up time, not the test's run n times
    assert val["swingup_time"] != test["swingup_time"] and "runs" not in test
    for bad in ({"runs": 3}, {"spread": 0.02}, {"runs": 3, "spread": -1.0}):
        with pytest.raises(ValueError, match="performance runs"):
            run_performance(plant, ctrl, **bad)  # type: ignore[arg-type]


def test_validation_split_draws_other_levels_in_the_same_ranges_and_seeds() -> None:
    plant = make_plant("acrobot", "realaigym")
    test, val = Protocol(), Protocol(split="validation")
    lt, lv = model_levels(test, plant.params), model_levels(val, plant.params)
    n = test.levels
    for name in lt:
        a, b = lt[name], lv[name]
        assert len(b) == len(a) and np.all(np.diff(b) >= 0)
        assert not np.isin(b, a).any(), name  # none of the test's levels
        # one level in each of n equal strata of the test's range, so both ends are drawn
        stratum = np.floor((b - a[0]) / (a[-1] - a[0]) * n).astype(int)
        assert stratum.tolist() == list(range(n)), name
    assert not np.allclose(lv["m1r1"] / lt["m1r1"][10], lv["I1"] / lt["I1"][10])  # own streams
    for cat in ("velocity_noise", "torque_noise", "torque_response", "delay"):
        rt, _ = category_batch(test, plant, cat)
        rv, _ = category_batch(val, plant, cat)
        assert len(rt) == len(rv) and not np.isin(rv["level"].unique(), rt["level"]).any()
        lo, hi = getattr(test, cat)
        stratum = np.floor((rv["level"].unique() - lo) / (hi - lo) * n).astype(int)
        assert stratum.tolist() == list(range(n)), cat
    assert test.seed(0) == 0 and val.seed(0) == PROTOCOL_VALIDATION_OFFSET
    # each seed its own rows: no row seed of one (seed, split) in another's range
    rows = max(test.runs(c) for c in test.categories)
    starts = sorted(p.seed(k) for p in (test, val) for k in range(3))
    assert np.all(np.diff(starts) >= rows), starts
    # and on validation its own levels, as stratified
    other = model_levels(val, plant.params, seed=1)
    assert all(not np.isclose(other[k], lv[k]).any() for k in lv)
    for name, b in other.items():
        a = lt[name]
        stratum = np.floor((b - a[0]) / (a[-1] - a[0]) * n).astype(int)
        assert stratum.tolist() == list(range(n)), name
    assert model_levels(test, plant.params, seed=1)["m2"].tolist() == lt["m2"].tolist()
    with pytest.raises(ValueError, match=r"runs in one category.*fewer protocol\.levels"):
        Protocol(levels=100_000)
    with pytest.raises(ValueError, match=r"protocol\.split must be one of"):
        Protocol(split="train")


def _their_scores(runs: pd.DataFrame) -> dict[str, float]:
    """The board's ``get_scores`` on its results layout, built from our runs.

    Their ``benchmark_results.pkl``: ``meas_noise_robustness[mode]["successes"]`` and
    ``u_noise_robustness["successes"]`` (levels x repeats), the others a flat list.
    """

    def grid(cat: str) -> np.ndarray:
        g = runs[runs["category"] == cat].sort_values(["level_index", "repeat"])
        return g["success"].to_numpy().reshape(g["level_index"].nunique(), -1)

    res = {"meas_noise_robustness": {"vel": {"successes": grid("velocity_noise")}},
           "u_noise_robustness": {"successes": grid("torque_noise")}}  # fmt: skip
    out = {}
    for nf in res["meas_noise_robustness"]:
        succ = np.average(res["meas_noise_robustness"][nf]["successes"], axis=1)
        out["velocity_noise"] = float(np.sum(np.where(succ > 0.5, True, False)) / len(succ))
    succ = np.average(res["u_noise_robustness"]["successes"], axis=1)
    out["torque_noise"] = float(np.sum(np.where(succ > 0.5, True, False)) / len(succ))
    return out


@pytest.mark.parametrize("balancer", ["lqr", "smc"])
def test_energy_swingups_score_as_the_boards_rule_on_the_published_noise_levels(
    balancer: str,
) -> None:
    """From hanging on raw measurements, the energy swing-up with either balancer: the same
    noise levels pass by our scores as by a transcription of theirs."""
    from hppo.config import builders
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose
    from hppo.evaluation.protocol import protocol_task, run_protocol

    register_configs()
    cfg = compose("robustness", ["controller=energy", f"controller.balancer.name={balancer}"])
    assert cfg.estimator.name == "none"  # the board's default: raw measurements
    plant = builders.build_plant(cfg.plant)
    protocol = Protocol(categories=("velocity_noise", "torque_noise"))
    ctrl = builders.config_controller(cfg, plant, protocol_task(protocol))
    runs = run_protocol(plant, ctrl, protocol)
    ours = scores(runs).set_index("category")["score"]
    theirs = _their_scores(runs)
    for cat, v in theirs.items():
        assert ours[cat] == pytest.approx(v), cat
    # the rule matters here: some level is neither all nor none (else it decides nothing)
    rates = runs.groupby(["category", "level_index"])["success"].mean()
    assert ((rates > 0) & (rates < 1)).any()


def test_the_performance_energy_counts_the_actuated_joints_motion() -> None:
    """The acrobot's torque acts on the elbow, the pendubot's on the shoulder."""
    dt, n = 0.002, 5000
    x = _upright(n)
    x[:, 0] += 1e-3 * np.sin(np.arange(n) * dt)  # the shoulder moves
    x[:, 2] = 1e-3 * np.cos(np.arange(n) * dt)
    u = np.ones(n)
    shoulder = float(np.sum(np.abs(np.diff(x[:, 0]))))
    assert performance_criteria(make_plant("acrobot", "realaigym"), x, u, dt)["energy"] == 0.0
    energy = performance_criteria(make_plant("pendubot", "realaigym"), x, u, dt)["energy"]
    assert energy == pytest.approx(shoulder) and energy > 0
