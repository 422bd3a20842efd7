"""The learning-curve band (smoothing, alignment, the interval, where it is drawn), sweep plots."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from hppo.reports.curves import CurvePanel, curve_band, plot_learning_curves
from hppo.reports.figures import plot_metric_vs
from hppo.reports.stats import t_ci
from hppo.reports.tables import summarize


def curves(runs: dict[int, list[float]], first: dict[int, int] | None = None) -> pd.DataFrame:
    rows = []
    for job, ys in runs.items():
        start = (first or {}).get(job, 0)
        rows += [{"job": job, "episode": start + k, "return": y} for k, y in enumerate(ys)]
    return pd.DataFrame(rows)


def test_band_smooths_each_run_before_averaging_over_runs() -> None:
    band = curve_band(curves({0: [0.0, 3.0, 6.0, 9.0]}), "return", window=3)
    # trailing mean over up to 3 episodes of the one run; a single run has no interval
    assert list(band["mean"]) == [0.0, 1.5, 3.0, 6.0]
    assert list(band["n"]) == [1, 1, 1, 1] and band["ci_low"].isna().all()


def test_band_aligns_runs_by_episode_not_by_row() -> None:
    # run 1 logged from episode 2 on, its rows shuffled
    data = curves({0: [1.0, 1.0, 1.0, 1.0], 1: [5.0, 7.0]}, first={1: 2}).sample(
        frac=1, random_state=0
    )
    band = curve_band(data, "return", window=1, method="t").set_index("episode")
    assert list(band.index) == [0, 1, 2, 3]
    assert list(band["n"]) == [1, 1, 2, 2]
    assert band.loc[3, "mean"] == pytest.approx(4.0)
    _, lo, hi, _ = t_ci([1.0, 7.0])
    assert (band.loc[3, "ci_low"], band.loc[3, "ci_high"]) == pytest.approx((lo, hi))


def test_band_default_interval_stays_within_the_runs() -> None:
    rng = np.random.default_rng(1)
    data = curves({j: list(rng.normal(j, 1.0, 30)) for j in range(5)})
    band = curve_band(data, "return", window=5)
    smooth = data.groupby("job")["return"].transform(lambda y: y.rolling(5, min_periods=1).mean())
    lo, hi = smooth.groupby(data["episode"]).min(), smooth.groupby(data["episode"]).max()
    assert (band["ci_low"].to_numpy() >= lo.to_numpy() - 1e-12).all()
    assert (band["ci_high"].to_numpy() <= hi.to_numpy() + 1e-12).all()
    assert (band["ci_low"] <= band["mean"]).all() and (band["mean"] <= band["ci_high"]).all()


def test_band_refuses_what_it_cannot_read() -> None:
    with pytest.raises(ValueError, match=r"lack column\(s\) \['episode'\]"):
        curve_band(pd.DataFrame({"job": [0], "return": [1.0]}), "return")
    with pytest.raises(ValueError, match="window must be >= 1"):
        curve_band(curves({0: [1.0]}), "return", window=0)


def test_plots_write_a_png_or_say_there_is_nothing(tmp_path: Path) -> None:
    data = curves({0: [1.0, 2.0, 3.0], 1: [2.0, 2.0, 2.0]}).assign(lr=[1, 1, 1, 2, 2, 2])
    path = plot_learning_curves(data, "return", ["lr"], tmp_path / "c.png", window=2)
    assert path is not None and path.stat().st_size > 0
    assert plot_learning_curves(data, "max_verticality", [], tmp_path / "v.png") is None
    summary = summarize(data.drop(columns="job"), by=["lr"])
    assert plot_metric_vs(summary, "return", "lr", [], tmp_path / "m.png") == tmp_path / "m.png"
    nan = summary.assign(mean=np.nan)
    assert plot_metric_vs(nan, "return", "lr", [], tmp_path / "n.png") is None
    assert not (tmp_path / "n.png").exists()


def test_learning_curve_panels_stack_on_one_episode_axis(tmp_path: Path) -> None:
    from matplotlib.image import imread

    data = curves({0: [1.0, 2.0, 3.0], 1: [2.0, 2.0, 2.0]}).assign(
        success=[0, 1, 1, 0, 0, 1], max_verticality=0.95, learner=["ppo"] * 3 + ["hybrid"] * 3
    )
    labels = {"ppo": "PPO", "hybrid": "H"}
    success = CurvePanel("success", "rate", (0.9, "bar"))
    one = plot_learning_curves(data, [success], ["learner"], tmp_path / "one.png", 2,
                               labels=labels)  # fmt: skip
    panels = [success, CurvePanel("max_verticality", "v", (0.9, "the paper's bar")),
              CurvePanel("absent")]  # fmt: skip
    two = plot_learning_curves(data, panels, ["learner"], tmp_path / "two.png", 2,
                               labels=labels)  # fmt: skip
    assert one is not None and two is not None
    h1, h2 = imread(one).shape[0], imread(two).shape[0]
    assert h2 > 1.5 * h1  # a second panel below (the absent column's left out)
    assert plot_learning_curves(data, [CurvePanel("absent")], [], tmp_path / "none.png") is None


def test_band_aligns_runs_on_environment_steps_within_their_spans() -> None:
    # run 0 evaluated at 0, 10, 20; run 1 at 5, 15: read between its points, not past them
    data = pd.DataFrame({"job": [0, 0, 0, 1, 1], "env_steps": [0, 10, 20, 5, 15],
                         "rate": [0.0, 1.0, 1.0, 0.0, 0.5]})  # fmt: skip
    band = curve_band(data, "rate", window=1, x="env_steps").set_index("env_steps")
    assert list(band.index) == [0, 5, 10, 15, 20]
    assert list(band["n"]) == [1, 2, 2, 2, 1]
    assert band.loc[5, "mean"] == pytest.approx((0.5 + 0.0) / 2)  # run 0 halfway to 1.0
    assert band.loc[10, "mean"] == pytest.approx((1.0 + 0.25) / 2)  # run 1 halfway to 0.5


def test_mean_and_band_only_where_three_runs_cover_else_each_run() -> None:
    from matplotlib.figure import Figure

    from hppo.reports.curves import _draw_group

    # runs 0-2 evaluated to 30 steps, runs 3-4 on to 50: 5 cover 0-30, 2 cover 40-50
    rows = [{"job": j, "env_steps": k, "rate": 0.1 * j + 0.01 * k}
            for j in range(5) for k in range(0, 60 if j >= 3 else 40, 10)]  # fmt: skip
    ax = Figure().subplots()
    _, singles = _draw_group(ax, pd.DataFrame(rows), CurvePanel("rate", window=1), 1,
                                  "env_steps", 3, "tab:red", "runs")  # fmt: skip
    mean, *thin = ax.get_lines()
    x, y = mean.get_xdata(), np.asarray(mean.get_ydata(), float)
    assert list(x) == [0, 10, 20, 30, 40, 50]
    assert np.isfinite(y[:4]).all() and np.isnan(y[4:]).all()  # no mean of 2 runs
    assert y[3] == pytest.approx(np.mean([0.1 * j + 0.3 for j in range(5)]))
    # each run's own line where fewer than 3 cover (from the last covered point on, so it
    # meets the mean); the runs that ended at 30 draw no more than that point
    assert singles and len(thin) == 5
    late = [np.asarray(line.get_ydata(), float) for line in thin][3]
    assert np.isnan(late[:3]).all() and late[3:] == pytest.approx([0.6, 0.7, 0.8])
    # the band is filled only where the mean is
    (band,) = ax.collections
    filled = band.get_paths()[0].vertices[:, 0]
    assert filled.max() <= 30


def test_a_typical_episode_figure_unwraps_its_angles(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from hppo.reports import figures

    made: list[Any] = []
    new = figures._new_figure
    monkeypatch.setattr(
        figures, "_new_figure", lambda *a, **k: made.append(new(*a, **k)) or made[-1]
    )
    t = np.arange(0.0, 2.0, 0.01)
    turn = (np.rad2deg(np.pi * t + np.pi / 2) + 180.0) % 360.0 - 180.0  # over the top, wrapped
    first = pd.DataFrame({"controller": "hybrid", "t": t, "angle_error_deg": turn,
                          "verticality": np.cos(np.deg2rad(turn))})  # fmt: skip
    figures.plot_first_episodes(first, "angle_error_deg", tmp_path / "a.png",
                                labels={"hybrid": "h"}, title="x",
                                ylabel="theta - upright [deg]")  # fmt: skip
    (ax,) = made[-1].axes
    y = ax.lines[0].get_ydata()
    assert np.isfinite(y).all() and np.abs(np.diff(y)).max() < 5  # one unbroken line
    assert y[-1] - y[0] == pytest.approx(np.rad2deg(np.pi * t[-1]), abs=1e-6)  # the turn
    assert ax.get_ylabel() == "theta - upright [deg]\n" + figures.UNWRAPPED_NOTE
    figures.plot_first_episodes(first, "verticality", tmp_path / "v.png", labels={"hybrid": "h"},
                                title="x", ylabel="verticality [1]")  # fmt: skip
    (ax,) = made[-1].axes
    assert np.allclose(ax.lines[0].get_ydata(), first["verticality"]) and "unwrapped" not in (
        ax.get_ylabel())  # fmt: skip
