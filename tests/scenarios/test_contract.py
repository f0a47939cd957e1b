"""The scenario contract (``experiments.contract.Scenario``) on the four experiments: ``check`` agrees with
the controllers, ``describe`` reads the controller that runs, the records carry what ``metrics`` needs."""

import json

import numpy as np
import pytest

from biased_mppi.ancillary import vessels
from biased_mppi.experiments.contract import make_runner
from biased_mppi.paper.scenarios.canal import ABLATION, CanalScenario
from biased_mppi.paper.scenarios.crossing import CrossingScenario
from biased_mppi.paper.scenarios.qube import QubeScenario
from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario
from biased_mppi.paper.scenarios.vessel_base import ancillary_recipe

# one instance each: the ancillary controllers are designed once per scenario
SCENARIOS = {"pendulum": QubeScenario(), "thrown-box": ThrownBoxScenario(), "crossing": CrossingScenario(),
             "crossing-joint": CrossingScenario(stages="joint"), "canal": CanalScenario(),
             "canal-no-learned": CanalScenario(learned=False)}
J = {"pendulum": {"biased": 3, "mppi": 0}, "thrown-box": {"biased": 1, "mppi": 0},
     "crossing": {"biased": 4, "ia-mppi": 0}, "crossing-joint": {"biased": 4, "ia-mppi": 0},
     "canal": {"biased": 5, "ia-mppi": 0, ABLATION: 4}, "canal-no-learned": {"biased": 4, "ia-mppi": 0, ABLATION: 4}}


def _builds(scenario, method, k) -> bool:
    try:
        scenario.controller(method, k)
    except (ValueError, TypeError):
        return False
    return True


def _passes(scenario, method, k) -> bool:
    try:
        scenario.check(method, k)
    except ValueError as err:
        assert "\n" not in str(err) and str(err).startswith(scenario.name + ": ")
        return False
    return True


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_check_passes_exactly_when_the_controller_builds(name):
    sc = SCENARIOS[name]
    for method in [m for m in sc.methods if sc.uses_samples(m)]:
        j = J[name][method]
        for k in (None, 0, 1, j, j + 1, j + 2, 16, 2.5, True):
            assert _passes(sc, method, k) == _builds(sc, method, k), (method, k)
        assert _passes(sc, method, j + 1) and not _passes(sc, method, j) or j == 0
        assert len(sc.ancillary(method)) == j


def test_check_says_what_to_fix_in_one_line():
    sc = SCENARIOS["pendulum"]
    with pytest.raises(ValueError) as err:
        sc.check("biased", 2)
    assert str(err.value) == "pendulum: biased needs K >= 4 (3 ancillary samples + 1 for the plan); got K = 2"
    with pytest.raises(ValueError) as err:
        sc.check("biassed", 16)
    assert str(err.value) == "pendulum: unknown method 'biassed'; choose from ['biased', 'mppi', 'switching']"
    with pytest.raises(ValueError, match="integer K >= 1"):
        SCENARIOS["crossing"].check("ia-mppi", None)
    sc.check("switching", None)  # no sampling: K does not apply


def _expected(ctrl) -> dict:
    cfg = ctrl.config
    return {"horizon": cfg.horizon, "K": cfg.num_samples, "temperature0": cfg.temperature,
            "eta": [cfg.temperature_rule.eta_min, cfg.temperature_rule.eta_max],
            "ancillary": list(ctrl.source_names[: ctrl.num_ancillary])}


CHANGED = [
    (QubeScenario(horizon=20, noise_cov=0.3, eta_min=1.5, eta_max=3.0, temperature=0.5), "biased", 8),
    (ThrownBoxScenario(horizon=30, eta_min=2.0, eta_max=4.0, temperature=0.2, sampling="knots"), "biased", 5),
    (CrossingScenario(horizon=30, eta_min=2.0, eta_max=8.0, temperature=5.0, stages="joint"), "biased", 9),
    (CanalScenario(horizon=20, eta_min=3.0, eta_max=6.0, temperature=2.0, learned=False), ABLATION, 7),
]


@pytest.mark.parametrize("scenario, method, k", CHANGED)
def test_describe_reads_the_controller_that_runs(scenario, method, k):
    ctrl, _ = scenario.episode_fn(method, k)
    assert ctrl is scenario._controller(method, k)  # describe reads the very controller that runs
    d = scenario.describe(method, k)
    assert {key: d[key] for key in _expected(ctrl)} == _expected(ctrl)
    assert d["horizon"] == scenario.horizon and d["K"] == k and d["eta"] == [scenario.eta_min, scenario.eta_max]
    assert d["temperature0"] == scenario.temperature and len(d["ancillary"]) == ctrl.num_ancillary > 0
    json.dumps(d)  # a results row's settings


def test_the_vessel_settings_follow_the_options():
    joint = CrossingScenario(stages="joint", costs="authors", coriolis=True, sampling="white").describe("biased", 16)
    ctrl = CrossingScenario(stages="joint", costs="authors", coriolis=True, sampling="white")._controller("biased", 16)
    assert joint["sampling"] == "joint" and joint["coriolis"] is True and joint["noise_cov"] == [6.0, 6.0, 0.12, 0.12]
    assert joint["weights"]["collision"] == 100.0 and joint["geometry"]["goal_clip"] == 3.0
    assert joint["noise"] == {"preset": "white", "sampler": repr(ctrl.config.sampler), "plan_filter": "None"}
    two = CanalScenario().describe("biased", 16)
    assert two["sampling"] == "two-stage" and two["coriolis"] is False and "predictor" in two
    assert two["ancillary"] == ["go_slow", "go_fast", "braking", "go_to_goal", "learned"]
    assert "predictor" not in CanalScenario().describe(ABLATION, 16)
    # The weights are named by their digest: the Table II rerun's (v3) by default, v2 when asked for.
    from biased_mppi.predictors import trajectory

    assert two["predictor"] == trajectory.weights_digest("v3")
    assert CanalScenario(predictor="v2").describe("biased", 16)["predictor"] == trajectory.weights_digest("v2")
    with pytest.raises(ValueError, match="predictor must be one of"):
        CanalScenario(predictor="v9")


def test_the_vessel_ancillary_recipe_builds_the_papers_four():
    for stages, reference in (("two-stage", vessels.agent_ancillaries()), ("joint", vessels.vessel_ancillaries(2))):
        built = [make() for make in ancillary_recipe(stages, 2)]
        assert [a.name for a in built] == [a.name for a in reference]
        assert [type(a) for a in built] == [type(a) for a in reference]
        learned = ancillary_recipe(stages, 2, learned=True)
        assert len(learned) == 5 and learned[-1]().name == "learned"


def test_the_generic_runner_gives_the_rows_of_a_record():
    sc = QubeScenario(num_steps=30)
    ctrl, run = sc.episode_fn("switching", None)
    record = run(0)
    assert ctrl is None and record.states.shape == (31, 4) and record.controller_states is None
    assert make_runner(sc, "switching", None)(0) == sc.metrics(record)
    assert sc.metrics(record)["fallbacks"] == 0 and np.isfinite(sc.metrics(record)["total_effort"])
    assert sc.describe("switching", None)["alpha_catch"] == 0.2
