"""The learned vessel-trajectory predictor: shipped weights, physically plausible predictions, the
control-rate interpolation, and a tiny end-to-end training run (deterministic, loss decreasing, data
in water)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.maps import load_canal
from biased_mppi.models import roboat
from biased_mppi.predictors import training
from biased_mppi.predictors import trajectory as tp

TINY = 12  # trajectories of the tiny runs (one compiled simulation shape for all of them)


@pytest.fixture(scope="module")
def field():
    return load_canal().distance_field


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


def test_shipped_predictor_loads_and_beats_constant_velocity(predictor):
    sizes = [w.shape for w, _ in predictor.params]
    assert sizes[0][0] == tp.FEATURE_DIM and sizes[-1][1] == tp.OUTPUT_DIM
    assert all(a.dtype == jnp.float32 for a in jax.tree.leaves(predictor))
    meta = tp.load_metadata()
    assert meta["history"] == tp.HISTORY and meta["n_out"] == tp.N_OUT
    model, baseline = meta["validation"]["model"], meta["validation"]["constant_velocity"]
    assert model["ade"] < baseline["ade"] and model["fde"] < baseline["fde"]
    assert tp.load_predictor() is predictor  # cached


def test_predictions_on_simulated_vessels_are_finite_and_physically_plausible(predictor, field, tiny_trajectories):
    windows = training.make_windows(tiny_trajectories)
    pick = np.arange(0, windows.history.shape[1], 7)
    history = jnp.asarray(windows.history[:, pick])
    pred = np.asarray(predictor.predict(history, field))
    assert pred.shape == (len(pick), tp.N_OUT, 2) and np.isfinite(pred).all()
    # The vessel's top speed is 2 m/s: no step of the prediction is faster than 2.2 m/s (+ 0.1 m).
    current = np.asarray(history[-1, :, :2])
    steps = np.linalg.norm(np.diff(np.concatenate([current[:, None], pred], axis=1), axis=1), axis=-1)
    assert steps.max() <= 2.2 * tp.OUT_DT + 0.1
    # And it predicts better than constant velocity on these (unseen) vessels.
    error = np.linalg.norm(pred - windows.future[pick], axis=-1).mean()
    baseline = np.linalg.norm(np.asarray(tp.constant_velocity(history)) - windows.future[pick], axis=-1).mean()
    assert error < baseline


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


def test_predict_is_jittable_and_vmappable(predictor, field, tiny_trajectories):
    windows = training.make_windows(tiny_trajectories)
    history = jnp.asarray(windows.history[:, :8])
    eager = predictor.predict(history, field)
    jitted = jax.jit(lambda p, h: p.predict(h, field))(predictor, history)
    np.testing.assert_allclose(np.asarray(jitted), np.asarray(eager), atol=1e-4)
    batched = jax.vmap(lambda h: predictor.predict(h, field), in_axes=1)(history.reshape(tp.HISTORY, 4, 2, 6))
    np.testing.assert_allclose(np.asarray(batched).reshape(8, tp.N_OUT, 2), np.asarray(eager), atol=1e-4)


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


def test_generated_trajectories_stay_in_water(tiny_trajectories):
    canal = load_canal()
    states = tiny_trajectories.states
    assert states.shape == (TINY - tiny_trajectories.dropped, training.DURATION_STEPS + 1, 6)
    assert canal.in_water(states[..., :2].reshape(-1, 2)).all()
    assert tiny_trajectories.dropped <= 1
    # They move: every vessel covers at least 10 m (routes are >= 15 m), at no more than the top speed.
    travelled = np.linalg.norm(np.diff(states[..., :2], axis=1), axis=-1)
    assert travelled.sum(axis=1).min() > 10.0 and travelled.max() <= 2.05 * roboat.DT


def test_tiny_training_runs_end_to_end_deterministically(tmp_path):
    meta = training.train(tmp_path / "a", trajectories=TINY, steps=40, seed=3)
    for suffix in (".npz", ".json"):
        assert (tmp_path / "a" / tp.DEFAULT_WEIGHTS).with_suffix(suffix).exists()
    assert meta["losses"]["final_train"] < meta["losses"]["initial_train"]
    assert json.loads((tmp_path / "a" / "vessel_predictor.json").read_text())["seed"] == 3
    # The same run through the command line (same seed) writes the same weights.
    res = CliRunner().invoke(app, ["train-predictor", "--out", str(tmp_path / "b.npz"), "--trajectories", str(TINY),
                                   "--steps", "40", "--seed", "3"])
    assert res.exit_code == 0, res.output
    assert "constant velocity" in res.output
    a, b = np.load(tmp_path / "a" / "vessel_predictor.npz"), np.load(tmp_path / "b.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k])
    loaded = tp.load_predictor(tmp_path / "b.npz")
    assert np.isfinite(np.asarray(loaded.predict(straight_history(90.0, 50.0, 0.0, 1.0), load_canal().distance_field))).all()
