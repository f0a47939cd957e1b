"""The campaign duration estimate: interpolation of the measured run seconds, workers, compilation,
rendering, the machine scale; and the shipped table covers every experiment and method."""

import math

import pytest

from biased_mppi.paper import durations
from biased_mppi.paper.registry import EXPERIMENTS

TABLE = {
    "probe_seconds": 0.01,
    "experiments": {
        "toy": {"runs": {"a": {"100": 2.0, "300": 6.0}, "b": {"100": 1.0}}, "compile_seconds": 5.0,
                "render_seconds": 10.0},
    },
}


def test_run_seconds_interpolate_in_k_and_scale_beyond():
    assert durations.run_seconds(TABLE, "toy", "a", 100) == 2.0
    assert durations.run_seconds(TABLE, "toy", "a", 200) == pytest.approx(4.0)
    assert durations.run_seconds(TABLE, "toy", "a", 50) == 2.0  # below the smallest: the smallest's
    assert durations.run_seconds(TABLE, "toy", "a", 600) == pytest.approx(12.0)  # proportional beyond
    assert durations.run_seconds(TABLE, "toy", "b", None) == 1.0
    with pytest.raises(KeyError):
        durations.run_seconds(TABLE, "toy", "c", 100)


def test_estimate_sums_runs_over_workers_plus_compilation_and_rendering(monkeypatch):
    monkeypatch.setattr(durations.os, "cpu_count", lambda: 2)
    runs = [("a", 100)] * 4 + [("a", 300)] * 2  # 8 + 12 = 20 s of runs, two cells
    one = durations.estimate({"toy": runs}, {"toy": 1}, scale=1.0, table=TABLE)
    # rendering: the figures (10 s, no replay measured in it) and one replayed run of "a" at K = 300 (6 s)
    assert one["toy"] == pytest.approx(20.0 + 2 * 5.0 + 10.0 + 6.0)
    two = durations.estimate({"toy": runs}, {"toy": 4}, scale=2.0, table=TABLE)  # capped at 2 cores
    assert two["toy"] == pytest.approx(2.0 * (20.0 / 2 + 2 * 5.0 + 10.0 + 6.0))
    assert two.total == two["toy"] and two.scale == 2.0
    none = durations.estimate({"toy": [], "unknown": [("a", 1)]}, {}, scale=1.0, table=TABLE)
    assert none["toy"] == 0.0 and math.isnan(none["unknown"]) and none.total == 0.0


def test_estimate_counts_start_up_and_each_methods_setup_once_and_scales_steps(monkeypatch):
    monkeypatch.setattr(durations.os, "cpu_count", lambda: 2)
    toy = {**TABLE["experiments"]["toy"], "start_seconds": 3.0, "setup_seconds": {"a": 7.0, "b": 0.5},
           "options": {"num_steps": 100}}
    table = {"probe_seconds": 0.01, "experiments": {"toy": toy}}
    runs = [("a", 100)] * 4 + [("a", 300)] * 2  # only "a": its setup, not "b"'s
    base = durations.estimate({"toy": runs}, {"toy": 2}, scale=1.0, table=table)
    # runs over 2 workers, start-up once, a's setup once, 2 cells compiled, figures + a's replay at K = 300
    assert base["toy"] == pytest.approx(20.0 / 2 + 3.0 + 7.0 + 2 * 5.0 + 10.0 + 6.0)
    assert durations.estimate({"toy": runs}, {"toy": 2}, scale=1.0, table=table,
                              options={"toy": {"num_steps": 100}})["toy"] == pytest.approx(base["toy"])
    longer = durations.estimate({"toy": runs}, {"toy": 2}, scale=3.0, table=table,
                                options={"toy": {"num_steps": 400}})  # runs and replays 4x as long
    assert longer["toy"] == pytest.approx(3.0 * (4 * 20.0 / 2 + 3.0 + 7.0 + 2 * 5.0 + 10.0 + 4 * 6.0))
    assert durations.steps_factor(TABLE, "toy", {"num_steps": 400}) == 1.0  # the table says nothing of steps


def test_render_seconds_replace_the_measured_replays_with_those_at_the_largest_k():
    table = {"experiments": {"toy": {**TABLE["experiments"]["toy"], "render_seconds": 30.0, "render_k": 300}}}
    # measured 30 s at K = 300, of which 6 s replaying "a": 24 s of figures; at K = 100, "a" replays in 2 s
    assert durations.render_seconds(table, "toy", [("a", 100)]) == pytest.approx(24.0 + 2.0)
    # with "b" too: its replay at K = 300 (3 s, proportional beyond its K = 100) was also in the 30 s
    assert durations.render_seconds(table, "toy", [("a", 100), ("b", 100)]) == pytest.approx(30.0 - 9.0 + 2.0 + 1.0)


def test_the_shipped_table_covers_every_experiment_and_method_of_the_full_preset():
    table = durations.load_table()
    assert table["probe_seconds"] > 0
    for name, experiment in EXPERIMENTS.items():
        entry = table["experiments"][name]
        for method in experiment.methods:
            for k in experiment.presets["full"].samples:
                assert durations.run_seconds(table, name, method, k) > 0, (name, method, k)
        assert entry["render_seconds"] > 0
        assert entry["start_seconds"] > 0 and set(entry["setup_seconds"]) >= set(experiment.methods), name
