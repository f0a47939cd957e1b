"""The paper's commands: one campaign command per registered experiment (``campaigns``, generated from
``paper.registry``), ``train-predictor`` (``training``), ``reproduce``, ``report`` and ``merge``
(``reproduction``). ``biased_mppi.cli`` (the entry point) adds them to the library's ``demo``, ``bench`` and
``ros``."""

from __future__ import annotations

import typer

__all__ = ["add_campaign_commands", "add_reproduction_commands"]


def add_campaign_commands(app: typer.Typer) -> None:
    """One command per experiment registered now (``paper.registry.register``)."""
    from biased_mppi.paper.cli.campaigns import add_campaign_commands as add

    add(app)


def add_reproduction_commands(app: typer.Typer) -> None:
    """``train-predictor``, ``reproduce``, ``report`` and ``merge``."""
    from biased_mppi.paper.cli import reproduction, training

    app.command("train-predictor")(training.train_predictor)
    app.command()(reproduction.reproduce)
    app.command()(reproduction.report)
    app.command()(reproduction.merge)
