"""``hppo linearize``'s console text: a readable summary of the linear analysis."""

from __future__ import annotations

from typing import Any

import numpy as np


def _fmt(v: Any) -> str:
    a = np.asarray(v, dtype=object)
    return np.array2string(np.asarray(v), precision=4, suppress_small=True) if a.size else "[]"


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
    est = r.get("estimator")
    if est:
        lines += [
            f"Kalman filter ({est['measured']} measured: {', '.join(est['measured_channels'])}; "
            f"sensor std {_fmt(est['design_sensor_std'])}, process std {est['process_std']:g}):",
            f"  gain M =\n{_fmt(est['M'])}",
            f"  estimator pole magnitudes: {_fmt(est['estimator_pole_magnitudes'])}",
        ]
        for name, q in est["lqg"].items():
            lines.append(
                f"  LQG with {name}: pole magnitudes {_fmt(q['pole_magnitudes'])}, "
                f"{'stable' if q['stable'] else 'UNSTABLE'}"
                f"{'' if q['separation_holds'] else ' (separation check FAILED)'}"
            )
    reg = r.get("switch_region")
    if reg and "held" in reg:
        lines.append(
            f"hand-over region e'Pe < {reg['c']:g}: {reg['samples']} boundary states "
            f"(angle errors up to {reg['largest_angle_error_deg']:.0f} deg), held by "
            f"{reg['balancer']} over the last {reg['hold_s']:g} s of {reg['duration_s']:g} s:"
        )
        lines += [f"  {k}: {v:.0%}" for k, v in reg["held"].items()]
    elif reg:
        lines.append(f"hand-over region check skipped: {reg['skipped']}")
    return "\n".join(lines)


def _cplx(v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a[..., 0] + 1j * a[..., 1] if a.ndim == 2 and a.shape[-1] == 2 else a


def _summ(d: Any) -> str:
    if isinstance(d, dict):
        return ", ".join(f"{k}: {v}" for k, v in d.items() if not isinstance(v, list))
    return str(d)
