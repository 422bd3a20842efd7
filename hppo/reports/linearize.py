"""``hppo linearize``'s console text: a readable summary of the linear analysis."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def _fmt(v: Any) -> str:
    a = np.asarray(v, dtype=object)
    return np.array2string(np.asarray(v), precision=4, suppress_small=True) if a.size else "[]"


def _table(m: Any, rows: Sequence[str], cols: Sequence[str], indent: str = "  ") -> str:
    """A matrix with its rows and columns named, aligned."""
    a = np.atleast_2d(np.asarray(m, dtype=float))
    cells = [[f"{v:.4g}" for v in row] for row in a]
    w = max(len(c) for c in [*cols, *(x for row in cells for x in row)]) + 2
    left = max(len(r) for r in rows) + 1
    out = [indent + " " * left + "".join(c.rjust(w) for c in cols)]
    out += [indent + name.ljust(left) + "".join(c.rjust(w) for c in row)
            for name, row in zip(rows, cells)]  # fmt: skip
    return "\n".join(out)


def _stable(d: dict[str, Any]) -> str:
    """``stable, max |eig| = 0.9888`` of a discrete closed loop."""
    return f"{d['stability']}, max |eig| = {d['max_magnitude']:.4g}"


def render_text(r: dict[str, Any]) -> str:
    """A readable summary of a :func:`linearize_report` dict."""
    p = r["plant"]
    names = list(r.get("state_names") or [f"x{i}" for i in range(len(r["A"]))])
    errors = [f"e_{n}" for n in names]
    lines = [
        f"plant {p['plant']} (preset {p['preset']}), dt = {p['dt']} s, |u| <= {p['input_limit']}",
        f"linearised about upright: e = x - x_upright, state order ({', '.join(names)}), "
        f"input u = {r.get('input', 'u')}",
        "de/dt = A e + B u:",
        _table(
            np.hstack([np.asarray(r["A"]), np.asarray(r["B"]).reshape(-1, 1)]),
            [f"d{e}/dt" for e in errors],
            [*errors, "u"],
        ),
        f"open-loop poles: {_fmt(_cplx(r['open_loop_poles']))}",
        f"controllability rank: {r['controllability_rank']} of {len(r['A'])}",
    ]
    lq = r["lqr"]
    lines += [
        "LQR u = -K e:",
        _table(np.asarray(lq["K"]).reshape(1, -1), ["K"], errors),
        f"LQR closed-loop poles: {_fmt(_cplx(lq['closed_loop_poles']))}",
    ]
    if "discrete" in lq:
        d = lq["discrete"]
        lines.append(f"LQR at dt = {d['dt']:g} s (zero-order hold): {_stable(d)}")
    sd = r["smc_designed"]
    lines += [
        "designed sliding surface s = c e:",
        _table(np.asarray(sd["c"]).reshape(1, -1), ["c"], errors),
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
        observer = ""
        rows = list(names)
        if est.get("disturbance_std"):  # the forces' rows of the gain
            where = "both joints" if est["disturbance_joints"] == "all" else "the passive joint"
            observer = f", disturbance observer {est['disturbance_std']:g} N m/s on {where}"
            rows += ["force_1", "force_2"]
        lines += [
            f"Kalman filter ({est['measured']} measured: {', '.join(est['measured_channels'])}; "
            f"sensor std {_fmt(est['design_sensor_std'])}, process std "
            f"{est['process_std']:g}{observer}):",
            "  gain M (state estimate += M x innovation of each measured channel):",
            _table(est["M"], rows, list(est["measured_channels"]), indent="    "),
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
