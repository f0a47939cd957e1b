"""Experiments: campaigns of scenario x method x K x seed, resumable results, summaries.

Layering: experiments import scenarios and core, never plotting or the CLI.
"""

from biased_mppi.experiments.campaign import RunSpec, grid, run_campaign
from biased_mppi.experiments.executors import LocalExecutor, RayExecutor, make_executor
from biased_mppi.experiments.store import ResultsError, ResultsStore

__all__ = ["RunSpec", "grid", "run_campaign", "ResultsStore", "ResultsError", "LocalExecutor", "RayExecutor",
           "make_executor"]
