"""Ancillary controllers for the shipped models (each a ``FeedbackPolicy`` or ``OpenLoop``)."""

from biased_mppi.ancillary.energy import pendulum_energy_pumping
from biased_mppi.ancillary.linear import dlqr_gain, linearize, lqr_policy

__all__ = ["pendulum_energy_pumping", "dlqr_gain", "linearize", "lqr_policy"]
