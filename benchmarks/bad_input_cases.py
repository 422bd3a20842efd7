"""The corpus of ``bad_inputs.py``: bad or unusual inputs, each with its expected outcome.

A case is a command line (``hppo <command> ...``, run in a scratch folder) or, for
:mod:`hppo.deploy`, a changed ``controller.json`` and a measurement, with what it must
give: ``error`` (exit 2 and one line ``hppo <command>: error: ...``), ``ok`` (exit 0),
``either`` (one of the two: an input that is unusual but may be meant), or ``signal``
(interrupted: exit 128 + the signal's number, one line, the run resumable).  The
categories follow issue 25: data loss, resume, deploy runtime, silent or raw, newcomer,
CLI typos, bad sweep values, wrong types, numbers (NaN, inf, negative and huge values of
every numeric key of every command), unknown groups and options, bad paths, models
that do not fit, signals.

``{tmp}``, ``{run}`` (a tiny trained cart-pole balance model), ``{sweep}`` (a two-job
evaluate sweep) and ``{export}`` (an exported cart-pole LQR) in a command line are the
scratch folder and the fixtures the ``fixture`` cases make (they run first).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Case:
    """One input and the outcome it must have."""

    name: str
    category: str
    argv: tuple[str, ...] = ()  #: ``hppo`` arguments ({tmp}, {run}, ... filled in)
    expect: str = "error"  #: error | ok | either | signal
    guard: tuple[str, ...] = ()  #: folders ({run}, ...) whose files must not change
    deploy: dict[str, Any] | None = None  #: a hppo.deploy case: changes and measurement
    signal: str = ""  #: send this signal (SIGINT, SIGTERM) ``after`` seconds
    after: float = 0.0
    expect_text: str = ""  #: the one line (or stdout for ok) must contain this
    fixture: str = ""  #: this case makes the fixture of that name
    error_rc: int = 2  #: the exit status of its error (``hppo report``: 1, nothing read)
    tiny: bool = False  #: part of the smoke run (``--tiny``)
    notes: tuple[str, ...] = field(default=())


#: cheap valid bases: a case adds its one bad override
EVALUATE = ("plant=cartpole", "controller=lqr", "task=balance", "episodes=1", "plots=false",
            "progress=false")  # fmt: skip
TRAIN = ("plant=cartpole", "task=balance", "disturbance=none", "controller=ppo", "ppo=balance",
         "total_steps=256", "eval_every=0", "eval_episodes=0", "experiment.n_envs=2",
         "progress=false", "checkpoint_every=0")  # fmt: skip
ROBUSTNESS = ("controller=energy", "protocol.levels=2", "protocol.repeats=1",
              "protocol.perturbation_runs=2", "protocol.categories=[delay]", "progress=false",
              "plots=false")  # fmt: skip
COMPARE = ("plant=cartpole", "seeds=1", "episodes=1", "workers=1", "scenarios=[none]",
           "gif=false", "noise_episodes=0")  # fmt: skip
LINEARIZE = ("region_samples=4",)
EXPORT = ("controller=lqr",)
TUNE = ("hparams_search=smc_gains", "hparams_search.n_trials=1")

#: numbers no numeric key takes; per key, those it does take are left out
NUMBERS = ("nan", "inf", "-1", "1e308")
# fmt: off
#: (command, base, key, values that are fine, values that are a matter of taste)
NUMERIC: tuple[tuple[str, tuple[str, ...], str, tuple[str, ...], tuple[str, ...]], ...] = (
    *[("evaluate", EVALUATE, k, ok, either) for k, ok, either in (
        ("plant.dt", (), ()), ("plant.input_limit", (), ()), ("plant.track_limit", (), ()),
        ("plant.cart_mass", (), ()), ("plant.pole_mass", (), ()),
        ("plant.pole_length", (), ()), ("plant.pole_inertia", (), ()),
        ("plant.gravity", (), ()), ("plant.cart_friction", (), ()),
        ("plant.pole_friction", (), ()), ("plant.substeps", (), ()),
        ("task.duration", (), ()), ("task.hold_window", (), ()),
        ("task.success_angle", (), ()), ("task.angle_limit", (), ()),
        ("task.start_spread", (), ()), ("estimator.process_std", (), ()),
        ("episodes", (), ()), ("experiment.trajectories", (), ()), ("seed", (), ()),
    )],
    *[("train", TRAIN, k, ok, either) for k, ok, either in (
        ("total_steps", (), ()), ("checkpoint_every", (), ()), ("eval_every", (), ()),
        ("eval_episodes", (), ()), ("max_seconds", (), ("inf", "1e308")),
        ("stop_at", (), ()), ("stop_confirm", (), ()), ("plateau_evals", (), ()),
        ("plateau_delta", (), ("1e308",)), ("shaping_bonus", (), ()), ("shaping_lookahead", (), ()),
        ("eval_seed", (), ()), ("action_repeat", (), ()), ("experiment.n_envs", (), ()),
        ("ppo.learning_rate", (), ()), ("ppo.gamma", (), ()), ("ppo.gae_lambda", (), ()),
        ("ppo.clip_range", (), ()), ("ppo.ent_coef", (), ()), ("ppo.vf_coef", (), ()),
        ("ppo.max_grad_norm", (), ("1e308",)), ("ppo.target_kl", (), ("1e308",)),
        ("ppo.n_epochs", (), ()),
        ("ppo.batch_size", (), ()), ("ppo.rollout_batch", (), ()), ("ppo.clip_obs", (), ("1e308",)),
    )],
    *[("linearize", LINEARIZE, k, ok, either) for k, ok, either in (
        ("region_samples", (), ()), ("smc.eta", (), ()), ("smc.phi", (), ()),
        ("smc.k", (), ()), ("switch.threshold", (), ()),
    )],
    *[("robustness", ROBUSTNESS, k, ok, either) for k, ok, either in (
        ("protocol.levels", (), ()), ("protocol.repeats", (), ()),
        ("protocol.perturbation_runs", (), ()), ("protocol.duration", (), ()),
        ("protocol.tolerance", (), ()), ("protocol.delay", (), ()),
        ("plant.link_mass_1", (), ()), ("plant.dt", (), ()),
    )],
    *[("compare", COMPARE, k, ok, either) for k, ok, either in (
        ("seeds", (), ()), ("episodes", (), ()), ("workers", (), ()),
        ("noise_episodes", (), ()), ("gif_seconds", (), ()),
        ("compare.cartpole.main.total_steps", (), ()),
    )],
    *[("export", EXPORT, k, ok, either) for k, ok, either in (
        ("plant.link_mass_1", (), ()), ("plant.link_length_1", (), ()),
        ("plant.input_limit", (), ()), ("plant.gear_ratio", (), ()),
    )],
    *[("tune", TUNE, k, ok, either) for k, ok, either in (
        ("hparams_search.n_trials", (), ()), ("hparams_search.params.controller.k.low", (), ()),
    )],
)


# fmt: on


def _numeric() -> list[Case]:
    out = []
    for cmd, base, key, fine, taste in NUMERIC:
        for v in NUMBERS:
            if v in fine:
                continue
            expect = "either" if v in taste else "error"
            out.append(Case(f"{cmd}:{key}={v}", "numbers", (cmd, *base, f"{key}={v}"), expect))
    return out


def _c(name: str, category: str, line: str, expect: str = "error", **kw: Any) -> Case:
    return Case(name, category, tuple(line.split()), expect, **kw)


E, T = " ".join(EVALUATE), " ".join(TRAIN)
# fmt: off
CASES: list[Case] = [
    # the fixtures (valid runs that later cases read)
    _c("fixture:train", "fixture", f"train {T} hydra.run.dir={{tmp}}/run", "ok", fixture="run"),
    _c("fixture:sweep", "fixture", f"evaluate -m {E} seed=0,1 hydra.sweep.dir={{tmp}}/sweep",
       "ok", fixture="sweep"),
    _c("fixture:export", "fixture", "export controller=lqr plant=cartpole "
       "hydra.run.dir={tmp}/export", "ok", fixture="export"),
    _c("fixture:report", "fixture", "report {sweep}", "ok"),
    # data loss
    _c("data:train_into_run", "data loss", f"train {T} hydra.run.dir={{run}}", guard=("{run}",),
       expect_text="holds"),
    _c("data:evaluate_into_run", "data loss", f"evaluate {E} hydra.run.dir={{run}}",
       guard=("{run}",)),
    _c("data:report_out_run", "data loss", "report {sweep} --out {run}", guard=("{run}",)),
    _c("data:report_out_export", "data loss", "report {sweep} --out {export}",
       guard=("{export}",)),
    _c("data:sweep_into_run", "data loss", f"evaluate -m {E} seed=0,1 hydra.sweep.dir={{run}}",
       guard=("{run}",)),
    _c("data:export_into_run", "data loss", "export controller=lqr hydra.run.dir={run}",
       guard=("{run}",)),
    # resume
    _c("resume:missing", "resume", "train resume={tmp}/nope"),
    _c("resume:not_a_run", "resume", "train resume={sweep}"),
    _c("resume:export_folder", "resume", "train resume={export}"),
    _c("resume:changed_plant", "resume", "train resume={run} plant.pole_mass=2", guard=("{run}",)),
    _c("resume:changed_seed", "resume", "train resume={run} seed=3", guard=("{run}",)),
    _c("resume:finished", "resume", "train resume={run}", "either"),
    # silent or raw (the list)
    _c("silent:total_steps_-1", "silent", f"train {T} total_steps=-1"),
    _c("silent:velocity_limit_nan", "silent", "train plant.velocity_limit=[nan,1]"),
    _c("silent:velocity_limit_short", "silent", "train plant.velocity_limit=[1]"),
    _c("silent:checkpoint_every_-1", "silent", f"train {T} checkpoint_every=-1"),
    _c("silent:eval_every_-5", "silent", f"train {T} eval_every=-5"),
    _c("silent:plus_foo", "silent", f"evaluate {E} +foo=1"),
    _c("silent:plus_plant_foo", "silent", f"evaluate {E} +plant.foo=1"),
    _c("silent:long_dir", "silent", f"evaluate {E} hydra.run.dir={{tmp}}/{'x' * 300}"),
    _c("silent:dir_under_file", "silent", f"evaluate {E} hydra.run.dir={{run}}/policy.pt/x"),
    _c("silent:dir_in_proc", "silent", f"evaluate {E} hydra.run.dir=/proc/hppo_x"),
    _c("silent:eval_scenarios_unknown", "silent", f"train {T} eval_scenarios=[nope]"),
    _c("silent:eval_scenarios_empty", "silent", f"train {T} eval_scenarios=[] eval_every=10",
       "either"),
    _c("silent:stop_metric_unknown", "silent", f"train {T} stop_metric=eval/nope"),
    _c("silent:objective_metric_unknown", "silent", f"evaluate {E} objective.metric=nope"),
    # a newcomer's commands (the README's, and their slips)
    _c("newcomer:readme_impulse", "newcomer",
       "evaluate plant=cartpole controller=smc disturbance=impulse episodes=1 plots=false "
       "progress=false", "either"),
    _c("newcomer:lqr_from_hanging", "newcomer", "evaluate controller=lqr episodes=1", "either"),
    _c("newcomer:robustness_lqr", "newcomer", "robustness controller=lqr", "either",
       notes=("a balance-only controller on the swing-up protocol",)),
    _c("newcomer:hybrid_no_model", "newcomer", "evaluate controller=hybrid episodes=1"),
    _c("newcomer:ppo_no_model", "newcomer", "evaluate controller=ppo episodes=1"),
    _c("newcomer:export_ppo_no_model", "newcomer", "export controller=ppo"),
    _c("newcomer:help_train", "newcomer", "train --help", "ok", expect_text="hppo train"),
    _c("newcomer:help_top", "newcomer", "--help", "ok", expect_text="commands:"),
    _c("newcomer:no_args_report", "newcomer", "report"),
    # CLI typos
    _c("typo:command", "typo", "tran", expect_text="did you mean 'train'", tiny=True),
    _c("typo:command_case", "typo", "Train", expect_text="did you mean 'train'"),
    _c("typo:dashed_setting", "typo", "train --plant acrobot", expect_text="plant=acrobot",
       tiny=True),
    _c("typo:dashed_eq", "typo", "evaluate --episodes=3", expect_text="episodes=3"),
    _c("typo:option", "typo", "evaluate plant=acrobt", expect_text="acrobot"),
    _c("typo:option_case", "typo", "evaluate plant=Cartpole"),
    _c("typo:key", "typo", "evaluate plant.cart_mas=1", expect_text="cart_mass"),
    _c("typo:group_key", "typo", "evaluate plantt=cartpole"),
    _c("typo:sweep_without_m", "typo", "evaluate seed=0,1", expect_text="-m"),
    _c("typo:unbalanced", "typo", "evaluate plant.velocity_limit=[1,2"),
    _c("typo:empty_key", "typo", "evaluate =1"),
    _c("typo:double_dot", "typo", "evaluate plant..pole_mass=1"),
    _c("typo:delete_group", "typo", "evaluate ~plant"),
    _c("typo:interpolation", "typo", "evaluate episodes=${nope}"),
    _c("typo:report_flag", "typo", "report {sweep} --windw 3"),
    # bad sweep values
    _c("sweep:bad_option", "sweep", "evaluate -m controller=lqr,smcc", expect_text="smcc",
       tiny=True),
    _c("sweep:bad_type", "sweep", f"evaluate -m {E} seed=0,abc"),
    _c("sweep:bad_key", "sweep", "evaluate -m plant.nope=1,2"),
    _c("sweep:bad_value", "sweep", f"evaluate -m {E} plant.pole_mass=1,-1"),
    _c("sweep:bad_plant", "sweep", "train -m plant=cartpole,pendulum"),
    _c("sweep:range_bad", "sweep", f"evaluate -m {E} seed=range(0,-3)"),
    # wrong types
    _c("type:episodes_abc", "type", "evaluate episodes=abc", expect_text="whole number"),
    _c("type:episodes_float", "type", "evaluate episodes=1.5"),
    _c("type:total_steps_list", "type", "train total_steps=[1]"),
    _c("type:progress_maybe", "type", "evaluate progress=maybe"),
    _c("type:plots_2", "type", "evaluate plots=2"),
    _c("type:eval_scenarios_5", "type", f"train {T} eval_scenarios=5"),
    _c("type:noise_scales_str", "type", f"compare {' '.join(COMPARE)} noise_scales=abc"),
    _c("type:plant_dict", "type", "evaluate plant={a:1}"),
    _c("type:R_str", "type", f"evaluate {E} controller.R=abc"),
    _c("type:seed_huge", "type", "evaluate seed=99999999999999999999999"),
    _c("type:eta_over_phi_nan", "type", "linearize eta_over_phi=[nan]"),
    _c("type:noise_scales_nan", "type", f"compare {' '.join(COMPARE)} noise_scales=[nan]"),
    _c("type:velocity_limit_neg", "type", "export plant.velocity_limit=[-1,-1]"),
    _c("type:Q_wrong_shape", "type", f"evaluate {E} controller.Q=[1,2]"),
    _c("type:Q_nan", "type", f"evaluate {E} controller.Q=[nan,1,1,1]"),
    # unknown groups and options
    *[_c(f"unknown:{g}", "unknown", f"{cmd} {g}=nope", tiny=(g == "plant"))
      for cmd, g in (("evaluate", "plant"), ("evaluate", "task"), ("evaluate", "controller"),
                     ("evaluate", "disturbance"), ("evaluate", "estimator"),
                     ("evaluate", "experiment"), ("train", "ppo"), ("evaluate", "logger"),
                     ("tune", "hparams_search"), ("robustness", "protocol"))],
    _c("unknown:launcher", "unknown", "evaluate -m hydra/launcher=nope seed=0,1"),
    _c("unknown:switch_kind", "unknown", "evaluate controller.switch.kind=nope"),
    _c("unknown:variant", "unknown", "evaluate controller.balancer.variant=nope"),
    _c("unknown:integrator", "unknown", "evaluate plant.integrator=nope"),
    _c("unknown:preset", "unknown", "evaluate plant.preset=nope"),
    _c("unknown:export_format", "unknown", "export format=nope"),
    _c("unknown:measured", "unknown", "evaluate estimator.measured=nope"),
    _c("unknown:ppo_device", "unknown", f"train {T} ppo.device=nope"),
    _c("unknown:activation", "unknown", f"train {T} ppo.activation=nope"),
    _c("unknown:compare_controller", "unknown", f"compare {' '.join(COMPARE)} controllers=[nope]"),
    _c("unknown:scenario", "unknown", f"compare {' '.join(COMPARE)} scenarios=[nope]"),
    _c("unknown:protocol_category", "unknown", f"robustness {' '.join(ROBUSTNESS)} "
       "protocol.categories=[nope]"),
    # bad paths
    _c("path:model_missing", "path", f"evaluate {E} controller=ppo model={{tmp}}/nope"),
    _c("path:model_not_model", "path", f"evaluate {E} controller=ppo model={{sweep}}"),
    _c("path:model_etc_passwd", "path", f"evaluate {E} controller=ppo model=/etc/passwd"),
    _c("path:export_model_missing", "path", "export controller=ppo model={tmp}/nope"),
    _c("path:report_missing", "path", "report {tmp}/nope", tiny=True),
    _c("path:report_file", "path", "report {run}/policy.pt"),
    _c("path:report_not_sweep", "path", "report {export}", error_rc=1),
    _c("path:report_out_file", "path", "report {sweep} --out {run}/policy.pt", guard=("{run}",)),
    _c("path:report_out_proc", "path", "report {sweep} --out /proc/hppo_x"),
    _c("path:config_dir_missing", "path", "evaluate --config-dir {tmp}/nope"),
    _c("path:model_cache_file", "path", f"compare {' '.join(COMPARE)} "
       "model_cache={run}/policy.pt", guard=("{run}",)),
    # models that do not fit
    _c("fit:acrobot_plant", "fit", "evaluate plant=acrobot controller=ppo task=balance "
       "model={run} episodes=1 plots=false progress=false"),
    _c("fit:swingup_task", "fit", "evaluate plant=cartpole controller=ppo task=swingup_balance "
       "model={run} episodes=1 plots=false progress=false"),
    _c("fit:preset", "fit", "evaluate plant=cartpole plant.preset=gymnasium controller=ppo "
       "task=balance model={run} episodes=1 plots=false progress=false"),
    _c("fit:hybrid_from_ppo", "fit", "evaluate plant=cartpole controller=hybrid task=balance "
       "model={run} episodes=1 plots=false progress=false"),
    _c("fit:estimator", "fit", "evaluate plant=cartpole controller=ppo task=balance "
       "estimator=kalman model={run} episodes=1 plots=false progress=false", "either"),
    _c("fit:as_trained", "fit", "evaluate plant=cartpole controller=ppo task=balance "
       "disturbance=none model={run} episodes=1 plots=false progress=false trust_model=true",
       "either"),
    _c("fit:robustness_cartpole_model", "fit", "robustness controller=ppo model={run}"),
    _c("fit:export_acrobot", "fit", "export plant=acrobot controller=ppo model={run}"),
    # signals (a training stopped by a signal: a one-line note, exit 128 + n, resumable)
    Case("signal:train_sigint", "signal", ("train", *TRAIN[:-1], "total_steps=10000000",
         "max_seconds=240", "checkpoint_every=0", "hydra.run.dir={tmp}/sigint"), "signal",
         signal="SIGINT", after=30.0),
    Case("signal:train_sigterm", "signal", ("train", *TRAIN[:-1], "total_steps=10000000",
         "max_seconds=240", "checkpoint_every=0", "hydra.run.dir={tmp}/sigterm"), "signal",
         signal="SIGTERM", after=30.0),
    _c("signal:resume_changed", "signal", "train resume={tmp}/sigint total_steps=5",
       guard=("{tmp}/sigint",)),
]

#: the fields a deploy case changes (JSON values; NaN, inf written as Python's json writes them)
_DEPLOY_FIELDS: tuple[tuple[str, tuple[Any, ...]], ...] = (
    ("plant.dt", (0, -1, float("nan"), 1e308)),
    ("plant.input_limit", (0, float("nan"), 1e308, -20)),
    ("action_repeat", (0, -3, 1.5)),
    ("plant.params.pole_mass", (-1, float("nan"), float("inf"))),
    ("plant.substeps", (0,)),
    ("plant.track_limit", (float("nan"),)),
    ("estimator.process_std", (float("nan"),)),
    ("balancer.K", ([1, 2], [float("nan"), 0, 0, 0], "abc")),
    ("balancer.kind", ("nope",)),
    ("estimator.kind", ("nope",)),
    ("format", ("nope",)),
    ("format_version", (99,)),
    ("plant.name", ("pendulum",)),
    ("plant", (None, [])),
)
_GOOD = [0.0, 0.0, 3.14, 0.0]
CASES += [
    Case(f"deploy:{f}={v!r}", "deploy", deploy={"set": {f: v}, "y": _GOOD})
    for f, vals in _DEPLOY_FIELDS for v in vals
] + [
    Case("deploy:whole_list", "deploy", deploy={"whole": "[]", "y": _GOOD}),
    Case("deploy:whole_empty", "deploy", deploy={"whole": "", "y": _GOOD}),
    Case("deploy:whole_null", "deploy", deploy={"whole": "null", "y": _GOOD}),
    Case("deploy:policy_etc_passwd", "deploy",
         deploy={"set": {"policy": {"file": "/etc/passwd", "obs_dim": 5}}, "y": _GOOD}),
    Case("deploy:policy_dotdot", "deploy",
         deploy={"set": {"policy": {"file": "../x.onnx", "obs_dim": 5}}, "y": _GOOD}),
    Case("deploy:good", "deploy", expect="ok", deploy={"set": {}, "y": _GOOD}),
    Case("deploy:y_nan", "deploy", deploy={"set": {}, "y": [0.0, float("nan"), 3.14, 0.0]}),
    Case("deploy:y_inf", "deploy", deploy={"set": {}, "y": [float("inf"), 0.0, 3.14, 0.0]}),
    Case("deploy:y_short", "deploy", deploy={"set": {}, "y": [0.0, 0.0]}),
    Case("deploy:y_str", "deploy", deploy={"set": {}, "y": "abcd"}),
    Case("deploy:y_none", "deploy", deploy={"set": {}, "y": None}),
    Case("deploy:y_nan_zero", "deploy", expect="ok",
         deploy={"set": {}, "y": [float("nan")] * 4, "mode": "zero"}),
    Case("deploy:y_huge", "deploy", expect="ok", deploy={"set": {}, "y": [1e300, 0, 3.14, 0]}),
]
# fmt: on
CASES += _numeric()
