"""The learned, route-conditioned vessel-trajectory predictor: shipped weights (and refusal of old
ones), the route features, physically plausible predictions, following the route it is given, the
control-rate interpolation, the planner-episode windows, and a tiny end-to-end training run
(deterministic, loss decreasing, data in water)."""

import json
from types import SimpleNamespace
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.maps import load_canal
from biased_mppi.models import roboat
from biased_mppi.paper import predictor_training as training
from biased_mppi.predictors import trajectory as tp

TINY = 12  # trajectories of the tiny runs (one compiled simulation shape for all of them)


@pytest.fixture(scope="module")
def canal():
    return load_canal()


@pytest.fixture(scope="module")
def field(canal):
    return canal.distance_field


@pytest.fixture(scope="module")
def predictor():
    return tp.load_predictor()


@pytest.fixture(scope="module")
def tiny_trajectories():
    return training.generate_trajectories(jax.random.PRNGKey(7), TINY)


def straight_history(x, y, psi, speed, count=1):
    """[HISTORY, count, 6]: a vessel that has moved straight at ``speed`` along heading psi."""
    t = roboat.DT * np.arange(-tp.HISTORY + 1, 1)
    xs, ys = x + speed * np.cos(psi) * t, y + speed * np.sin(psi) * t
    s = np.stack([xs, ys, np.full_like(t, psi), np.full_like(t, speed), 0 * t, 0 * t], axis=-1)
    return jnp.asarray(np.repeat(s[:, None], count, axis=1), jnp.float32)


def padded_path(canal, start, goal, points=320):
    path = canal.global_path(np.asarray(start, float), np.asarray(goal, float), 0.5)
    return np.concatenate([path, np.repeat(path[-1:], points - len(path), axis=0)]).astype(np.float32)


def test_shipped_predictor_loads_matches_its_metadata_and_beats_constant_velocity(predictor):
    sizes = [w.shape for w, _ in predictor.params]
    assert sizes[0][0] == tp.FEATURE_DIM and sizes[-1][1] == tp.OUTPUT_DIM
    assert all(a.dtype == jnp.float32 for a in jax.tree.leaves(predictor))
    meta = tp.load_metadata()
    assert meta["format_version"] == tp.FORMAT_VERSION and meta["features"]["dim"] == tp.FEATURE_DIM
    assert meta["features"]["route_ahead_m"] == list(tp.ROUTE_AHEAD)
    assert meta["history"] == tp.HISTORY and meta["n_out"] == tp.N_OUT
    assert meta["counts"]["planner_episodes"] > 0 and meta["counts"]["planner_validation_windows"] > 0
    for data in ("tracker", "planner"):
        ev = meta["evaluation"][data]
        for name in ("route_known", "route_unknown"):
            assert ev[name]["ade"] < ev["constant_velocity"]["ade"] and ev[name]["fde"] < ev["constant_velocity"]["fde"]
        assert ev["route_known"]["fde"] < ev["route_unknown"]["fde"]  # the route helps
    assert meta["evaluation"]["planner"]["no_neighbours"]["fde"] > 0  # measured with the others hidden
    assert meta["features"]["neighbours"] == tp.NEIGHBOURS and meta["counts"]["planner_episodes_not_kept"] >= 0
    assert tp.load_predictor() is predictor and tp.load_predictor(tp.DEFAULT_PREDICTOR) is not None  # cached


def test_the_route_conditioned_weights_still_ship_and_read_the_first_features(field):
    # The weights the committed canal campaigns ran (format 2) load, read only the first 70 features (the
    # neighbours are appended after them) and keep their digest, which those campaigns' rows record.
    old = tp.load_predictor("v2")
    assert old.inputs == tp.FORMATS[2] == tp.FEATURE_DIM - tp.NEIGHBOUR_DIM
    assert tp.load_metadata("v2")["format_version"] == 2 and tp.weights_digest("v2") == "fadbd2471988"
    assert set(tp.shipped_digests().values()) == set(tp.SHIPPED)
    history = straight_history(58.0, 50.0, 0.0, 1.2, count=2)
    others, present = tp.scene_neighbours(history[-1])
    np.testing.assert_array_equal(np.asarray(old.predict(history, field)),
                                  np.asarray(old.predict(history, field, None, None, others, present)))
    feats = tp.features(history, field)[:, : tp.FORMATS[2]]
    z = tp.mlp_apply(old.params, (feats - old.x_mean) / old.x_std) * old.y_std + old.y_mean
    np.testing.assert_allclose(np.asarray(old.correction(tp.features(history, field))).reshape(2, -1), np.asarray(z),
                               rtol=1e-6, atol=1e-6)


