"""``hppo compare``: the paper's Tables 1 and 2, measured, with figures and a report.

For each plant it trains standalone PPO and the hybrid over ``seeds`` seeds
(models are cached by a hash of their training config and reused), then
evaluates every controller — PPO, the hybrid, the paper's SMC, the designed
SMC, LQR and energy swing-up + designed SMC — under the scenarios none,
impulse, sensor_noise, random_init and param_mismatch, and writes:

- ``episodes.csv``: one row per (plant, controller, scenario, seed, episode);
- ``table1.*`` (cart–pole) and ``table2.*`` (acrobot) as CSV, Markdown and
  LaTeX, each cell mean ± 95 % CI with the paper's claim beside it;
- figures (learning curves, trajectories from hanging, the push response,
  the acrobot's verticality) and a GIF of the hybrid's swing-up per plant;
- ``report.md`` with the tables, the metric definitions and the figures.

Protocol (every choice is a config value under ``compare.<plant>``):
PPO and the hybrid are trained on ``swingup_balance`` (``main``); on the
cart–pole also on the Gym balance task (``convergence``: gymnasium preset,
discrete actions, the paper's Table 1 setup) for the convergence row.
Controllers that can swing up (PPO, hybrid, energy) are evaluated on
``swingup_balance`` from hanging; the balance-only controllers (SMC, LQR) on
``balance`` from near upright, which is the paper's "manual start".
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from hppo.experiments import builders
from hppo.experiments.runs import command_line
from hppo.reports.stats import mean_ci, wilson

SWINGING = ("ppo", "hybrid", "energy")  #: evaluated on swingup_balance from hanging
BALANCING = ("smc_paper", "smc", "lqr")  #: evaluated on balance from near upright
CONTROLLERS = ("ppo", "smc_paper", "smc", "hybrid", "lqr", "energy")
LABELS = {
    "ppo": "PPO",
    "smc_paper": "SMC (as printed)",
    "smc": "SMC (designed)",
    "hybrid": "Hybrid PPO-SMC",
    "lqr": "LQR",
    "energy": "Energy + SMC",
}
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
    ("acrobot", "convergence_episodes", "ppo"): "1200",
    ("acrobot", "convergence_episodes", "smc_paper"): "n/a (no swing-up)",
    ("acrobot", "convergence_episodes", "hybrid"): "800",
    ("acrobot", "verticality_score", "ppo"): "0.90",
    ("acrobot", "verticality_score", "smc_paper"): "0.95 (manual init.)",
    ("acrobot", "verticality_score", "hybrid"): "0.98",
    ("acrobot", "mean_abs_u", "ppo"): "2.8",
    ("acrobot", "mean_abs_u", "smc_paper"): "2.0 (limited use)",
    ("acrobot", "mean_abs_u", "hybrid"): "1.7",
}
#: rows of each table: (metric, scenarios it is reported for, unit, definition)
ROWS: dict[str, list[tuple[str, tuple[str, ...], str, str]]] = {
    "cartpole": [
        ("convergence_episodes", ("-",), "episodes",
         "training episodes until the 20-episode rolling mean return >= 475 of 500 "
         "(Gym balance task: gymnasium preset, discrete push left/right); median over "
         "seeds, a seed that never gets there counting as infinite"),
        ("success", ("none", "impulse", "sensor_noise", "random_init", "param_mismatch"), "%",
         "episodes meeting the task's bar (swingup_balance: every angle error < 2 deg over "
         "the last 10 s of 20 s; balance: no fall for 10 s), Wilson 95 % CI"),
        ("rms_angle_error_deg", ("none", "impulse", "sensor_noise", "random_init",
                                 "param_mismatch"), "deg",
         "RMS wrapped angle error over the balanced part (after the switch for switching "
         "controllers, after the swing-up otherwise, the whole episode for balance)"),
        ("recovery_steps", ("impulse",), "steps",
         "after the 5 N x 0.1 s push at t = 5 s: control steps (dt = 0.01 s) from the end of "
         "the push until the angle is within 0.5 deg for good"),
        ("swingup_time_s", ("none",), "s", "first time the angle error is below 20 deg"),
        ("mean_abs_u", ("none",), "N", "mean |F| over the episode"),
    ],
    "acrobot": [
        ("convergence_episodes", ("-",), "episodes",
         "training episodes until the 20-episode rolling mean of each episode's max "
         "verticality passes 0.9 (the SPEC's swing-up episodes); median over seeds"),
        ("success", ("none", "impulse", "sensor_noise", "random_init", "param_mismatch"), "%",
         "episodes meeting the task's bar (swingup_balance: |e1|, |e2| < 2 deg over the "
         "last 10 s of 20 s; balance: no fall for 10 s), Wilson 95 % CI"),
        ("verticality_score", ("none", "impulse", "sensor_noise", "random_init",
                               "param_mismatch"), "1",
         "mean verticality (-cos th1 - cos(th1 + th2))/2 over the balanced part"),
        ("longest_hold_s", ("none",), "s",
         "longest continuous time with verticality > 0.9 and both errors < 2 deg"),
        ("mean_abs_u", ("none",), "N m", "mean |tau| over the episode (control effort)"),
    ],
}  # fmt: skip
TABLE_NUMBER = {"cartpole": 1, "acrobot": 2}


# --------------------------------------------------------------------------- training


def _train_cfg(cfg: DictConfig, plant: str, learner: str, proto: Any, seed: int) -> DictConfig:
    """The ``hppo train`` config of one (plant, learner, protocol, seed)."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    ov = [
        f"plant={plant}",
        f"plant.preset={proto.preset}",
        f"task={proto.task}",
        f"task.action={proto.action}",
        f"controller={learner}",
        f"ppo={proto.ppo}",
        f"seed={seed}",
        f"total_steps={proto.total_steps}",
        f"action_repeat={proto.action_repeat}",
        f"experiment.n_envs={proto.n_envs}",
        "checkpoint_every=0",
        f"eval_every={proto.eval_every}",
        f"eval_episodes={16 if proto.eval_every else 0}",
        "progress=false",
    ]
    if learner == "hybrid":
        for k in ("balancer", "switch"):
            section = OmegaConf.to_container(cfg.hybrid[k])
            assert isinstance(section, dict)
            for kk, v in section.items():
                if v is not None:
                    ov.append(f"controller.{k}.{kk!s}={json.dumps(v)}")
    if GlobalHydra.instance().is_initialized():  # inside `hppo compare` (a Hydra app)
        return compose("train", overrides=ov)
    with initialize_config_module("hppo.conf", version_base="1.3"):
        return compose("train", overrides=ov)


