"""What ``hppo compare`` measures: the paper's Tables 1 and 2, their rows and claims.

Data only: which controllers, which rows (metric, scenarios, unit,
definition), and the numbers the paper claims: :data:`PAPER` beside the
tables' cells, :data:`CLAIMS` every quantitative claim for the claims ledger
(:mod:`hppo.reports.claims`), with :data:`CLAIM_CELLS` the cells only the
claims need.  Definitions that depend on what ran (the push, the control
period, the task's bar) are templates filled by :func:`definitions` from the
objects of the run; where ours differs from the paper's, the row says so.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hppo.reports.claim_rule import Claim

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
#: the paper's claims (Tables 1 and 2) beside our cells, by (plant, metric, controller)
PAPER: dict[tuple[str, str, str], str] = {
    ("cartpole", "convergence_episodes", "ppo"): "350",
    ("cartpole", "convergence_episodes", "smc_paper"): "n/a (manual start)",
    ("cartpole", "convergence_episodes", "hybrid"): "200",
    # "after switching to SMC": the settled part
    ("cartpole", "settled_rms_angle_error_deg", "ppo"): "0.8",
    ("cartpole", "settled_rms_angle_error_deg", "smc_paper"): "0.9",
    ("cartpole", "settled_rms_angle_error_deg", "hybrid"): "< 0.5",
    ("cartpole", "hold_recovery_steps", "ppo"): "100 (Gym steps: 2 s)",
    ("cartpole", "hold_recovery_steps", "smc_paper"): "30 (limited)",
    ("cartpole", "hold_recovery_steps", "hybrid"): "20 (full; Gym steps: 0.4 s)",
    ("cartpole", "swingup_time_s", "hybrid"): "1.8",
    ("cartpole", "duration_s", "ppo"): "480 of 500 Gym steps",
    ("cartpole", "duration_s", "hybrid"): "495 of 500 Gym steps",
    # by the paper's definition (max verticality), so beside that row
    ("acrobot", "paper_convergence_episodes", "ppo"): "1200",
    ("acrobot", "paper_convergence_episodes", "smc_paper"): "n/a (no swing-up)",
    ("acrobot", "paper_convergence_episodes", "hybrid"): "800",
    ("acrobot", "verticality_score", "ppo"): "0.90",
    ("acrobot", "verticality_score", "smc_paper"): "0.95 (manual init.)",
    ("acrobot", "verticality_score", "hybrid"): "0.98",
    ("acrobot", "early_verticality", "hybrid"): "> 0.98 within 30 steps",
    ("acrobot", "mean_abs_u", "ppo"): "2.8",
    ("acrobot", "mean_abs_u", "smc_paper"): "2.0 (limited use)",
    ("acrobot", "mean_abs_u", "hybrid"): "1.7",
    ("acrobot", "balanced_mean_abs_u", "hybrid"): "40 % less than PPO",
}
_SETTLED = ("the same from {settle_time} s after the balanced part starts: our reading of the "
            "paper's 'angle error after switching', which it does not define")  # fmt: skip
_RECOVERY = ("after the push ({impulse}): control steps (dt = {dt} s) from the end of the push "
             "until {until} for good")  # fmt: skip
_HOLD_BAND = ("in the hold band (verticality > {hold_verticality} and every angle error "
              "< {hold_angle} deg)")  # fmt: skip
_PHASE_U = ("mean |{u}| over the {phase} part's inputs (swing-up: before the balanced part "
            "starts; balanced: from it on)")  # fmt: skip
_PHASE_TV = ("chattering: total variation of {u} per second over the {phase} part's inputs "
             "(the jump at the switch in neither)")  # fmt: skip


def _phases(u: str, unit: str) -> list[tuple[str, tuple[str, ...], str, str]]:
    """The per-phase effort and chattering rows of a plant whose input is ``u`` [unit]."""
    return [(f"{phase}_{m}", ("none",), un, tpl.format(u=u, phase=name))
            for m, un, tpl in (("mean_abs_u", unit, _PHASE_U),
                               ("tv_u_per_s", f"{unit}/s", _PHASE_TV))
            for phase, name in (("swingup", "swing-up"), ("balanced", "balanced"))]  # fmt: skip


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
         "RMS wrapped angle error over the balanced part (from the switch for switching "
         "controllers, so the catch transient is in it; after the swing-up otherwise; the "
         "whole episode for balance)"),
        ("settled_rms_angle_error_deg", SCENARIOS, "deg", _SETTLED),
        ("episode_rms_angle_error_deg", ("none",), "deg",
         "the same over the whole episode, the swing-up included"),
        ("recovery_steps", ("impulse",), "steps",
         "strict: " + _RECOVERY.replace("{until}", "the angle is within {recovery_tolerance} "
                                        "deg")),
        ("hold_recovery_steps", ("impulse",), "steps",
         _RECOVERY.replace("{until}", _HOLD_BAND) + "; the paper's steps are Gym's CartPole-v1 "
         "steps (0.02 s) and its recovery undefined"),
        ("hold_recovery_time_s", ("impulse",), "s", "hold_recovery_steps x dt"),
        ("swingup_time_s", ("none",), "s",
         "first time the angle error is below {swingup_angle} deg"),
        ("duration_s", ("none",), "s",
         "episode length (the time limit unless the episode ends early); the paper's 480/495 "
         "are Gym balance-task lengths of at most 500 steps"),
        ("mean_abs_u", ("none",), "N", "mean |F| over the episode"),
        *_phases("F", "N"),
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
        ("early_verticality", ("none",), "1",
         "highest verticality within {vertical_steps} control samples (dt = {dt} s: "
         "{vertical_time} s) of the start of the balanced part (the switch for the hybrid: its "
         "own rule, in What ran, not the paper's verticality > 0.9); the paper does not say "
         "how long its steps are"),
        ("steps_to_vertical", ("none",), "steps",
         "control samples from the start of the balanced part until the verticality first "
         "exceeds {vertical_bar} (never: left out, n says how many did)"),
        ("longest_hold_s", ("none",), "s",
         "longest continuous time with verticality > {hold_verticality} and both errors "
         "< {hold_angle} deg"),
        ("mean_abs_u", ("none",), "N m", "mean |tau| over the episode (control effort)"),
        *_phases("tau", "N m"),
    ],
}  # fmt: skip

#: cells the claims need beyond the tables' (scenario name -> task, overrides, what it is);
#: undisturbed, for the controllers whose claims name them
CLAIM_CELLS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "start_10deg": ("balance", ("task.start_spread=0.174533",),
                    "balance task from within ±10 deg (±0.1745 on every state channel)"),
    "from_hanging": ("swingup_balance", (), "swing-up task from hanging"),
}  # fmt: skip
_GYM = "Gym's CartPole-v1 steps of 0.02 s"
_BALANCER_HOLDS = (
    "on the Gym balance task the hybrid starts inside its balancer's region, "
    "which holds from the first episode: the row measures the balancer, not "
    "learning (the (c) rows, on the swing-up, compare the learning)"
)
_BY_EVALUATIONS = (
    "(c): until the deterministic evaluation on fresh starts reaches 0.9 and "
    "stays at the next; the swing-up task; a run that never does: infinite"
)
#: every quantitative claim of the paper (section 4 and Tables 1 and 2), the one list
CLAIMS: tuple[Claim, ...] = (
    Claim("cp-conv-hybrid", "cartpole", "hybrid: stable balance (reward > 475) within 200 "
          "episodes", "convergence_episodes", "hybrid", "<=", 200, "episodes",
          differs=_BALANCER_HOLDS),
    Claim("cp-conv-ppo", "cartpole", "pure PPO: stable balance (reward > 475/500) within 350 "
          "episodes", "convergence_episodes", "ppo", "<=", 350, "episodes"),
    Claim("cp-conv-slower", "cartpole", "PPO's 350 episodes are 75 % slower than the hybrid's "
          "200", "convergence_episodes", "ppo", "~", 1.75, "x", versus="hybrid",
          differs=_BALANCER_HOLDS),
    Claim("cp-slower-eval", "cartpole", "standalone PPO learns slower than the hybrid (75 % "
          "slower), by the evaluations", "eval_convergence_steps", "ppo", ">", 1.0, "x",
          versus="hybrid", statistic="median", note=_BY_EVALUATIONS),
    Claim("cp-length-hybrid", "cartpole", "average episode length: hybrid 495",
          "duration_s", "hybrid", "~", 495, "Gym steps", tolerance=0.01,
          differs="the paper's length is the Gym balance task's (500 steps, ends at 12 deg); "
          "compare evaluates the learners on swingup_balance, which ends early only at the "
          "track limit"),
    Claim("cp-length-ppo", "cartpole", "average episode length: standalone PPO 480",
          "duration_s", "ppo", "~", 480, "Gym steps", tolerance=0.01,
          differs="the paper's length is the Gym balance task's (500 steps, ends at 12 deg); "
          "compare evaluates the learners on swingup_balance, which ends early only at the "
          "track limit"),
    Claim("cp-recovery-hybrid", "cartpole", "the hybrid recovers within 20 steps (Table 1: "
          "20 steps, full)", "hold_recovery_time_s", "hybrid", "<=", 0.4, "s",
          scenario="impulse", note=f"20 {_GYM}", statistic="median"),
    Claim("cp-recovery-ppo", "cartpole", "standalone PPO: disturbance recovery 100 steps "
          "(Table 1)", "hold_recovery_time_s", "ppo", "~", 2.0, "s", scenario="impulse",
          note=f"100 {_GYM}", statistic="median"),
    Claim("cp-angle-ppo", "cartpole", "angle error 0.8 deg (Table 1, PPO)",
          "settled_rms_angle_error_deg", "ppo", "~", 0.8, "deg"),
    Claim("cp-angle-smc", "cartpole", "angle error 0.9 deg (Table 1, SMC)",
          "settled_rms_angle_error_deg", "smc_paper", "~", 0.9, "deg"),
    Claim("cp-angle-hybrid", "cartpole", "angle error smaller than 0.5 deg after switching "
          "to SMC", "settled_rms_angle_error_deg", "hybrid", "<", 0.5, "deg"),
    Claim("cp-angle-vs-smc", "cartpole", "the hybrid reduces the angle error by 58 % "
          "compared to standalone SMC", "settled_rms_angle_error_deg", "hybrid", "~", 0.42,
          "x", versus="smc_paper"),
    Claim("cp-swingup", "cartpole", "the hybrid swings up within 1.8 s from any initial "
          "state", "swingup_time_s", "hybrid", "<=", 1.8, "s", statistic="median"),
    Claim("cp-push-0.8s", "cartpole", "recovered from the 5 N push at t = 5 s within 0.8 s",
          "hold_recovery_time_s", "hybrid", "<=", 0.8, "s", scenario="impulse",
          statistic="median"),
    Claim("cp-push-1.8s", "cartpole", "recovers from external forces within 1.8 s",
          "hold_recovery_time_s", "hybrid", "<=", 1.8, "s", scenario="impulse",
          statistic="median"),
    Claim("cp-push-angle", "cartpole", "maintaining an angle error smaller than 0.8 deg "
          "(under the push)", "settled_rms_angle_error_deg", "hybrid", "<", 0.8, "deg",
          scenario="impulse"),
    Claim("cp-noise", "cartpole", "under sensor noise the average angle deviation remained "
          "smaller than 0.8 deg", "settled_rms_angle_error_deg", "hybrid", "<", 0.8, "deg",
          scenario="sensor_noise"),
    Claim("ac-milestone", "acrobot", "key milestone: a verticality score bigger than 0.9 "
          "after 300 episodes", "paper_convergence_episodes", "hybrid", "<=", 300,
          "episodes"),
    Claim("ac-conv-hybrid", "acrobot", "the hybrid approach (800 episodes)",
          "paper_convergence_episodes", "hybrid", "~", 800, "episodes"),
    Claim("ac-conv-ppo", "acrobot", "pure PPO achieves a verticality score > 0.9 after 1200 "
          "episodes", "paper_convergence_episodes", "ppo", "~", 1200, "episodes"),
    Claim("ac-conv-slower", "acrobot", "PPO's 1200 episodes are 50 % slower than the "
          "hybrid's 800", "paper_convergence_episodes", "ppo", "~", 1.5, "x",
          versus="hybrid"),
    Claim("ac-conv-hybrid-eval", "acrobot", "the hybrid approach (800 episodes), by the "
          "evaluations", "eval_convergence_episodes", "hybrid", "<=", 800, "episodes",
          statistic="median", note=_BY_EVALUATIONS),
    Claim("ac-slower-eval", "acrobot", "standalone PPO learns slower than the hybrid (50 % "
          "slower), by the evaluations", "eval_convergence_episodes", "ppo", ">", 1.0, "x",
          versus="hybrid", statistic="median", note=_BY_EVALUATIONS),
    Claim("ac-vertical-30", "acrobot", "a verticality bigger than 0.98 within 30 steps of "
          "the mode switch", "early_verticality", "hybrid", ">", 0.98, ""),
    Claim("ac-vert-hybrid", "acrobot", "verticality score 0.98 (Table 2, hybrid)",
          "verticality_score", "hybrid", "~", 0.98, "", tolerance=0.02),
    Claim("ac-vert-ppo", "acrobot", "verticality score 0.90 (Table 2, PPO)",
          "verticality_score", "ppo", "~", 0.90, "", tolerance=0.02),
    Claim("ac-effort-hybrid", "acrobot", "control effort of the hybrid 1.7 N m",
          "mean_abs_u", "hybrid", "~", 1.7, "N m"),
    Claim("ac-effort-ppo", "acrobot", "control effort of standalone PPO averages 2.8 N m",
          "mean_abs_u", "ppo", "~", 2.8, "N m"),
    Claim("ac-effort-less", "acrobot", "control effort reduced by 40 % compared to "
          "standalone PPO during the stabilization phase", "balanced_mean_abs_u", "hybrid",
          "~", 0.6, "x", versus="ppo"),
    Claim("ac-smc-near", "acrobot", "SMC achieves verticality bigger than 0.95 but requires "
          "the system to be initialized within 10 deg of vertical", "verticality_score",
          "smc_paper", ">", 0.95, "", scenario="start_10deg"),
    Claim("ac-smc-hanging", "acrobot", "SMC cannot swing up from hanging: a success rate of "
          "10 % from the downward position", "success", "smc_paper", "~", 0.10, "",
          scenario="from_hanging"),
)  # fmt: skip


def definitions(plant: str, facts: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """``(metric, unit, definition)`` of each row, the templates filled from ``facts``."""
    return [(m, u, d.format(**facts)) for m, _, u, d in ROWS[plant]]
