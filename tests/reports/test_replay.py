"""The replayed runs beside a folder's figures are reused only while they are of the run the figures ask
for: the same seed, K and the settings its results row records (``replay_key``)."""

import numpy as np

from biased_mppi.paper.reports.replay import REPLAY_FILE, replay_key, replayed_runs, save_replays

ROWS = [{"method": "biased", "K": 200, "seed": 3, "config": {"predictor": "aaa"}},
        {"method": "ia-mppi", "K": 200, "seed": 3, "config": {}}]


def _runner(calls):
    def run(method):
        calls.append(method)
        return {"method": method, "seed": 3, "K": 200, "states": np.arange(4.0) + len(calls)}

    return run


def test_a_replay_is_reused_while_its_run_is_the_one_asked_for(tmp_path):
    keys = {m: replay_key(ROWS, m, 200, 3) for m in ("biased", "ia-mppi")}
    assert all(len(k) == 12 for k in keys.values()) and replay_key(ROWS, "biased", 50, 3) is None
    calls = []
    runs, replayed = replayed_runs(tmp_path, ["biased", "ia-mppi"], _runner(calls), ["states"], keys=keys)
    assert replayed and calls == ["biased", "ia-mppi"] and (tmp_path / REPLAY_FILE).is_file()
    again, replayed = replayed_runs(tmp_path, ["biased", "ia-mppi"], _runner(calls), ["states"], keys=keys)
    assert not replayed and calls == ["biased", "ia-mppi"]
    np.testing.assert_array_equal(again[0]["states"], runs[0]["states"])
    # The same seed and K run with other settings (say, other predictor weights): replayed again.
    changed = [{**ROWS[0], "config": {"predictor": "bbb"}}, ROWS[1]]
    new_keys = {m: replay_key(changed, m, 200, 3) for m in ("biased", "ia-mppi")}
    assert new_keys["biased"] != keys["biased"] and new_keys["ia-mppi"] == keys["ia-mppi"]
    _, replayed = replayed_runs(tmp_path, ["biased", "ia-mppi"], _runner(calls), ["states"], keys=new_keys)
    assert replayed and len(calls) == 4


def test_a_replay_file_without_keys_is_reused_and_none_is_made_without_leave(tmp_path):
    # Files written before the keys existed (the committed folders') are reused as they are.
    save_replays(tmp_path / REPLAY_FILE, [{"method": "biased", "seed": 0, "K": 50, "states": np.zeros(2)}], ["states"])
    calls = []
    runs, replayed = replayed_runs(tmp_path, ["biased"], _runner(calls), ["states"],
                                   keys={"biased": replay_key(ROWS, "biased", 200, 3)})
    assert not replayed and not calls and runs[0]["seed"] == 0
    assert replayed_runs(tmp_path / "none", ["biased"], _runner(calls), ["states"], replay=False) == (None, False)