def test_weights_of_another_format_are_refused(tmp_path, predictor):
    old = tp.TrajectoryPredictor(tp.mlp_init(jax.random.PRNGKey(0), (49, 8, tp.OUTPUT_DIM)),
                                 jnp.zeros(49), jnp.ones(49), jnp.zeros(tp.OUTPUT_DIM), jnp.ones(tp.OUTPUT_DIM))
    tp.save_predictor(old, tmp_path / "old.npz")
    with pytest.raises(ValueError, match="FEATURE_DIM"):
        tp.load_predictor(tmp_path / "old.npz")
    tp.save_predictor(predictor, tmp_path / "v1.npz")
    (tmp_path / "v1.json").write_text(json.dumps({"format_version": 1}))
    with pytest.raises(ValueError, match="format_version"):
        tp.load_predictor(tmp_path / "v1.npz")
    tp.save_predictor(predictor, tmp_path / "mislabelled.npz")  # 85 inputs said to be format 2
    (tmp_path / "mislabelled.json").write_text(json.dumps({"format_version": 2}))
    with pytest.raises(ValueError, match="85 inputs"):
        tp.load_predictor(tmp_path / "mislabelled.npz")


def test_route_features_by_hand():
    # A straight route along +x from (0, 0) to (15, 0); vessel at (1, 1) heading +y (body x = world y).
    path = np.stack([np.arange(0, 15.5, 0.5), np.zeros(31)], axis=-1)
    path = np.concatenate([path, np.repeat(path[-1:], 9, axis=0)])[None]  # padded to 40 points
    state = jnp.asarray([[1.0, 1.0, np.pi / 2, 1.0, 0.0, 0.0]])
    f = np.asarray(tp.route_features(state, jnp.asarray(path), jnp.asarray([True])))
    assert f.shape == (1, tp.ROUTE_DIM) and f[0, -1] == 1.0
    world = np.minimum(1.0 + np.asarray(tp.ROUTE_AHEAD), 15.0)  # beyond the nearest point (1, 0), clamped
    body = f[0, :-1].reshape(-1, 2)
    np.testing.assert_allclose(body[:, 0], -1.0, atol=1e-5)  # world y = 0 is 1 m behind (body x)
    np.testing.assert_allclose(body[:, 1], -(world - 1.0), atol=1e-4)  # world +x is to starboard (body -y)
    unknown = np.asarray(tp.route_features(state, jnp.asarray(path), jnp.asarray([False])))
    np.testing.assert_array_equal(unknown, 0.0)
    np.testing.assert_array_equal(np.asarray(tp.route_features(state)), 0.0)
    full = tp.features(straight_history(1.0, 1.0, np.pi / 2, 1.0), load_canal().distance_field, path, None)
    assert full.shape == (1, tp.FEATURE_DIM) and float(full[0, -1 - tp.NEIGHBOUR_DIM]) == 1.0


