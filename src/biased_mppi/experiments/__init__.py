"""Experiments: campaigns of any scenario (method x K x seed), resumable results that never mix settings,
executors (the statistics and duration estimates of the paper's campaigns are in ``biased_mppi.paper``).

The scenario contract is ``contract.Scenario``; a campaign gets a scenario *factory* (its class) and
options, never a name, and knows nothing of the paper's experiments (``biased_mppi.paper`` does).
"""

from biased_mppi.experiments.campaign import CampaignInterrupted, SettingsMismatch, open_results, run_campaign
from biased_mppi.experiments.contract import RunSpec, Scenario, check_grid, grid, make_runner
from biased_mppi.experiments.executors import LocalExecutor, RayExecutor, make_executor
from biased_mppi.experiments.store import ResultsError, ResultsStore

__all__ = ["RunSpec", "Scenario", "grid", "check_grid", "make_runner", "run_campaign", "open_results",
           "CampaignInterrupted", "SettingsMismatch", "ResultsStore", "ResultsError", "LocalExecutor",
           "RayExecutor", "make_executor"]
