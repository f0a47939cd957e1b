"""The ``biased-mppi`` command line, the entry point: the library's ``demo``, ``bench`` and ``ros`` (the ROS 2
node, and the thrown-box simulator and campaign), and the paper's commands (``biased_mppi.paper.cli``: one
campaign command per registered experiment, generated from ``paper.registry``, ``train-predictor``,
``reproduce``, ``report``, ``merge``), imported when the app is made.

Heavy imports happen inside the commands, so that ``bench`` can configure XLA threads before JAX
loads and ``--help`` stays instant.
"""

from __future__ import annotations

import typer

from biased_mppi.cli import tools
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
    from biased_mppi.paper.cli import add_campaign_commands, add_reproduction_commands

    app.command()(tools.demo)
    app.command()(tools.bench)
    add_campaign_commands(app)
    add_reproduction_commands(app)
    app.add_typer(ros_app, name="ros")
    return app


app = make_app()


def main() -> None:
    app()


if __name__ == "__main__":
    main()