def test_neighbour_features_by_hand():
    # The vessel at (1, 1) heading +y (body x = world y) at 1 m/s; others: 5 m ahead moving +x at 2 m/s,
    # 3 m to its starboard at rest, one 25 m away (out of range), one NaN, one not present.
    me = jnp.asarray([[1.0, 1.0, np.pi / 2, 1.0, 0.0, 0.0]])
    others = jnp.asarray([[[1.0, 6.0, 0.0, 2.0, 0.0, 0.0], [4.0, 1.0, 0.3, 0.0, 0.0, 0.0],
                           [1.0, 26.0, 0.0, 0.0, 0.0, 0.0], [np.nan] * 6, [1.0, 2.0, 0.0, 0.0, 0.0, 0.0]]])
    present = jnp.asarray([[True, True, True, True, False]])
    f = np.asarray(tp.neighbour_features(me, others, present)).reshape(tp.NEIGHBOURS, 5)
    # Nearest first: the one to starboard (3 m: body (0, -3), relative velocity = -mine = body (-1, 0)),
    # then the one ahead (body (5, 0); world velocity (2, 0) - (0, 1) = (2, -1) -> body (-1, -2)).
    np.testing.assert_allclose(f[0], [0.0, -3.0, -1.0, 0.0, 1.0], atol=1e-5)
    np.testing.assert_allclose(f[1], [5.0, 0.0, -1.0, -2.0, 1.0], atol=1e-5)
    np.testing.assert_array_equal(f[2], 0.0)  # out of range, NaN and absent ones fill no slot
    np.testing.assert_array_equal(np.asarray(tp.neighbour_features(me)), 0.0)
    one = np.asarray(tp.neighbour_features(me, others[:, :1])).reshape(tp.NEIGHBOURS, 5)  # fewer than 3 seen
    np.testing.assert_allclose(one[0], f[1], atol=1e-5)
    np.testing.assert_array_equal(one[1:], 0.0)
    # The order the others come in does not matter.
    flipped = np.asarray(tp.neighbour_features(me, others[:, ::-1], present[:, ::-1]))
    np.testing.assert_allclose(flipped, f.reshape(1, -1), atol=1e-6)


def test_scene_neighbours_give_each_vessel_all_the_others(predictor, field):
    history = jnp.concatenate([straight_history(58.0, 50.0, 0.0, 1.2), straight_history(68.0, 50.0, np.pi, 1.0),
                               straight_history(68.0, 25.0, np.pi / 2, 1.0)], axis=1)
    others, present = tp.scene_neighbours(history[-1])
    assert others.shape == (3, 2, 6) and bool(present.all())
    np.testing.assert_array_equal(np.asarray(others[0]), np.asarray(history[-1, 1:]))
    np.testing.assert_array_equal(np.asarray(others[1]), np.asarray(history[-1, ::2]))
    alone = predictor.predict(history, field)
    seen = predictor.predict(history, field, None, None, others, present)
    hidden = predictor.predict(history, field, None, None, others, jnp.zeros_like(present))
    np.testing.assert_allclose(np.asarray(hidden), np.asarray(alone), atol=1e-5)  # hidden = none given
    assert np.isfinite(np.asarray(seen)).all() and not np.allclose(np.asarray(seen), np.asarray(alone))


def test_predictions_on_simulated_vessels_are_finite_and_physically_plausible(predictor, field, tiny_trajectories):
    windows = training.make_windows(tiny_trajectories)
    pick = np.arange(0, windows.history.shape[1], 7)
    history = jnp.asarray(windows.history[:, pick])
    routes = jnp.asarray(tiny_trajectories.routes[windows.index[pick]])
    current = np.asarray(history[-1, :, :2])
    for pred in (predictor.predict(history, field), predictor.predict(history, field, routes),
                 predictor.predict(history, field, routes, jnp.arange(len(pick)) % 2 == 0)):
        pred = np.asarray(pred)
        assert pred.shape == (len(pick), tp.N_OUT, 2) and np.isfinite(pred).all()
        # Speeds implied by the predicted points stay below 3 m/s (the vessel's top speed is 2 m/s),
        # and the first point (0.5 s) is near the current position.
        steps = np.linalg.norm(np.diff(np.concatenate([current[:, None], pred], axis=1), axis=1), axis=-1)
        assert steps.max() / tp.OUT_DT < 3.0 and steps[:, 0].max() < 1.5
        # And it predicts better than constant velocity on these (unseen) vessels.
        error = np.linalg.norm(pred - windows.future[pick], axis=-1).mean()
        baseline = np.linalg.norm(np.asarray(tp.constant_velocity(history)) - windows.future[pick], axis=-1).mean()
        assert error < baseline


def test_without_routes_the_old_call_and_unknown_routes_agree(predictor, field, canal):
    history = straight_history(58.0, 50.0, 0.0, 1.2, count=2)
    routes = jnp.asarray(np.stack([padded_path(canal, (40.0, 50.0), (120.0, 50.0))] * 2))
    a = predictor.predict(history, field)
    b = predictor.predict(history, field, routes, jnp.asarray([False, False]))
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5)
    nan_routes = jnp.full_like(routes, jnp.nan)  # unknown routes' rows are ignored, even NaN
    np.testing.assert_allclose(np.asarray(predictor.predict(history, field, nan_routes, jnp.asarray([False, False]))),
                               np.asarray(a), atol=1e-5)