def _key(tcfg: DictConfig) -> str:
    blob = json.dumps(OmegaConf.to_container(tcfg, resolve=True), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _train_job(args: tuple[str, str]) -> str:
    """Worker: train from a YAML config into a folder (runs in a subprocess)."""
    yaml_text, folder = args
    import contextlib
    import io

    from hppo.experiments.train import run_train
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    cfg = OmegaConf.create(yaml_text)
    assert isinstance(cfg, DictConfig)
    out = Path(folder)
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        import shutil

        shutil.rmtree(tmp)
    with contextlib.redirect_stdout(io.StringIO()):  # the compare bar reports progress
        run_train(cfg, tmp)
    tmp.rename(out)  # only complete models enter the cache
    return str(out)


def train_models(
    cfg: DictConfig, plants: list[str], seeds: int
) -> dict[tuple[str, str, str, int], Path]:
    """Train (or reuse) every model; returns {(plant, learner, protocol, seed): folder}."""
    cache = Path(str(cfg.model_cache))
    todo: list[tuple[str, str]] = []
    found: dict[tuple[str, str, str, int], Path] = {}
    for plant in plants:
        for proto_name in ("main", "convergence"):
            proto = cfg.compare[plant].get(proto_name)
            if proto is None:
                continue
            for learner in ("ppo", "hybrid"):
                for seed in range(seeds):
                    tcfg = _train_cfg(cfg, plant, learner, proto, seed)
                    folder = cache / plant / f"{learner}-{proto_name}-s{seed}-{_key(tcfg)}"
                    found[(plant, learner, proto_name, seed)] = folder
                    if cfg.retrain or not (folder / "model.zip").is_file():
                        if folder.exists():
                            import shutil

                            shutil.rmtree(folder)
                        folder.parent.mkdir(parents=True, exist_ok=True)
                        todo.append((OmegaConf.to_yaml(tcfg), str(folder)))
    if todo:
        from tqdm.auto import tqdm

        workers = max(1, min(int(cfg.workers), len(todo), os.cpu_count() or 1))
        print(f"training {len(todo)} models ({workers} at a time) ...", flush=True)
        with tqdm(total=len(todo), desc="train", unit="model") as bar:
            if workers == 1:
                for job in todo:
                    _train_job(job)
                    bar.set_postfix_str(Path(job[1]).name.split("-")[0], refresh=False)
                    bar.update()
            else:
                ctx = __import__("multiprocessing").get_context("spawn")
                with cf.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
                    for done in pool.map(_train_job, todo):
                        bar.set_postfix_str(Path(done).name.split("-")[0], refresh=False)
                        bar.update()
    else:
        print("all models found in the cache (retrain=true to train again)", flush=True)
    return found


# ------------------------------------------------------------------------- evaluation


def _controller(plant_obj: Any, name: str, spec: Any, model: Path | None, cfg: DictConfig) -> Any:
    from hppo.rl.policy import load_controller

    if name in ("ppo", "hybrid"):
        assert model is not None
        ccfg: dict[str, Any] = {"name": name}
        if name == "hybrid":
            ccfg.update(OmegaConf.to_container(cfg.hybrid))  # type: ignore[arg-type]
        return load_controller(plant_obj, spec, ccfg, model)
    if name == "energy":
        return builders.build_controller(
            plant_obj, {"name": "energy", "gains": {}, "balancer": {"name": "smc"},
                        "switch": {"kind": "levelset"}},
        )  # fmt: skip
    if name == "smc_paper":
        return builders.build_controller(plant_obj, {"name": "smc", "variant": "paper"})
    return builders.build_controller(plant_obj, {"name": name})


def _scenario(name: str, proto: Any) -> Any:
    from hppo.disturbances import make_disturbance

    if name == "impulse":
        return make_disturbance(name, magnitude=float(proto.impulse_magnitude))
    return make_disturbance(name)


def evaluate_all(
    cfg: DictConfig, plants: list[str], seeds: int, models: dict[tuple[str, str, str, int], Path]
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Every (plant, controller, scenario, seed): ``episodes`` batched episodes."""
    from tqdm.auto import tqdm

    from hppo.envs.tasks import TaskSpec
    from hppo.experiments.evaluate import episode_metrics, simulate
    from hppo.plants import make_plant

    rows = []
    records: dict[str, Any] = {}
    bar = tqdm(total=len(plants) * len(CONTROLLERS) * len(cfg.scenarios) * seeds,
               desc="evaluate", unit="cell")  # fmt: skip
    for plant in plants:
        pp = cfg.compare[plant]
        proto = pp.main
        p = make_plant(plant, str(proto.preset))
        for name in CONTROLLERS:
            task = "swingup_balance" if name in SWINGING else "balance"
            spread = float(pp.balance_spread) if task == "balance" else 0.05
            spec = TaskSpec(name=task, action=str(proto.action), start_spread=spread)  # type: ignore[arg-type]
            for scenario in cfg.scenarios:
                for seed in range(seeds):
                    model = models.get((plant, name, "main", seed))
                    if model is not None and (model / "best" / "model.zip").is_file():
                        model = model / "best"  # the best evaluated policy of the run
                    ctrl = _controller(p, name, spec, model, cfg)
                    dist = _scenario(str(scenario), pp)
                    res = simulate(p, spec, dist, ctrl, episodes=int(cfg.episodes),
                                   seed=1000 * seed, record=1)  # fmt: skip
                    df = episode_metrics(
                        res, balanced_from="start" if task == "balance" else "auto"
                    )
                    df.insert(0, "episode", np.arange(len(df)))
                    for k, v in (("seed", seed), ("scenario", scenario), ("task", task),
                                 ("controller", name), ("plant", plant)):  # fmt: skip
                        df.insert(0, k, v)
                    rows.append(df)
                    if seed == 0:
                        records[f"{plant}/{name}/{scenario}"] = res
                    bar.set_postfix_str(f"{plant} {name} {scenario}", refresh=False)
                    bar.update()
    bar.close()
    return pd.concat(rows, ignore_index=True), records


# ----------------------------------------------------------------------------- tables


def _cell(values: pd.Series, metric: str) -> tuple[str, float, float, float, int]:
    if metric == "success":
        k, n = int(values.sum()), int(values.count())
        if n == 0:
            return "n/a", math.nan, math.nan, math.nan, 0
        lo, hi = wilson(k, n)
        return f"{100 * k / n:.0f} [{100 * lo:.0f}, {100 * hi:.0f}]", k / n, lo, hi, n
    m, lo, hi, n = mean_ci(values.astype(float))
    if n == 0:
        return "n/a", math.nan, math.nan, math.nan, 0
    if n == 1 or not np.isfinite(hi):
        return f"{m:.3g} (n={n}, no CI)", m, lo, hi, n
    return f"{m:.3g} ± {(hi - lo) / 2:.2g}", m, lo, hi, n


def _convergence_cell(v: pd.Series) -> str:
    """Median episodes to converge over seeds (a seed that never converged counts as
    infinite, as in the issue's bar), then the mean ± 95 % CI of the seeds that did."""
    if not len(v):
        return "n/a"
    never = int(v.isna().sum())
    med = float(np.median(v.fillna(math.inf)))
    text = "never" if not np.isfinite(med) else f"{med:.0f}"
    text += f" (median of {len(v)}"
    if never:
        text += f", {never} never"
    if never < len(v):
        text += f"; mean {_cell(v.dropna(), 'convergence_episodes')[0]}"
    return text + ")"


def build_table(plant: str, episodes: pd.DataFrame, convergence: pd.DataFrame) -> pd.DataFrame:
    """Rows (metric, scenario); per controller a cell, and the paper's claim beside it."""
    out = []
    for metric, scenarios, unit, _ in ROWS[plant]:
        for scenario in scenarios:
            row: dict[str, Any] = {"metric": metric, "unit": unit, "scenario": scenario}
            for c in CONTROLLERS:
                if metric == "convergence_episodes":
                    v = convergence.query("plant == @plant and controller == @c")["episodes"]
                    text = _convergence_cell(v)
                elif metric == "swingup_time_s" and c in BALANCING:
                    text = "n/a (starts upright)"
                else:
                    sel = episodes.query(
                        "plant == @plant and controller == @c and scenario == @scenario"
                    )[metric]
                    text = _cell(sel, metric)[0]
                row[LABELS[c]] = text
                if c in ("ppo", "smc_paper", "hybrid"):
                    key = (plant, metric, c)
                    row[f"{LABELS[c]}: paper"] = PAPER.get(key, "")
            out.append(row)
    return pd.DataFrame(out)


def _latex(df: pd.DataFrame, caption: str) -> str:
    cols = list(df.columns)
    esc = {"±": r"$\pm$", "%": r"\%", "_": r"\_", "&": r"\&", "<": r"$<$", ">": r"$>$"}

    def tex(s: Any) -> str:
        t = str(s)
        for a, b in esc.items():
            t = t.replace(a, b)
        return t

    lines = [r"\begin{table}[ht]", r"\centering", r"\small",
             r"\begin{tabular}{" + "l" * len(cols) + "}", r"\hline",
             " & ".join(tex(c) for c in cols) + r" \\", r"\hline"]  # fmt: skip
    lines += [" & ".join(tex(v) for v in r) + r" \\" for r in df.itertuples(index=False)]
    lines += [r"\hline", r"\end{tabular}", rf"\caption{{{tex(caption)}}}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def _markdown(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(str(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def _write(path: Path, text: str) -> None:
    with path.open("x", newline="\n") as f:  # never overwrite
        f.write(text)


def convergence_table(models: dict[tuple[str, str, str, int], Path]) -> pd.DataFrame:
    """Episodes to converge per (plant, learner, seed), from each training summary."""
    rows = []
    for (plant, learner, proto, seed), folder in sorted(models.items(), key=str):
        conv_proto = "convergence" if plant == "cartpole" else "main"
        if proto != conv_proto:
            continue
        summ = json.loads((folder / "train_summary.json").read_text())
        e = summ.get("episodes_to_converge")
        rows.append({"plant": plant, "controller": learner, "seed": seed,
                     "episodes": math.nan if e is None else float(e),
                     "wall_time_s": summ.get("wall_time"),
                     "steps": summ.get("num_timesteps")})  # fmt: skip
    return pd.DataFrame(rows, columns=["plant", "controller", "seed", "episodes",
                                       "wall_time_s", "steps"])  # fmt: skip


# ---------------------------------------------------------------------------- figures


def _first_episodes(
    records: dict[str, Any],
    plant: str,
    scenario: str,
    series: str,
    size: tuple[float, float],
    t_range: tuple[float, float] = (0.0, math.inf),
    where: bool = False,
) -> Any:
    """A figure with the first episode of every controller under ``scenario`` against time.

    ``series``: ``"angle"`` (first angle's error [deg]) or ``"verticality"``.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    ax = fig.add_subplot()
    for name in CONTROLLERS:
        r = records.get(f"{plant}/{name}/{scenario}")
        if r is None:
            continue
        if series == "angle":
            y = np.rad2deg(r.angle_errors[0, :, 0])
            y[1:][np.abs(np.diff(y)) > 180.0] = np.nan  # break the line where the angle wraps
        else:
            y = r.verticality[0]
        t = np.arange(y.shape[0]) * r.dt
        w = (t >= t_range[0]) & (t <= t_range[1])
        start = " (from hanging)" if name in SWINGING else " (from near upright)"
        ax.plot(t[w], y[w], label=LABELS[name] + (start if where else ""))
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    return fig, ax


def _legend_outside(ax: Any, fontsize: float = 7) -> None:
    """The legend to the right of the axes, where it hides no data."""
    ax.legend(fontsize=fontsize, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _figures(
    out: Path, plants: list[str], records: dict[str, Any], models: dict[Any, Path], cfg: DictConfig
) -> dict[str, list[str]]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from hppo.reports.stats import mean_ci as _mci

    figs: dict[str, list[str]] = {p: [] for p in plants}

    def save(fig: Figure, name: str, plant: str) -> None:
        FigureCanvasAgg(fig)
        fig.savefig(out / name, dpi=110, bbox_inches="tight")  # legends outside are kept
        figs[plant].append(name)

    for plant in plants:
        # learning curves: mean with a 95 % CI band over seeds, PPO against the hybrid
        fig = Figure(figsize=(8, 3.6))
        ax = fig.add_subplot()
        conv_proto = "convergence" if plant == "cartpole" else "main"
        col = "return" if plant == "cartpole" else "max_verticality"
        for learner, color in (("ppo", "tab:blue"), ("hybrid", "tab:red")):
            curves = []
            for (pl, le, pr, _), folder in models.items():
                if (pl, le, pr) == (plant, learner, conv_proto):
                    c = pd.read_csv(folder / "learning_curve.csv")[col].rolling(20, 1).mean()
                    curves.append(c.to_numpy())
            n = min((len(c) for c in curves), default=0)
            if n == 0:
                continue
            arr = np.stack([c[:n] for c in curves])
            stats = np.array([_mci(arr[:, k])[:3] for k in range(n)])
            x = np.arange(1, n + 1)
            ax.plot(x, stats[:, 0], color=color, label=f"{LABELS[learner]} (mean of {len(curves)})")
            ax.fill_between(x, stats[:, 1], stats[:, 2], color=color, alpha=0.2, label="95 % CI")
        bar = 475.0 if col == "return" else 0.9
        ax.axhline(bar, color="k", ls=":", lw=0.8, label=f"convergence bar {bar:g}")
        ax.set_xlabel("training episode")
        ax.set_ylabel("return (20-episode mean)" if col == "return"
                      else "max verticality (20-episode mean) [1]")  # fmt: skip
        proto = cfg.compare[plant][conv_proto]
        ax.set_title(f"{plant}: learning curves ({proto.task}, {proto.preset} preset, "
                     f"{proto.action} actions)")  # fmt: skip
        ax.grid(alpha=0.3)
        _legend_outside(ax, 8)
        save(fig, f"{plant}_learning_curves.png", plant)

        angle = "theta1" if plant == "acrobot" else "theta"
        fig, ax = _first_episodes(records, plant, "none", "angle", (8, 4.2), where=True)
        ax.set_ylabel(f"{angle} - upright [deg]")
        ax.set_title(f"{plant}: trajectories (first episode, no disturbance)")
        _legend_outside(ax)
        save(fig, f"{plant}_trajectories.png", plant)

        fig, ax = _first_episodes(records, plant, "impulse", "angle", (8, 3.8), t_range=(4.5, 7.0))
        ax.axvspan(5.0, 5.1, color="grey", alpha=0.3, label="push (5.0-5.1 s)")
        ax.set_ylabel(f"{angle} - upright [deg]")
        ax.set_ylim(-15.0, 15.0)  # controllers that have fallen leave the plot
        ax.set_title(f"{plant}: response to the push at t = 5 s (first episode; axis +-15 deg)")
        _legend_outside(ax)
        save(fig, f"{plant}_push_response.png", plant)

        if plant == "acrobot":
            fig, ax = _first_episodes(records, plant, "none", "verticality", (8, 3.6))
            ax.axhline(0.9, color="k", ls=":", lw=0.8, label="0.9 (paper's switch)")
            ax.set_ylabel("verticality [1]")
            ax.set_ylim(-1.05, 1.05)
            ax.set_title("acrobot: verticality (first episode, no disturbance)")
            _legend_outside(ax)
            save(fig, "acrobot_verticality.png", plant)

        r = records.get(f"{plant}/hybrid/none")
        if r is not None and r.states.shape[0] and cfg.gif:
            _gif(out / f"{plant}_hybrid_swingup.gif", plant, r, cfg)
            figs[plant].append(f"{plant}_hybrid_swingup.gif")
    return figs


def _gif(path: Path, plant: str, r: Any, cfg: DictConfig) -> None:
    from PIL import Image

    from hppo.envs.rendering import render_frame
    from hppo.plants import make_plant

    p = make_plant(plant, str(cfg.compare[plant].main.preset))
    every = max(1, round(0.04 / r.dt))  # 25 frames per second
    seconds = float(cfg.gif_seconds)
    frames = []
    for k in range(0, min(r.states.shape[1], round(seconds / r.dt)), every):
        x = r.states[0, k]
        if not np.all(np.isfinite(x)):
            break
        u = float(np.nan_to_num(r.u[0, k]))
        frames.append(Image.fromarray(render_frame(p, x, u, k * r.dt)).resize((300, 200)))
    if frames:
        frames[0].save(path, save_all=True, append_images=frames[1:], duration=40, loop=0)


# ------------------------------------------------------------------------------ task


def run_compare(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """The Hydra task of ``hppo compare``."""
    import time

    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()  # the evaluations run PPO policies in this process
    t0 = time.perf_counter()
    plants = [str(cfg.plant.name)] if cfg.get("plant") else ["cartpole", "acrobot"]
    seeds = int(cfg.seeds)
    if seeds < 1 or int(cfg.episodes) < 1:
        raise builders.ConfigError("compare: seeds and episodes must be >= 1")
    bad = [s for s in cfg.scenarios if s not in ("none", "impulse", "sensor_noise",
                                                  "random_init", "param_mismatch")]  # fmt: skip
    if bad or "none" not in cfg.scenarios:
        raise builders.ConfigError(
            f"compare.scenarios must include none and be among none, impulse, sensor_noise, "
            f"random_init, param_mismatch; got {list(cfg.scenarios)}"
        )
    command = command_line()
    run_dir.mkdir(parents=True, exist_ok=True)
    models = train_models(cfg, plants, seeds)
    print("evaluating ...", flush=True)
    episodes, records = evaluate_all(cfg, plants, seeds, models)
    conv = convergence_table(models)
    _write(run_dir / "episodes.csv", episodes.to_csv(index=False, float_format="%.6g",
                                                     lineterminator="\n"))  # fmt: skip
    _write(run_dir / "convergence.csv", conv.drop(columns=["wall_time_s"]).to_csv(
        index=False, float_format="%.6g", lineterminator="\n"))  # fmt: skip
    report = ["# hppo compare: the paper's Tables, measured\n", f"Command: `{command}`\n",
              f"Seeds: {seeds} (training and evaluation); {cfg.episodes} evaluation episodes per "
              f"(controller, scenario, seed); experiment `{cfg.experiment.name}`.\n"]  # fmt: skip
    tables = {}
    for plant in plants:
        n = TABLE_NUMBER[plant]
        table = build_table(plant, episodes, conv)
        tables[plant] = table
        proto = cfg.compare[plant]
        caption = (f"Table {n} ({plant}, {proto.main.preset} preset): mean ± 95 % CI "
                   f"over {seeds} seeds x {cfg.episodes} episodes; the paper's claim "
                   "beside.")  # fmt: skip
        _write(run_dir / f"table{n}.csv", table.to_csv(index=False, lineterminator="\n"))
        _write(run_dir / f"table{n}.md", f"{caption}\n\n" + _markdown(table))
        _write(run_dir / f"table{n}.tex", _latex(table, caption))
        defs = "\n".join(f"- **{m}** [{u}]: {d}" for m, _, u, d in ROWS[plant])
        train = ", ".join(
            f"{k}: {OmegaConf.to_container(proto[k])}"
            for k in ("convergence", "main")
            if proto.get(k) is not None
        )
        report += [f"## Table {n}: {plant}\n", caption + "\n", _markdown(table),
                   "\nMetrics:\n\n" + defs + "\n",
                   f"\nTraining protocol: {train}. Swing-up controllers (PPO, hybrid, energy) "
                   "are evaluated on swingup_balance from hanging (+-0.05 on every state "
                   "channel), the balance-only ones (SMC, LQR) on balance from upright "
                   f"+-{proto.balance_spread} on every channel (the paper's manual start). "
                   f"Scenarios: impulse = {proto.impulse_magnitude:g} "
                   f"{'N on the cart' if plant == 'cartpole' else 'N m on the shoulder'} for "
                   "0.1 s at t = 5 s; sensor_noise = 0.01 rad, 0.05 rad/s; random_init = "
                   "+-0.3 rad, +-0.5 rad/s, +-0.5 m, +-0.3 m/s on the start; param_mismatch "
                   "= masses and lengths +-10 % per episode and 0.02 viscous friction on "
                   "every joint. Hybrid: PPO until the switch "
                   f"({OmegaConf.to_container(cfg.hybrid.switch)}), then "
                   f"{OmegaConf.to_container(cfg.hybrid.balancer)}.\n"]  # fmt: skip
    figs = _figures(run_dir, plants, records, models, cfg)
    for plant in plants:
        report.append(f"\n## Figures: {plant}\n")
        report += [f"![{f}]({f})\n" for f in figs[plant]]
    wall = time.perf_counter() - t0
    report.append(f"\nWall time: {wall:.0f} s on {os.cpu_count()} cores.\n")
    _write(run_dir / "report.md", "\n".join(report))
    for plant in plants:
        print(f"\nTable {TABLE_NUMBER[plant]} ({plant}):")
        print(tables[plant].to_string(index=False))
    print(f"\nwritten to {run_dir} ({wall:.0f} s)")
    return {"run_dir": str(run_dir), "wall_time": wall}


__all__ = ["CONTROLLERS", "PAPER", "ROWS", "build_table", "run_compare"]
