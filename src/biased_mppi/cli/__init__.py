"""The ``biased-mppi`` command line: ``demo``, ``bench``, ``train-predictor``, one campaign command per
registered experiment (generated from ``paper.registry``), ``reproduce``, ``report``, ``merge`` and ``ros``
(the ROS 2 node, simulator and thrown-box campaign).

Heavy imports happen inside the commands, so that ``bench`` can configure XLA threads before JAX
loads and ``--help`` stays instant.
"""

from __future__ import annotations

import typer

from biased_mppi.cli import reproduction, tools
from biased_mppi.cli.campaigns import add_campaign_commands
from biased_mppi.cli.ros import ros_app

__all__ = ["app", "make_app"]

def _version(value: bool) -> None:
    if value:
        from biased_mppi._version import __version__

        typer.echo(f"biased-mppi {__version__}")
        raise typer.Exit()


def make_app() -> typer.Typer:
    """The command line of the experiments registered now (``paper.registry.register``)."""
    app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                      help="Biased-MPPI: sampling-based MPC in JAX.")

    @app.callback()
    def main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")) -> None:
        """Biased-MPPI: sampling-based MPC in JAX."""
    app.command()(tools.demo)
    app.command()(tools.bench)
    add_campaign_commands(app)
    app.command("train-predictor")(tools.train_predictor)
    app.command()(reproduction.reproduce)
    app.command()(reproduction.report)
    app.command()(reproduction.merge)
    app.add_typer(ros_app, name="ros")
    return app


app = make_app()


def main() -> None:
    app()


if __name__ == "__main__":
    main()
