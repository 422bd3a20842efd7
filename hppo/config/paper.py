"""What ``hppo compare`` measures: the paper's Tables 1 and 2, their rows and claims.

Data only: which controllers, which rows (metric, scenarios, unit,
definition), and the numbers the paper claims.  Definitions that depend on
what ran (the push, the control period, the task's bar) are templates
filled by :func:`definitions` from the objects of the run.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

CONTROLLERS = ("ppo", "smc_paper", "smc", "hybrid", "lqr", "energy")
#: controllers whose paper claim is printed beside our cell
CLAIMED = ("ppo", "smc_paper", "hybrid")
LABELS = {
    "ppo": "PPO",
    "smc_paper": "SMC (as printed)",
    "smc": "SMC (designed)",
    "hybrid": "Hybrid PPO-SMC",
    "lqr": "LQR",
    "energy": "Energy + SMC",
}
TABLE_NUMBER = {"cartpole": 1, "acrobot": 2}
SCENARIOS = ("none", "impulse", "sensor_noise", "random_init", "param_mismatch")
#: the paper's claims (Tables 1 and 2), by (plant, metric, controller)
PAPER: dict[tuple[str, str, str], str] = {
    ("cartpole", "convergence_episodes", "ppo"): "350",
    ("cartpole", "convergence_episodes", "smc_paper"): "n/a (manual start)",
    ("cartpole", "convergence_episodes", "hybrid"): "200",
    ("cartpole", "rms_angle_error_deg", "ppo"): "0.8",
    ("cartpole", "rms_angle_error_deg", "smc_paper"): "0.9",
    ("cartpole", "rms_angle_error_deg", "hybrid"): "< 0.5",
    ("cartpole", "recovery_steps", "ppo"): "100",
    ("cartpole", "recovery_steps", "smc_paper"): "30 (limited)",
    ("cartpole", "recovery_steps", "hybrid"): "20 (full)",
    ("cartpole", "swingup_time_s", "hybrid"): "1.8",
    # by the paper's definition (max verticality), so beside that row
    ("acrobot", "paper_convergence_episodes", "ppo"): "1200",
    ("acrobot", "paper_convergence_episodes", "smc_paper"): "n/a (no swing-up)",
    ("acrobot", "paper_convergence_episodes", "hybrid"): "800",
    ("acrobot", "verticality_score", "ppo"): "0.90",
    ("acrobot", "verticality_score", "smc_paper"): "0.95 (manual init.)",
    ("acrobot", "verticality_score", "hybrid"): "0.98",
    ("acrobot", "mean_abs_u", "ppo"): "2.8",
    ("acrobot", "mean_abs_u", "smc_paper"): "2.0 (limited use)",
    ("acrobot", "mean_abs_u", "hybrid"): "1.7",
}
#: rows of each table: (metric, scenarios it is reported for, unit, definition template)
ROWS: dict[str, list[tuple[str, tuple[str, ...], str, str]]] = {
    "cartpole": [
        ("convergence_episodes", ("-",), "episodes", "{convergence}"),
        ("paper_convergence_episodes", ("-",), "episodes", "{paper_convergence}"),
        ("eval_convergence_steps", ("-",), "steps", "{eval_convergence}"),
        ("eval_convergence_episodes", ("-",), "episodes",
         "the training episodes finished by then (the same rule, (c))"),
        ("success", SCENARIOS, "%", "{success}"),
        ("rms_angle_error_deg", SCENARIOS, "deg",
         "RMS wrapped angle error over the balanced part (after the switch for switching "
         "controllers, after the swing-up otherwise, the whole episode for balance)"),
        ("recovery_steps", ("impulse",), "steps",
         "after the push ({impulse}): control steps (dt = {dt} s) from the end of the push "
         "until the angle is within {recovery_tolerance} deg for good"),
        ("swingup_time_s", ("none",), "s",
         "first time the angle error is below {swingup_angle} deg"),
        ("mean_abs_u", ("none",), "N", "mean |F| over the episode"),
    ],
    "acrobot": [
        ("convergence_episodes", ("-",), "episodes", "{convergence}"),
        ("paper_convergence_episodes", ("-",), "episodes", "{paper_convergence}"),
        ("eval_convergence_steps", ("-",), "steps", "{eval_convergence}"),
        ("eval_convergence_episodes", ("-",), "episodes",
         "the training episodes finished by then (the same rule, (c))"),
        ("success", SCENARIOS, "%", "{success}"),
        ("verticality_score", SCENARIOS, "1",
         "mean verticality (-cos th1 - cos(th1 + th2))/2 over the balanced part"),
        ("longest_hold_s", ("none",), "s",
         "longest continuous time with verticality > {hold_verticality} and both errors "
         "< {hold_angle} deg"),
        ("mean_abs_u", ("none",), "N m", "mean |tau| over the episode (control effort)"),
    ],
}  # fmt: skip


def definitions(plant: str, facts: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """``(metric, unit, definition)`` of each row, the templates filled from ``facts``."""
    return [(m, u, d.format(**facts)) for m, _, u, d in ROWS[plant]]
