"""``run_thrown_box``: throws run through the ROS 2 node and the simulator (separate processes, a random
ROS_DOMAIN_ID) into a results folder of the campaigns' format, one row per throw with the loop's
figures and the trajectory saved; it resumes without redoing finished throws, refuses to mix with
in-process settings, and ``report`` renders it."""

import json

import numpy as np
import pytest

from biased_mppi.experiments.campaign import SettingsMismatch, open_results
from biased_mppi.experiments.store import ResultsStore
from biased_mppi.paper.reproduce import render_folder
from biased_mppi.paper.ros.campaign import LOOP_METRICS, run_thrown_box, trajectory_path
from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario

pytestmark = [pytest.mark.xdist_group("ros-campaign"), pytest.mark.integration]  # ROS processes


def test_throws_over_ros_make_a_results_folder_that_resumes_and_renders(tmp_path):
    out = tmp_path / "ros-thrown-box"
    rows = run_thrown_box(out, runs=1, methods=("biased", "mppi"), num_samples=32, num_steps=15)
    assert [(r["method"], r["seed"]) for r in rows] == [("biased", 0), ("mppi", 0)]
    for r in rows:
        assert set(LOOP_METRICS) <= set(r) and r["cycles"] >= 15
        assert r["config"]["loop"] == {"kind": "ros2", "rate_hz": 10.0, "mocap_hz": 100.0, "pose_noise": 0.0,
                                       "watchdog_s": 0.3}
        assert isinstance(r["collision"], bool) and np.isfinite(r["min_clearance"])
        with np.load(trajectory_path(out, r["method"], 32, 0)) as f:
            assert f["states"].shape == (16, 3) and f["trajectory"].shape[1] == 4
            np.testing.assert_allclose(f["states"][0], [-5.0, 0.0, 0.0], atol=1e-9)
            assert f["states"][-1, 0] > -4.5  # it drove towards the goal
    store = ResultsStore(out / "results.jsonl", "thrown-box")
    assert store.header["options"]["loop"] == "ros2" and len(store.rows) == 2
    # Resumed: nothing left to run, nothing started.
    assert run_thrown_box(out, runs=1, methods=("biased", "mppi"), num_samples=32, num_steps=15) == []
    # One folder, one loop: an in-process campaign is refused there.
    scenario = ThrownBoxScenario(num_steps=15)
    with pytest.raises(SettingsMismatch, match="options"):
        open_results(out / "results.jsonl", scenario, ThrownBoxScenario, {"num_steps": 15})
    report, written = render_folder(out)
    assert {"table", "paths", "loop"} <= set(written["thrown-box"])
    table = (out / "table.md").read_text()
    assert "through ROS 2" in table and "missed deadlines" in table
    assert "paths.png" in report.read_text() and "loop.png" in report.read_text()
    json.loads((out / "results.jsonl").read_text().splitlines()[1])
