"""The pieces every scenario shares (``scenarios.base``) and the vessel scenarios' base
(``vessel_base.VesselScenario``): what ``describe()`` records of a planner, and the option names and
defaults that results headers refer to."""

from types import SimpleNamespace

from biased_mppi.core import EtaBand, MPPIConfig
from biased_mppi.experiments.contract import option_defaults
from biased_mppi.paper.scenarios.base import SingleAgentOptions, planner_settings
from biased_mppi.paper.scenarios.canal import CanalScenario
from biased_mppi.paper.scenarios.crossing import CrossingScenario
from biased_mppi.paper.scenarios.qube import QubeScenario
from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario
from biased_mppi.paper.scenarios.vessel_base import VesselScenario


def test_planner_settings_reads_the_config_and_puts_a_scenarios_entries_before_the_ancillary():
    cfg = MPPIConfig(horizon=7, num_samples=9, state_dim=4, control_dim=4, noise_cov=(6.0, 0.5, 6.0, 0.5),
                     temperature=0.3, temperature_rule=EtaBand(2.0, 5.0))
    ctrl = SimpleNamespace(config=cfg, source_names=("go-slow", "plan", "gaussian"), num_ancillary=1)
    settings = planner_settings(ctrl, 2, sampling="joint")
    assert list(settings) == ["horizon", "K", "noise_cov", "temperature0", "eta", "weighting", "sampling",
                              "ancillary"]
    assert settings == {"horizon": 7, "K": 9, "noise_cov": [6.0, 0.5], "temperature0": 0.3, "eta": [2.0, 5.0],
                        "weighting": "biased", "sampling": "joint", "ancillary": ["go-slow"]}
    assert planner_settings(ctrl)["noise_cov"] == [6.0, 0.5, 6.0, 0.5]  # without a block: the whole diagonal


def test_mppi_config_is_made_from_the_options():
    options = SingleAgentOptions(num_steps=10, horizon=20, noise_cov=0.3, eta_min=1.5, eta_max=3.0, temperature=0.5)
    cfg = options.mppi_config(12, state_dim=2, control_dim=1)
    assert (cfg.horizon, cfg.num_samples, cfg.noise_cov, cfg.temperature) == (20, 12, 0.3, 0.5)
    assert (cfg.temperature_rule.eta_min, cfg.temperature_rule.eta_max) == (1.5, 3.0)


def test_the_shared_bases_keep_every_options_name_and_default():
    # results headers hold options by name; a default moved into a base must stay what it was
    assert option_defaults(QubeScenario) == {
        "num_steps": 250, "horizon": 50, "noise_cov": 0.5, "eta_min": 2.0, "eta_max": 5.0, "temperature": 0.1,
        "name": "pendulum", "methods": ["biased", "mppi", "switching"]}
    assert option_defaults(ThrownBoxScenario) == {
        "num_steps": 100, "horizon": 50, "noise_cov": 0.5, "eta_min": 5.0, "eta_max": 10.0, "temperature": 0.1,
        "sampling": "white", "loop": "in-process", "rate_hz": 10.0, "mocap_hz": 100.0, "pose_noise": 0.0,
        "watchdog_s": 0.3, "name": "thrown-box", "methods": ["biased", "mppi"]}
    vessel = {"horizon": 100, "eta_min": 5.0, "eta_max": 10.0, "temperature": 10.0, "chunk": 50, "lookahead": 20.0,
              "sampling": "knots10", "costs": "hulls", "stages": "two-stage", "tracker_start": "motion",
              "planners": "unrolled"}
    assert option_defaults(CrossingScenario) == {**vessel, "num_steps": 300, "coriolis": False, "name": "crossing",
                                                 "methods": ["biased", "ia-mppi"]}
    assert option_defaults(CanalScenario) == {**vessel, "num_steps": 1200, "learned": True, "predictor": "v3",
                                              "map_name": "herengracht_standin", "name": "canal",
                                              "methods": ["biased", "ia-mppi", "biased-no-learned"]}
    assert issubclass(CrossingScenario, VesselScenario) and issubclass(CanalScenario, VesselScenario)
    assert (CrossingScenario.num_agents, CanalScenario.num_agents) == (2, 4)
