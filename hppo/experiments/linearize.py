"""``hppo linearize``: the python-control checks behind the SMC gains and the switch."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from omegaconf import DictConfig, OmegaConf

from hppo.experiments.builders import ConfigError, build_plant
from hppo.experiments.runs import command_line


def _set_fields(node: Any) -> dict[str, Any]:
    d = OmegaConf.to_container(node, resolve=True)
    assert isinstance(d, dict)
    return {str(k): v for k, v in d.items() if k != "name" and v is not None}


def _fmt(v: Any) -> str:
    a = np.asarray(v, dtype=object)
    return np.array2string(np.asarray(v), precision=4, suppress_small=True) if a.size else "[]"


def run_linearize(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Print and save (``linearize.yaml``, ``linearize.json``) the linear analysis."""
    command = command_line()
    from hppo.controllers.analysis import linearize_report

    plant = build_plant(cfg.plant)
    lqr = _set_fields(cfg.lqr)
    smc = _set_fields(cfg.smc)
    smc.pop("variant", None)  # the report designs the surface; the paper law is analysed too
    try:
        report = linearize_report(
            plant, lqr=lqr, smc=smc, eta_over_phi=tuple(float(v) for v in cfg.eta_over_phi)
        )
    except (TypeError, ValueError) as e:
        raise ConfigError(f"linearize: {e}") from None
    report = {"command": command, **report}
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "linearize.yaml").write_text(yaml.safe_dump(report, sort_keys=False))
    (run_dir / "linearize.json").write_text(json.dumps(report, indent=2) + "\n")
    print(render_text(report))
    print(f"\nsaved: {run_dir / 'linearize.yaml'}")
    return report


def render_text(r: dict[str, Any]) -> str:
    """A readable summary of a :func:`linearize_report` dict."""
    p = r["plant"]
    lines = [
        f"plant {p['plant']} (preset {p['preset']}), dt = {p['dt']} s, |u| <= {p['input_limit']}",
        f"A (upright) =\n{_fmt(r['A'])}",
        f"B = {_fmt(np.asarray(r['B']).ravel())}",
        f"open-loop poles: {_fmt(_cplx(r['open_loop_poles']))}",
        f"controllability rank: {r['controllability_rank']} of {len(r['A'])}",
    ]
    lq = r["lqr"]
    lines += [
        f"LQR K = {_fmt(np.asarray(lq['K']).ravel())}",
        f"LQR closed-loop poles: {_fmt(_cplx(lq['closed_loop_poles']))}",
    ]
    if "discrete" in lq:
        lines.append(f"LQR at dt (ZOH): {_summ(lq['discrete'])}")
    sd = r["smc_designed"]
    lines += [
        f"designed sliding surface c = {_fmt(np.asarray(sd['c']).ravel())}",
        f"sliding (reduced) poles: {_fmt(_cplx(sd['sliding_poles']))}",
    ]
    lines.append(
        f"designed SMC inside the boundary layer: {sd['stability']} "
        f"(max Re = {sd['max_real_part']:+.3f}); at dt: {sd['discrete']['stability']}"
    )
    sp = r["smc_paper"]
    lines.append("paper SMC as printed, inside the boundary layer (linear law):")
    for row in sp.get("sweep", []):
        lines.append(
            "  eta/phi = {:>7g}: max Re(eig) = {:+9.3f}  {:<9} at dt: {}".format(
                row["eta_over_phi"], row["max_real_part"], row["stability"],
                row["discrete"]["stability"],
            )
        )  # fmt: skip
    lines.append(f"verdict: {r['summary'].get('smc_paper_verdict', '')}")
    return "\n".join(lines)


def _cplx(v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a[..., 0] + 1j * a[..., 1] if a.ndim == 2 and a.shape[-1] == 2 else a


def _summ(d: Any) -> str:
    if isinstance(d, dict):
        return ", ".join(f"{k}: {v}" for k, v in d.items() if not isinstance(v, list))
    return str(d)
