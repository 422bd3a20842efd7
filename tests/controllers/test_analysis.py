"""The ``hppo linearize`` report: python-control checks behind the gains."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hppo.controllers.analysis import ETA_OVER_PHI, classify, linearize_report
from hppo.controllers.lqr import LQRController
from hppo.controllers.sliding_mode import SlidingModeController
from hppo.plants import make_plant


def eigs(pairs):  # type: ignore[no-untyped-def]
    return np.array([complex(re, im) for re, im in pairs])


def test_report_core_checks(plant) -> None:  # type: ignore[no-untyped-def]
    rep = linearize_report(plant)
    # plain data all the way down
    assert yaml.safe_load(yaml.safe_dump(rep)) == json.loads(json.dumps(rep))
    A, B = plant.linearize("upright")
    np.testing.assert_allclose(rep["A"], A)
    np.testing.assert_allclose(rep["B"], B)
    assert rep["controllability_rank"] == 4 and rep["controllable"]
    assert rep["open_loop_stability"] == "unstable"  # upright is an unstable equilibrium
    # LQR: stable, and the poles are eig(A - B K)
    lq = rep["lqr"]
    assert lq["stable"] and np.all(eigs(lq["closed_loop_poles"]).real < 0)
    K = np.array(lq["K"])[None, :]
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(A - B @ K)),
        np.sort_complex(eigs(lq["python_control_poles"])),
        atol=1e-8,
    )
    # the discrete LQR at the control period is always stable
    assert lq["dlqr"]["stable"] and max(lq["dlqr"]["eigenvalue_magnitudes"]) < 1
    # designed surface: reduced (sliding) dynamics stable, c B = 1 > 0
    sd = rep["smc_designed"]
    assert sd["sliding_stable"] and np.all(eigs(sd["sliding_poles"]).real < 0)
    assert sd["cB"] == pytest.approx(1.0)
    assert sd["surface_includes_cart"]
    assert sd["stable"]
    # the paper's acrobot law is never asymptotically stable
    assert not rep["smc_paper"]["stable_any"]
    assert [row["eta_over_phi"] for row in rep["smc_paper"]["sweep"]] == list(ETA_OVER_PHI)


@pytest.mark.parametrize("preset", ["paper", "gymnasium", "spong1994"])
def test_paper_acrobot_law_unstable(preset: str) -> None:
    rep = linearize_report(make_plant("acrobot", preset))["smc_paper"]
    for row in rep["sweep"]:
        assert row["stability"] == "unstable" and row["max_real_part"] > 1.0
        assert row["discrete"]["max_magnitude"] > 1.0
    assert rep["verdict"].startswith("unstable for every eta/phi")
    if preset == "paper":  # measured: a real pole at +87.8 1/s at the paper's eta/phi = 15
        assert rep["at_paper_gains"]["max_real_part"] == pytest.approx(87.77, abs=0.05)


def test_paper_cartpole_law_is_marginal_cart_drifts() -> None:
    plant = make_plant("cartpole", "paper")
    rep = linearize_report(plant)
    sp = rep["smc_paper"]
    assert not sp["stable_any"]
    for row in sp["sweep"]:
        e = eigs(row["closed_loop_poles"])
        assert row["stability"] == "marginal"
        assert np.sum(np.abs(e) < 1e-9) == 2  # double zero: cart position and velocity
        assert np.all(e[np.abs(e) >= 1e-9].real < 0)  # the pole's own modes are stable
    # at eta/phi = 150 the gain is too high for the 0.01 s control period
    last = sp["sweep"][-1]
    assert last["eta_over_phi"] == 150 and last["discrete"]["stability"] == "unstable"
    assert "marginal" in sp["verdict"] and "discrete" in sp["verdict"]
    assert rep["summary"]["lqr_stable"] and rep["summary"]["smc_designed_stable"]
    assert not rep["summary"]["smc_paper_stable"]


def test_discrete_checks_at_control_period() -> None:
    for name in ("cartpole", "acrobot"):
        rep = linearize_report(make_plant(name, "paper"))
        for key in ("lqr", "smc_designed"):
            d = rep[key]["discrete"]
            assert d["dt"] == 0.01 and d["stable"] and d["max_magnitude"] < 1
    # Acrobot-v1's 0.2 s step is too slow for the continuous LQR held by a ZOH, not for dlqr
    rep = linearize_report(make_plant("acrobot", "gymnasium"))
    assert not rep["lqr"]["discrete"]["stable"] and rep["lqr"]["dlqr"]["stable"]


def test_report_takes_controllers_or_settings() -> None:
    plant = make_plant("cartpole")
    a = linearize_report(plant, lqr={"R": 1.0}, smc={"k": 2.0}, eta_over_phi=[0.0, 15.0])
    b = linearize_report(
        plant,
        lqr=LQRController(plant, R=1.0),
        smc=SlidingModeController(plant, variant="designed", k=2.0),
        paper_smc=SlidingModeController(plant, variant="paper"),
        eta_over_phi=[0.0, 15.0],
    )
    assert a == b
    assert a["lqr"]["R"] == 1.0 and a["smc_designed"]["k"] == 2.0
    assert len(a["smc_paper"]["sweep"]) == 2
    with pytest.raises(ValueError, match="eta_over_phi must be"):
        linearize_report(plant, eta_over_phi=[-1.0])
    with pytest.raises(ValueError, match="smc must be variant='designed'"):
        linearize_report(plant, smc=SlidingModeController(plant, variant="paper"))
    with pytest.raises(TypeError, match="expected a LQRController"):
        linearize_report(plant, lqr=3)  # type: ignore[arg-type]


def test_classify() -> None:
    assert classify(np.array([-1.0, -2.0 + 1j])) == "stable"
    assert classify(np.array([-1.0, 1e-3])) == "unstable"
    assert classify(np.array([0.999, 1.0]), discrete=True) == "marginal"
    assert classify(np.array([1.01]), discrete=True) == "unstable"


@pytest.mark.parametrize("name", ["cartpole", "acrobot"])
def test_the_printed_report_names_its_rows_and_columns(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hppo.cli.main import main

    assert main(["linearize", f"plant={name}", "region_samples=0",
                 f"hydra.run.dir={tmp_path / 'run'}"]) == 0  # fmt: skip
    lines = capsys.readouterr().out.splitlines()
    names = make_plant(name).state_names
    assert any(f"state order ({', '.join(names)})" in ln for ln in lines)
    # the A | B table: a column per state error and the input
    header = next(ln for ln in lines if ln.strip().startswith(f"e_{names[0]}"))
    assert header.split() == [*(f"e_{n}" for n in names), "u"]
    # the Kalman gain: a column per measured channel (the angles, the cart's position)
    i = next(k for k, ln in enumerate(lines) if "gain M" in ln)
    measured = lines[i - 1].split("measured: ")[1].split(";")[0].split(", ")
    assert lines[i + 1].split() == measured
    assert any("max |eig|" in ln for ln in lines) and not any("max_magnitude" in ln for ln in lines)
