"""Figures, drawn from tiny fake data: what they say and draw (titles, legends, plotted data), not pixels."""

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba

from biased_mppi.demos.gym_pendulum import UPRIGHT_TOLERANCE, UPRIGHT_WINDOW
from biased_mppi.paper.plotting.pendulum import influence_figure
from biased_mppi.paper.plotting.thrown_box import fig8, samples_shown
from biased_mppi.plotting.demo import demo_figure


def _style(line):
    return (to_rgba(line.get_color(), line.get_alpha()), line.get_linestyle(), line.get_linewidth())


# ---------------------------------------------------------------------- demo
# True (unwrapped) angles from upright, [steps + 1]: one run wobbles around hanging down (crossing +-pi),
# then swings up through +pi to 2 pi and stays there; the other spins.
STEPS = 40
_T = np.arange(STEPS + 1)
SWING = np.pi + 0.2 * np.sin(_T) * np.clip(1 - _T / 10, 0, 1) + np.pi * np.clip((_T - 8) / 20, 0, 1)
SPIN = np.pi + 0.3 * _T


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _demo(tmp_path, dt=0.05):
    angles = {"classic": _wrap(np.stack([SPIN, SPIN])), "biased": _wrap(np.stack([SWING, SPIN]))}
    swung_up = {"classic": np.array([False, False]), "biased": np.array([True, False])}
    fan = dict(times=np.arange(6) * dt, angles=np.random.default_rng(0).normal(size=(4, 6)),
               costs=np.array([1.0, 2.0, 3.0, np.inf]), plan=np.zeros(6), highlight=[0], labels=["lqr"], step=3)
    return demo_figure(tmp_path / "demo.png", dt, angles, swung_up, fan, title="demo"), np.arange(STEPS + 1) * dt


def test_demo_draws_angles_without_wrap_jumps(tmp_path):
    fig, _ = _demo(tmp_path)
    assert (tmp_path / "demo.png").is_file()
    assert np.max(np.abs(np.diff(_wrap(SWING)))) > 6.0  # the wrapped input jumps at +-pi
    largest_true_step = max(np.max(np.abs(np.diff(SWING))), np.max(np.abs(np.diff(SPIN))))
    for ax in fig.axes[:2]:
        runs = [line.get_ydata() for line in ax.get_lines()]
        assert len(runs) == 2
        for y in runs:
            assert np.all((y >= 0.0) & (y <= np.pi))  # |angle from upright|
            assert np.max(np.abs(np.diff(y))) <= largest_true_step + 1e-9  # no step larger than the pendulum's
    biased = fig.axes[1]
    assert np.allclose(biased.get_lines()[0].get_ydata(), np.abs(_wrap(SWING)), atol=1e-12)
    assert biased.get_title() == "biased: 1/2 runs swing up"
    assert biased.get_lines()[0].get_ydata()[-1] == pytest.approx(0.0, abs=1e-12)  # ends upright


def test_demo_states_and_draws_the_swing_up_criterion(tmp_path):
    dt = 0.05
    fig, t = _demo(tmp_path, dt)
    criterion = fig.get_suptitle()
    assert criterion.startswith("demo\n")
    assert f"< {UPRIGHT_TOLERANCE:g} rad" in criterion and f"last {UPRIGHT_WINDOW} steps" in criterion
    assert f"({UPRIGHT_WINDOW * dt:g} s)" in criterion
    for ax in fig.axes[:2]:
        (box,) = ax.collections  # the region a swung-up run stays inside
        x0, y0, x1, y1 = box.get_paths()[0].get_extents().extents
        assert (x0, x1) == pytest.approx((t[-UPRIGHT_WINDOW], t[-1]))
        assert (y0, y1) == pytest.approx((0.0, UPRIGHT_TOLERANCE))
        labels = [text.get_text() for text in ax.get_legend().get_texts()]
        assert any(label.startswith("swing-up box") for label in labels)


def test_demo_tells_failed_runs_apart_and_counts_them(tmp_path):
    fig, _ = _demo(tmp_path)
    classic, biased = fig.axes[:2]
    success, failure = biased.get_lines()  # seed order: SWING swung up, SPIN did not
    assert _style(success)[1] == "-" and _style(failure)[1] == "--"
    assert to_rgba(success.get_color())[:3] != to_rgba(failure.get_color())[:3]
    assert {_style(line) for line in classic.get_lines()} == {_style(failure)}  # every failure looks the same
    labels = [text.get_text() for text in biased.get_legend().get_texts()]
    assert "1/2 swung up" in labels and "1/2 did not swing up" in labels
    labels = [text.get_text() for text in classic.get_legend().get_texts()]
    assert "2/2 did not swing up" in labels and not any(label.endswith(" swung up") for label in labels)