def test_a_vessel_at_rest_mid_canal_stays_nearly_put_at_first(predictor, field):
    history = jnp.concatenate([straight_history(100.0, 50.0, 0.0, 0.0), straight_history(68.0, 25.0, np.pi / 2, 0.0),
                               straight_history(45.0, 50.0, np.pi, 0.0)], axis=1)
    pred = np.asarray(predictor.predict(history, field))
    moved = np.linalg.norm(pred - np.asarray(history[-1, :, None, :2]), axis=-1)
    # From rest the tracker needs ~2.5 s to reach cruise speed: < 0.3 m in the first second, < 1 m in two.
    assert moved[:, 1].max() < 0.3 and moved[:, 3].max() < 1.0


@pytest.mark.parametrize("x, psi", [(90.0, 0.0), (50.0, np.pi)])
def test_a_vessel_cruising_along_the_main_canal_keeps_going_straight(predictor, field, x, psi):
    history = straight_history(x, 50.0, psi, 1.5)
    pred = np.asarray(predictor.predict(history, field))[0]
    ahead = np.array([np.cos(psi), np.sin(psi)])
    first_second = pred[1] - np.array([x, 50.0])  # t = 1 s
    np.testing.assert_allclose(first_second @ ahead, 1.5, atol=0.15)
    assert abs(first_second @ np.array([-ahead[1], ahead[0]])) < 0.15
    # Still heading the same way after 5 s, and still in the main canal.
    assert (pred[9] - np.array([x, 50.0])) @ ahead > 4.0 and np.all(np.abs(pred[:10, 1] - 50.0) < 3.0)


def _distance_to_path(points, path):
    return np.linalg.norm(points[:, None] - path[None], axis=-1).min(axis=1)


@pytest.mark.parametrize("x, psi, speed", [(62.0, 0.0, 1.2), (63.0, 0.0, 1.0), (74.0, np.pi, 1.2)])
def test_it_follows_the_route_it_is_given_at_the_junction(predictor, field, canal, x, psi, speed):
    # A vessel in the main canal heading for the junction (68, 50): one route goes on along the main
    # canal, the other turns into the south branch. Same history, different routes.
    start = (x, 50.0)
    on = padded_path(canal, start, (120.0, 50.0) if psi == 0.0 else (15.0, 50.0))
    south = padded_path(canal, start, (68.0, 10.0))
    history = straight_history(x, 50.0, psi, speed, count=2)
    pred = np.asarray(predictor.predict(history, field, jnp.asarray(np.stack([on, south]))))
    end_on, end_south = pred[0, -4:], pred[1, -4:]  # the last 2 s
    assert _distance_to_path(end_on, on).mean() < _distance_to_path(end_on, south).mean()
    assert _distance_to_path(end_south, south).mean() < _distance_to_path(end_south, on).mean()
    assert pred[1, -1, 1] < 50.0 - 3.0  # into the south branch
    assert np.linalg.norm(pred[0, -1] - pred[1, -1]) > 3.0


def test_predict_is_jittable_and_vmappable(predictor, field, canal, tiny_trajectories):
    windows = training.make_windows(tiny_trajectories)
    history = jnp.asarray(windows.history[:, :8])
    routes = jnp.asarray(tiny_trajectories.routes[windows.index[:8]])
    known = jnp.arange(8) % 3 != 0
    jitted = jax.jit(lambda p, h, r, k: p.predict(h, field, r, k))(predictor, history, routes, known)
    batched = jax.jit(jax.vmap(lambda h, r, k: predictor.predict(h, field, r, k), in_axes=(1, 0, 0)))(
        history.reshape(tp.HISTORY, 4, 2, 6), routes.reshape(4, 2, *routes.shape[1:]), known.reshape(4, 2))
    np.testing.assert_allclose(np.asarray(batched).reshape(8, tp.N_OUT, 2), np.asarray(jitted), atol=1e-4)
    one = jax.jit(lambda h, r, k: predictor.predict(h, field, r, k))(history[:, :1], routes[:1], known[:1])
    np.testing.assert_allclose(np.asarray(one)[0], np.asarray(jitted)[0], atol=1e-4)
    assert jitted.dtype == jnp.float32


