"""The thrown-box experiment: the box's motion, the cost's prediction, the collision metric, braking
against MPPI (the mechanism and a seeded closed loop), the sampling presets, and the CLI."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.core import samplers
from biased_mppi.core.filters import SavitzkyGolay
from biased_mppi.models import unicycle
from biased_mppi.paper.scenarios import thrown_box as tb
from biased_mppi.paper.scenarios.thrown_box import BoxEstimate, ThrownBoxScenario, Throw

DT = 0.1


def _throw(start, landing, time, speed):
    return Throw(start=jnp.asarray(start, jnp.float32), landing=jnp.asarray(landing, jnp.float32),
                 time=jnp.float32(time), speed=jnp.float32(speed))


# ---------------------------------------------------------------------- the box
def test_box_rests_flies_straight_at_constant_speed_and_stays_where_it_lands():
    throw = _throw([0.0, 2.0], [1.5, 0.0], time=1.0, speed=2.5)  # 2.5 m at 2.5 m/s: lands at t = 2 s
    assert abs(float(throw.landing_time) - 2.0) < 1e-6
    t = jnp.array([0.0, 0.99, 1.0, 1.4, 1.8, 2.0, 2.01, 5.0])
    box = tb.box_state(throw, t)
    pos, vel = np.asarray(box.position), np.asarray(box.velocity)
    direction = np.array([0.6, -0.8])
    np.testing.assert_allclose(pos[:3], [[0.0, 2.0]] * 3, atol=1e-6)
    np.testing.assert_allclose(vel[:2], 0.0)
    np.testing.assert_allclose(pos[3], [0.0, 2.0] + 2.5 * 0.4 * direction, atol=1e-5)
    np.testing.assert_allclose(pos[4], [0.0, 2.0] + 2.5 * 0.8 * direction, atol=1e-5)
    np.testing.assert_allclose(vel[2:5], [2.5 * direction] * 3, atol=1e-6)
    np.testing.assert_allclose(pos[5:], [[1.5, 0.0]] * 3, atol=1e-5)  # continuous at landing, then at rest
    np.testing.assert_allclose(vel[5:], 0.0)


def test_throws_depend_on_the_seed_only_and_land_on_the_path_inside_the_ranges():
    sc = ThrownBoxScenario()
    a, b, c = sc.throw(3), sc.throw(3), sc.throw(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    throws = jax.vmap(tb.sample_throw)(jax.random.split(jax.random.key(0), 500))
    landing, start = np.asarray(throws.landing), np.asarray(throws.start)
    assert np.all(landing[:, 1] == 0.0)
    assert np.all((landing[:, 0] >= tb.LANDING_X[0]) & (landing[:, 0] <= tb.LANDING_X[1]))
    assert np.all((start[:, 1] >= tb.START_Y[0]) & (start[:, 1] <= tb.START_Y[1]))
    assert np.all(np.abs(start[:, 0] - landing[:, 0]) <= max(map(abs, tb.START_DX)) + 1e-6)
    speed = np.asarray(throws.speed)
    assert np.all((speed >= tb.THROW_SPEED[0]) & (speed <= tb.THROW_SPEED[1]))
    landing_time = np.asarray(jax.vmap(lambda th: th.landing_time)(throws))
    assert np.all((landing_time >= tb.LANDING_TIME[0] - 1e-5) & (landing_time <= tb.LANDING_TIME[1] + 1e-5))
    assert np.all(np.asarray(throws.time) > 0.0)  # the box is at rest when the episode starts


def test_cost_predicts_the_box_at_constant_velocity_one_step_per_horizon_index():
    # Robot at (-1.55, 0), 4.25 m from the goal; box at the origin moving at -1 m/s along x: at horizon
    # index t it is predicted at x = -(t + 1) 0.1, within 1.0 m of the robot from t = 5 on.
    x = jnp.array([-1.55, 0.0, 0.0])
    moving = BoxEstimate(jnp.array([0.0, 0.0]), jnp.array([-1.0, 0.0]))
    costs = np.asarray([tb.running_cost(x, None, t, moving) for t in range(8)])
    np.testing.assert_allclose(costs, [4.25] * 5 + [104.25] * 3, atol=1e-5)
    resting = BoxEstimate(jnp.array([0.0, 0.0]), jnp.array([0.0, 0.0]))
    np.testing.assert_allclose([tb.running_cost(x, None, t, resting) for t in range(8)], 4.25, atol=1e-5)
    assert abs(float(tb.running_cost(jnp.array([0.9, 0.0, 0.0]), None, 0, resting)) - 101.8) < 1e-4


# ---------------------------------------------------------------------- the collision metric
def _line(x_from, x_to, steps, y=0.0):
    xs = np.linspace(x_from, x_to, steps + 1)
    return np.stack([xs, np.full_like(xs, y), np.zeros_like(xs)], axis=1)


def _record(states, throw):
    """A hand-made run: robot states [N + 1, 3] against ``throw``, no fallbacks."""
    n = len(states) - 1
    return tb.EpisodeRecord(states=states, controls=np.zeros((n, 2)), controller_states=None, box_position=None,
                            box_velocity=None, planned_states=None, shares=None, fallback=np.zeros(n, bool),
                            throw=throw)


def test_collision_metric_on_hand_made_trajectories():
    sc = ThrownBoxScenario()
    landed = _throw([0.0, 2.0], [0.0, 0.0], time=0.5, speed=2.0)  # at rest at the origin from t = 1.5 s
    # Standing still at the start: no collision; the gap is 5 - 0.5 - 0.25.
    m = sc.metrics(_record(np.tile(tb.X0, (101, 1)), landed))
    assert not m["collision"] and abs(m["min_clearance"] - 4.25) < 1e-5
    assert not m["reached"] and math.isnan(m["time_to_goal"])
    # Driving straight through the landed box at 1 m/s (centre over centre): collision, gap -0.75;
    # strictly within 0.2 m of the goal (2.7, 0) first at x = 2.6, step 76.
    states = _line(-5.0, 5.0, 100)
    m = sc.metrics(_record(states, landed))
    assert m["collision"] and abs(m["min_clearance"] + 0.75) < 1e-5
    assert m["reached"] and abs(m["time_to_goal"] - 7.6) < 1e-9
    # Passing 0.76 m beside the box's centre: 1 cm clear; 0.74 m: 1 cm into it.
    assert not sc.metrics(_record(_line(-5.0, 5.0, 100, y=0.76), landed))["collision"]
    m = sc.metrics(_record(_line(-5.0, 5.0, 100, y=0.74), landed))
    assert m["collision"] and abs(m["min_clearance"] + 0.01) < 1e-5
    # A jump across the box between two control steps (both end points 1 m from its centre): the
    # sub-step check still sees the overlap.
    states = np.tile([-1.0, 0.0, 0.0], (101, 1))
    states[51:] = [1.0, 0.0, 0.0]
    gaps_at_steps = np.linalg.norm(states[:, :2], axis=1) - 0.75
    assert gaps_at_steps.min() > 0.2 and sc.metrics(_record(states, landed))["collision"]
    # A box flying through a robot that waits 1.2 m above the landing point, 0.45 m clear of where the
    # box ends: the collision happens in flight.
    waiting = np.tile([0.0, 1.2, 0.0], (101, 1))
    m = sc.metrics(_record(waiting, landed))
    assert m["collision"] and abs(m["min_clearance"] + 0.75) < 1e-5
    # A diverged simulation is a collision.
    states = _line(-5.0, 5.0, 100)
    states[10, 0] = np.nan
    assert sc.metrics(_record(states, landed))["collision"]


# ---------------------------------------------------------------------- braking against MPPI
def test_braking_sample_gets_the_weight_once_every_other_sample_collides():
    # Robot 1.6 m before the box, planning to drive on at full speed: every Gaussian sample (and the
    # plan) enters the 1 m the cost penalises, braking does not. Once for a box at rest on the path,
    # once for a box in flight predicted to sweep across it.
    sc = ThrownBoxScenario()
    x = jnp.array([-1.6, 0.0, 0.0])
    full_speed = np.tile([2.0, 0.0], (sc.horizon, 1))
    boxes = (BoxEstimate(jnp.array([0.0, 0.0]), jnp.array([0.0, 0.0])),
             BoxEstimate(jnp.array([0.0, 1.5]), jnp.array([0.0, -2.0])))
    for method in ("biased", "mppi"):
        ctrl = sc.controller(method, 300)
        for box in boxes:
            state = ctrl.init(jax.random.key(0), plan=full_speed)._replace(temperature=jnp.float32(10.0))
            u, _, info = ctrl.step(state, x, box)
            costs, sources = np.asarray(info.costs), np.asarray(info.sources)
            others = costs[[ctrl.source_names[s] != "braking" for s in sources]]
            assert others.min() > 100.0  # every one of them collides at least once
            if method == "biased":
                braking = ctrl.source_names.index("braking")
                # standing 4.3 m from the goal for T = 50 steps, never near the box: no penalty
                np.testing.assert_allclose(costs[braking], 4.3 * sc.horizon, rtol=1e-5)
                assert float(info.shares[braking]) > 0.999
                np.testing.assert_allclose(np.asarray(u), 0.0, atol=1e-6)


def test_seeded_run_braking_avoids_a_box_that_mppi_hits():
    # Seed 4 (white noise): the box lands ~1.2 m in front of the robot 2.7 s in. Measured (the same with
    # XLA on one thread or several): MPPI overlaps the box by 0.61 m and reaches the goal at
    # 4.8 s, Biased-MPPI stops 0.28 m clear and reaches it at 8.0 s.
    sc = ThrownBoxScenario()
    biased, mppi = (sc.metrics(sc.episode_fn(method, 300)[1](4)) for method in ("biased", "mppi"))
    assert mppi["collision"] and mppi["min_clearance"] < -0.3, mppi
    assert not biased["collision"] and biased["min_clearance"] > 0.1, biased
    assert biased["reached"] and mppi["reached"]
    assert biased["time_to_goal"] > mppi["time_to_goal"]  # the price of braking
    assert biased["fallbacks"] == 0 and mppi["fallbacks"] == 0


# ---------------------------------------------------------------------- sampling presets
def test_sampling_presets_give_both_methods_the_same_sampler_and_filter():
    expected = {
        "white": (samplers.white(), None),
        "halton-sg": (samplers.halton_spline(reuse=True), SavitzkyGolay(window=9, order=2)),
        "halton": (samplers.halton_spline(reuse=True), None),
        "knots": (samplers.knots(5, kind="linear"), None),
    }
    assert set(expected) <= set(tb.SAMPLING)
    assert ThrownBoxScenario().sampling == "white"  # the default: what every run before the option used
    assert ThrownBoxScenario().controller("mppi", 16).config.sampler == samplers.white()
    for name, (sampler, plan_filter) in expected.items():
        sc = ThrownBoxScenario(sampling=name)
        for method in ("biased", "mppi"):
            cfg = sc.controller(method, 16).config
            assert cfg.sampler == sampler and cfg.plan_filter == plan_filter, (name, method)
            # describe() records the objects the controller got, not a name alone
            d = sc.describe(method, 16)
            assert d["sampling"] == name and d["sampler"] == repr(cfg.sampler)
            assert d["plan_filter"] == (None if plan_filter is None else repr(cfg.plan_filter))
    assert ThrownBoxScenario(sampling="halton-sg").describe("biased", 300)["plan_filter"] == \
        "SavitzkyGolay(window=9, order=2)"


def test_descriptions_differ_between_presets_and_unknown_presets_are_refused():
    described = {name: ThrownBoxScenario(sampling=name).describe("biased", 300) for name in tb.SAMPLING}
    assert len({json.dumps(d, sort_keys=True) for d in described.values()}) == len(tb.SAMPLING)
    for name in tb.SAMPLING:  # the two methods of one preset differ only in their ancillary samples
        b, c = (ThrownBoxScenario(sampling=name).describe(m, 300) for m in ("biased", "mppi"))
        assert {k for k in b if b[k] != c[k]} == {"ancillary"}
    with pytest.raises(ValueError) as err:
        ThrownBoxScenario(sampling="pink")
    assert "'pink'" in str(err.value) and all(name in str(err.value) for name in tb.SAMPLING)


def test_a_short_seeded_halton_sg_episode_runs_and_is_finite():
    sc = ThrownBoxScenario(sampling="halton-sg", num_steps=12)
    ctrl, run = sc.episode_fn("biased", 32)
    assert ctrl.config.plan_filter == SavitzkyGolay(9, 2)
    ep = run(0)
    assert all(np.array_equal(x, y) for x, y in zip(ep.throw, sc.throw(0)))  # the seed's throw
    states, controls = np.asarray(ep.states), np.asarray(ep.controls)
    assert states.shape == (13, 3) and np.all(np.isfinite(states)) and np.all(np.isfinite(controls))
    lower, upper = np.asarray(unicycle.LOWER), np.asarray(unicycle.UPPER)
    assert np.all(controls >= lower - 1e-6) and np.all(controls <= upper + 1e-6)
    assert not np.any(np.asarray(ep.fallback)) and states[-1, 0] > tb.X0[0] + 0.5  # it drives off
    again = run(0)
    np.testing.assert_array_equal(np.asarray(again.states), states)  # seeded: the same run again


def test_the_report_refuses_rows_of_another_sampling(tmp_path):
    from biased_mppi.paper.reports.thrown_box import render

    row = {"method": "biased", "K": 16, "seed": 0, "collision": False, "min_clearance": 0.3, "time_to_goal": 5.0,
           "reached": True, "config": {"sampling": "white"}}
    with pytest.raises(ValueError, match="one folder, one sampling"):
        render(tmp_path, [row], ThrownBoxScenario(sampling="halton-sg"), replay=False)
    assert not (tmp_path / "table.md").exists()
    render(tmp_path, [dict(row, config={})], ThrownBoxScenario(), replay=False)  # no "sampling": white
    assert "sampling white" in (tmp_path / "table.md").read_text()


def test_reproduce_and_the_command_default_to_the_same_sampling():
    from biased_mppi.paper.registry import EXPERIMENTS, THROWN_BOX_SAMPLING

    command_default = {o.name: o.default for o in EXPERIMENTS["thrown-box"].options}["sampling"]
    assert command_default == THROWN_BOX_SAMPLING == ThrownBoxScenario.sampling == "white"
    for preset in EXPERIMENTS["thrown-box"].presets.values():
        assert preset.options["sampling"] == THROWN_BOX_SAMPLING


def test_same_options_counts_an_option_at_its_default_as_left_out():
    from biased_mppi.experiments.contract import same_options

    tb = ThrownBoxScenario
    assert same_options(tb, {}, {"sampling": "white"})
    assert same_options(tb, {"sampling": "knots"}, {"sampling": "knots"})
    assert not same_options(tb, {}, {"sampling": "halton-sg"})
    assert not same_options(tb, {"sampling": "white"}, {"sampling": "knots"})
    assert not same_options(tb, {"num_steps": 40}, {"sampling": "white"})


# ---------------------------------------------------------------------- CLI
@pytest.mark.integration
def test_cli_writes_the_table_the_figure_and_the_animations(tmp_path):
    out = tmp_path / "tb"
    res = CliRunner().invoke(app, ["thrown-box", "--runs", "1", "--out", str(out), "--jobs", "1", "--frames", "6"])
    assert res.exit_code == 0, res.output
    table = (out / "table.md").read_text()
    assert "| biased | 300 |" in table and "| mppi | 300 |" in table and "6/10" in table and "0/10" in table
    assert "sampling white" in table.splitlines()[0]  # the default, named in the title
    header = json.loads((out / "results.jsonl").read_text().splitlines()[0])
    assert header["options"] == {"sampling": "white"}
    assert (out / "fig8.png").stat().st_size > 20_000
    for method in ("biased", "mppi"):
        gif = out / f"run_{method}.gif"
        assert 5_000 < gif.stat().st_size < 1_500_000


def _results_header(folder, options):
    folder.mkdir()
    header = {"format": "biased-mppi-results", "format_version": 1, "experiment": "thrown-box", "options": options}
    (folder / "results.jsonl").write_text(json.dumps(header) + "\n")


def test_cli_refuses_an_unknown_sampling_and_a_folder_of_another_sampling(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["thrown-box", "--sampling", "pink", "--out", str(tmp_path / "a")])
    assert res.exit_code == 2 and "unknown --sampling 'pink'" in " ".join(res.output.split())
    assert "halton-sg" in res.output and not (tmp_path / "a").exists()
    _results_header(tmp_path / "old", {})  # a folder from before the option: white noise
    _results_header(tmp_path / "knots", {"sampling": "knots"})
    for folder, asked in (("old", "halton-sg"), ("knots", "white"), ("knots", "halton-sg")):
        res = runner.invoke(app, ["thrown-box", "--sampling", asked, "--runs", "1", "--out", str(tmp_path / folder)])
        flat = " ".join(res.output.replace("│", " ").split())
        assert res.exit_code == 2 and "choose another --out" in flat, (folder, asked, res.output)
        assert len((tmp_path / folder / "results.jsonl").read_text().splitlines()) == 1  # nothing ran
