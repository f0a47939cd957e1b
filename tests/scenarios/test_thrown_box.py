"""The thrown-box experiment: the box's motion, the cost's prediction, the collision metric, braking
against classic MPPI (the mechanism and a seeded closed loop), and the CLI."""

import math

import jax
import jax.numpy as jnp
import numpy as np
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.scenarios import thrown_box as tb
from biased_mppi.scenarios.thrown_box import BoxEstimate, ThrownBoxScenario, Throw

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


def test_collision_metric_on_hand_made_trajectories():
    sc = ThrownBoxScenario()
    landed = _throw([0.0, 2.0], [0.0, 0.0], time=0.5, speed=2.0)  # at rest at the origin from t = 1.5 s
    # Standing still at the start: no collision; the gap is 5 - 0.5 - 0.25.
    m = sc.metrics(np.tile(tb.X0, (101, 1)), landed)
    assert not m["collision"] and abs(m["min_clearance"] - 4.25) < 1e-5
    assert not m["reached"] and math.isnan(m["time_to_goal"])
    # Driving straight through the landed box at 1 m/s (centre over centre): collision, gap -0.75;
    # strictly within 0.2 m of the goal (2.7, 0) first at x = 2.6, step 76.
    states = _line(-5.0, 5.0, 100)
    m = sc.metrics(states, landed)
    assert m["collision"] and abs(m["min_clearance"] + 0.75) < 1e-5
    assert m["reached"] and abs(m["time_to_goal"] - 7.6) < 1e-9
    # Passing 0.76 m beside the box's centre: 1 cm clear; 0.74 m: 1 cm into it.
    assert not sc.metrics(_line(-5.0, 5.0, 100, y=0.76), landed)["collision"]
    m = sc.metrics(_line(-5.0, 5.0, 100, y=0.74), landed)
    assert m["collision"] and abs(m["min_clearance"] + 0.01) < 1e-5
    # A jump across the box between two control steps (both end points 1 m from its centre): the
    # sub-step check still sees the overlap.
    states = np.tile([-1.0, 0.0, 0.0], (101, 1))
    states[51:] = [1.0, 0.0, 0.0]
    gaps_at_steps = np.linalg.norm(states[:, :2], axis=1) - 0.75
    assert gaps_at_steps.min() > 0.2 and sc.metrics(states, landed)["collision"]
    # A box flying through a robot that waits 1.2 m above the landing point, 0.45 m clear of where the
    # box ends: the collision happens in flight.
    waiting = np.tile([0.0, 1.2, 0.0], (101, 1))
    m = sc.metrics(waiting, landed)
    assert m["collision"] and abs(m["min_clearance"] + 0.75) < 1e-5
    # A diverged simulation is a collision.
    states = _line(-5.0, 5.0, 100)
    states[10, 0] = np.nan
    assert sc.metrics(states, landed)["collision"]


# ---------------------------------------------------------------------- braking against classic MPPI
def test_braking_sample_gets_the_weight_once_every_other_sample_collides():
    # Robot 1.6 m before the box, planning to drive on at full speed: every Gaussian sample (and the
    # plan) enters the 1 m the cost penalises, braking does not. Once for a box at rest on the path,
    # once for a box in flight predicted to sweep across it.
    sc = ThrownBoxScenario()
    x = jnp.array([-1.6, 0.0, 0.0])
    full_speed = np.tile([2.0, 0.0], (sc.horizon, 1))
    boxes = (BoxEstimate(jnp.array([0.0, 0.0]), jnp.array([0.0, 0.0])),
             BoxEstimate(jnp.array([0.0, 1.5]), jnp.array([0.0, -2.0])))
    for method in ("biased", "classic"):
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


def test_seeded_run_braking_avoids_a_box_that_classic_mppi_hits():
    # Seed 3: the box lands ~1.8 m in front of the robot 2.5 s in. Measured: classic MPPI overlaps the
    # box by 0.7 m, Biased-MPPI stops 0.27 m clear and reaches the goal later.
    sc = ThrownBoxScenario()
    biased = sc.make_runner("biased", 300)(3)
    classic = sc.make_runner("classic", 300)(3)
    assert classic["collision"] and classic["min_clearance"] < -0.3, classic
    assert not biased["collision"] and biased["min_clearance"] > 0.1, biased
    assert biased["reached"] and classic["reached"]
    assert biased["time_to_goal"] > classic["time_to_goal"]  # the price of braking
    assert biased["fallbacks"] == 0 and classic["fallbacks"] == 0


# ---------------------------------------------------------------------- CLI
def test_cli_writes_the_table_the_figure_and_the_animations(tmp_path):
    out = tmp_path / "tb"
    res = CliRunner().invoke(app, ["thrown-box", "--runs", "1", "--out", str(out), "--jobs", "1", "--frames", "6"])
    assert res.exit_code == 0, res.output
    table = (out / "table.md").read_text()
    assert "| biased | 300 |" in table and "| classic | 300 |" in table and "6/10" in table and "0/10" in table
    assert (out / "fig8.png").stat().st_size > 20_000
    for method in ("biased", "classic"):
        gif = out / f"run_{method}.gif"
        assert 5_000 < gif.stat().st_size < 1_500_000