def test_predict_at_control_rate_interpolates_by_hand():
    # One vessel at (1, 1); the prediction: (1 + 2k, 1) at t = 0.5 k for k = 1..20, except (1, 3) at 0.5 s.
    pred = np.stack([1.0 + 2.0 * np.arange(1, tp.N_OUT + 1), np.ones(tp.N_OUT)], axis=-1)[None]
    pred[0, 0] = [1.0, 3.0]
    out = np.asarray(tp.predict_at_control_rate(jnp.asarray(pred), jnp.asarray([[1.0, 1.0]]), steps=7))
    assert out.shape == (1, 8, 2)
    np.testing.assert_allclose(out[0, 0], [1.0, 1.0])  # t = 0: the current position
    np.testing.assert_allclose(out[0, 2], [1.0, 1.8], atol=1e-5)  # t = 0.2 s: 40 % of the way to (1, 3)
    np.testing.assert_allclose(out[0, 5], [1.0, 3.0], atol=1e-5)  # t = 0.5 s: the first point
    np.testing.assert_allclose(out[0, 7], [2.6, 2.2], atol=1e-5)  # t = 0.7 s: 40 % from (1, 3) to (5, 1)
    long = np.asarray(tp.predict_at_control_rate(jnp.asarray(pred), jnp.asarray([[1.0, 1.0]]), steps=120))
    np.testing.assert_allclose(long[0, 100:], np.repeat(pred[0, -1:], 21, axis=0))  # held beyond 10 s


def test_generated_trajectories_stay_in_water(canal, tiny_trajectories):
    states = tiny_trajectories.states
    assert states.shape == (TINY - tiny_trajectories.dropped, training.DURATION_STEPS + 1, 6)
    assert canal.in_water(states[..., :2].reshape(-1, 2)).all()
    assert tiny_trajectories.dropped <= 1
    # They move: every vessel covers at least 10 m (routes are >= 15 m), at no more than the top speed.
    travelled = np.linalg.norm(np.diff(states[..., :2], axis=1), axis=-1)
    assert travelled.sum(axis=1).min() > 10.0 and travelled.max() <= 2.05 * roboat.DT
    # Their routes are the centre-line global paths from near the start to the goal's branch.
    routes = tiny_trajectories.routes
    assert routes.shape[0] == states.shape[0] and np.isfinite(routes).all()
    assert np.linalg.norm(routes[:, 0] - states[:, 0, :2], axis=-1).max() < 3.0  # lanes: <= 2.5 m to starboard


def test_planner_windows_stop_where_the_episode_stops_and_split_by_episode():
    # Three fake "episodes" of two vessels moving at 1 m/s along +x, of 150, 300 and 300 real states
    # (padded with the last state to 401), the second vessel of episode 0 cut at 130 states.
    total, lengths = 401, np.array([150, 150, 300, 300, 300, 130])
    states = np.zeros((6, total, 6), np.float32)
    t = np.arange(total) * roboat.DT
    states[:, :, 0] = np.minimum(t, (lengths[:, None] - 1) * roboat.DT)
    states[:, :, 3] = 1.0
    trajs = training.Trajectories(states, np.zeros((6, 2), np.float32), np.full(6, total, np.int32), 0,
                                  np.zeros((6, 10, 2), np.float32), lengths.astype(np.int32),
                                  np.array([0, 0, 1, 1, 2, 0], np.int32))
    w = training.make_windows(trajs, stride=2)
    span = training.STEPS_PER_OUT * tp.N_OUT
    for n, length in enumerate(lengths):
        rows = w.index == n
        assert rows.sum() == len(range(tp.HISTORY - 1, length - span, 2))
    # Every window is real motion (x = t exactly): no padding beyond the record.
    np.testing.assert_allclose(np.diff(w.future[..., 0], axis=1), tp.OUT_DT, atol=1e-5)
    # Each window carries the other vessels of its episode, present while inside their own record.
    assert w.others.shape == (len(w.future), 2, 6) and w.present.shape == (len(w.future), 2)
    current = w.history[-1]
    for i in np.flatnonzero(w.index == 0)[::10]:
        step = int(round(current[i, 0] / roboat.DT))  # x = t on this row
        np.testing.assert_array_equal(w.present[i], [True, step < 130])
        np.testing.assert_allclose(w.others[i, 0], states[1, step], atol=1e-6)
    assert not w.present[w.index == 4].any()  # episode 2 has one vessel
    train, val = training.split_trajectories(jax.random.PRNGKey(0), trajs, 0.34)
    assert len(np.unique(val.group)) == 1 and not set(val.group) & set(train.group)
    assert len(train.states) + len(val.states) == 6