def test_demo_fan_shares_the_runs_angle_axis(tmp_path):
    # the fan's predicted angles, unwrapped around hanging down (some past pi), are folded as the runs' are
    raw = np.pi + np.random.default_rng(0).normal(scale=0.5, size=(4, 6))
    assert (raw > np.pi).any()
    fan = dict(times=np.arange(6) * 0.05, angles=raw, costs=np.array([1.0, 2.0, 3.0, np.inf]), plan=raw[0],
               highlight=[0], labels=["lqr"], step=3)
    fig = demo_figure(tmp_path / "demo.png", 0.05, {"biased": _wrap(np.stack([SWING, SPIN]))},
                      {"biased": np.array([True, False])}, fan, title="demo")
    runs, fan_ax = fig.axes[0], fig.axes[2]
    assert fan_ax.get_ylim() == runs.get_ylim()
    assert [t.get_text() for t in fan_ax.get_yticklabels()] == [t.get_text() for t in runs.get_yticklabels()]
    assert fan_ax.get_ylabel().endswith("|angle from upright| [rad]")
    assert runs.get_ylabel().endswith("|angle from upright| [rad]")
    (samples,) = [c for c in fan_ax.collections if isinstance(c, LineCollection)]
    values = np.concatenate([seg[:, 1] for seg in samples.get_segments()])
    assert np.allclose(np.sort(values), np.sort(np.abs(_wrap(raw)).ravel()))  # in [0, pi]
    assert np.allclose(fan_ax.get_lines()[-1].get_ydata(), np.abs(_wrap(raw[0])))  # the plan


# ---------------------------------------------------------------------- Fig. 6
def test_influence_legend_shows_exactly_the_drawn_styles(tmp_path):
    rng = np.random.default_rng(1)
    n, horizon, k = 120, 10, 5
    snapshots = [dict(step=step, samples=rng.normal(size=(k, horizon)), plan=rng.normal(size=horizon),
                      shares=np.array(shares), ancillary=rng.normal(size=(3, horizon)))
                 for step, shares in [(5, [0.6, 0.1, 0.0]), (40, [0.0, 0.7, 0.2]), (80, [0.001, 0.0, 0.0])]]
    fig = influence_figure(tmp_path / "influence.png", 0.02, rng.normal(size=(n + 1, 4)), rng.normal(size=(n, 1)),
                           snapshots, ["ebc", "lqr", "lqi"], title="t")
    ax = fig.axes[0]
    legend = ax.get_legend()
    handles, labels = ax.get_legend_handles_labels()
    drawn = ax.get_lines()
    assert all(any(h is line for line in drawn) for h in handles)  # every entry is a drawn artist
    assert [text.get_text() for text in legend.get_texts()] == sorted(labels, key=lambda s: s.startswith("t = "))
    assert {_style(line) for line in drawn} == {_style(h) for h in legend.legend_handles}  # and shows each style
    assert len(labels) == len(set(labels))
    assert "samples" in labels and "planned input sequence" in labels
    assert sum(label.startswith("t = ") for label in labels) == len(snapshots)


@pytest.mark.parametrize("wrapped", [False, True])
def test_influence_draws_the_pendulum_angle_without_wrap_jumps(tmp_path, wrapped):
    # SWING: alpha wobbles around hanging down (pi; its wrapped copy jumps at +-pi), swings up to 2 pi and stays
    n = STEPS
    states = np.zeros((n + 1, 4))
    states[:, 1] = _wrap(SWING) if wrapped else SWING
    snapshots = [dict(step=5, samples=np.zeros((2, 4)), plan=np.zeros(4), shares=np.array([0.5, 0.0, 0.0]),
                      ancillary=np.zeros((3, 4)))]
    fig = influence_figure(tmp_path / "influence.png", 0.02, states, np.zeros((n, 1)), snapshots,
                           ["ebc", "lqr", "lqi"])
    (alpha,) = fig.axes[2].get_lines()
    y = alpha.get_ydata()
    assert np.max(np.abs(np.diff(y))) <= np.max(np.abs(np.diff(SWING))) + 1e-9  # no vertical jump line
    assert np.allclose(y, SWING - 2 * np.pi)  # the true motion, ending upright at 0
    ticks = [t.get_text() for t in fig.axes[2].get_yticklabels()]
    assert "-pi" in ticks and "0" in ticks


# ---------------------------------------------------------------------- Fig. 8
def _panel(k, rng, method="biased"):
    horizon = 6
    samples = np.cumsum(rng.normal(scale=0.1, size=(k, horizon + 1, 2)), axis=1)
    return dict(method=method, time=1.5, robot=np.array([0.0, 0.0, 0.3]), trail=np.zeros((3, 2)),
                box=np.array([1.0, 0.5]), samples=samples, costs=rng.uniform(1.0, 100.0, size=k),
                plan=samples[0], braking=1, share=0.25, collided=False)


@pytest.mark.parametrize("k, top, shown", [(16, 50, "all 16 samples"), (50, 50, "all 50 samples"),
                                           (80, 50, "the 50 lowest-cost of K = 80 samples")])
def test_fig8_says_which_samples_it_draws(tmp_path, k, top, shown):
    rng = np.random.default_rng(k)
    fig = fig8(tmp_path / "fig8.png", [_panel(k, rng), _panel(k, rng, "mppi")], goal=np.array([4.0, 0.0]),
               robot_radius=0.2, box_radius=0.15, cost_radius=0.3, top=top)
    assert samples_shown(top, k) == shown
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 2
    for ax in panels:
        assert ax.get_title().endswith(f"; showing {shown}")
        (fan,) = [c for c in ax.collections if isinstance(c, LineCollection)]
        assert len(fan.get_segments()) == min(top, k)
