"""Ancillary controllers for the shipped models (each a ``FeedbackPolicy`` or ``OpenLoop``)."""

from biased_mppi.ancillary.energy import pendulum_energy_pumping

__all__ = ["pendulum_energy_pumping"]