def test_only_goal_directed_planner_episodes_are_kept(monkeypatch, canal):
    # Fake episodes: odd seeds end with every vessel at its goal, even ones with one vessel short of it.
    from biased_mppi.paper.scenarios.canal import NUM_AGENTS, NUM_STEPS, PATH_POINTS

    class Layout(NamedTuple):
        goals: np.ndarray
        paths: np.ndarray

    starts = np.array([[60.0, 50.0], [90.0, 50.0], [68.0, 30.0], [100.0, 50.0]], np.float32)
    goals = starts + np.array([[5.0, 0.0], [-5.0, 0.0], [0.0, 5.0], [5.0, 0.0]], np.float32)

    def run(seed):
        steps = 60
        x = starts[None] + np.linspace(0.0, 1.0, steps + 1)[:, None, None] * (goals - starts)[None]
        if seed % 2 == 0:
            x[:, 3] = starts[3]
        states = np.zeros((steps + 1, NUM_AGENTS, 6), np.float32)
        states[..., :2] = x
        return SimpleNamespace(states=states.reshape(steps + 1, -1),
                               layout=Layout(goals, np.zeros((NUM_AGENTS, PATH_POINTS, 2), np.float32)))

    monkeypatch.setattr(training, "_episode_runners", lambda config: {m: run for m in config.methods})
    config = training.PlannerConfig(episodes=3, seed_base=0, seed_stride=0)
    trajs = training.generate_planner_trajectories(3, config, canal=canal)
    assert trajs.skipped == 3 and sorted(set(trajs.group)) == [1, 3, 5] and len(trajs.states) == 3 * NUM_AGENTS
    assert trajs.states.shape[1] == NUM_STEPS + 1 and (trajs.arrival < NUM_STEPS + 1).all()
    capped = training.generate_planner_trajectories(3, config._replace(max_tries=1), canal=canal)
    assert capped.skipped == 2 and sorted(set(capped.group)) == [1]
    every = training.generate_planner_trajectories(3, config._replace(goal_directed=False), canal=canal)
    assert every.skipped == 0 and sorted(set(every.group)) == [0, 1, 2]


@pytest.mark.integration
def test_tiny_training_runs_end_to_end_deterministically(tmp_path):
    meta = training.train(tmp_path / "a", trajectories=TINY, steps=40, seed=3, planner_episodes=0)
    for suffix in (".npz", ".json"):
        assert (tmp_path / "a" / tp.DEFAULT_WEIGHTS).with_suffix(suffix).exists()
    assert meta["losses"]["final_train"] < meta["losses"]["initial_train"]
    written = json.loads((tmp_path / "a" / "vessel_predictor.json").read_text())
    assert written["seed"] == 3 and written["format_version"] == tp.FORMAT_VERSION
    assert written["features"]["dim"] == tp.FEATURE_DIM and written["counts"]["planner_episodes"] == 0
    assert set(written["evaluation"]["tracker"]) >= {"route_known", "route_unknown", "constant_velocity", "mean_speed"}
    # The same run through the command line (same seed) writes the same weights.
    res = CliRunner().invoke(app, ["train-predictor", "--out", str(tmp_path / "b.npz"), "--trajectories", str(TINY),
                                   "--steps", "40", "--seed", "3", "--planner-episodes", "0"])
    assert res.exit_code == 0, res.output
    assert "constant velocity" in res.output and "route unknown" in res.output
    a, b = np.load(tmp_path / "a" / "vessel_predictor.npz"), np.load(tmp_path / "b.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k])
    loaded = tp.load_predictor(tmp_path / "b.npz")
    assert np.isfinite(np.asarray(loaded.predict(straight_history(90.0, 50.0, 0.0, 1.0), load_canal().distance_field))).all()
