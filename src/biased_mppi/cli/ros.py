"""``biased-mppi ros``: the controller node, the thrown-box simulator and the thrown-box campaign over ROS 2
(the ``[ros]`` extra; docs/robot.md)."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import typer

from biased_mppi.cli.output import console, fail, parse_names, renamed_methods

__all__ = ["ros_app"]

ros_app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                      help="Biased-MPPI on a robot through ROS 2: the controller node, the thrown-box simulator and "
                           "campaign (needs the [ros] extra).")


def _need_ros():
    try:
        import biased_mppi.ros  # noqa: F401
    except ImportError as e:
        fail(str(e))


def _pairs(items: list[str], what: str) -> dict:
    """KEY=VALUE pairs; a VALUE that reads as JSON is taken as JSON (numbers, true/false), else a string."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            fail(f"{what} takes KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def _load_spec(spec: str, settings: dict):
    module, sep, function = spec.partition(":")
    if not sep:
        fail(f"SPEC must be MODULE:FUNCTION (a function returning a ControllerSpec), got {spec!r}")
    try:
        factory = getattr(importlib.import_module(module), function)
    except (ImportError, AttributeError) as e:
        fail(f"cannot load {spec}: {e}")
    try:
        return factory(**settings)
    except (TypeError, ValueError) as e:
        fail(f"{spec}({', '.join(f'{k}={v!r}' for k, v in settings.items())}): {e}")


@ros_app.command()
def node(
    spec: str = typer.Argument(..., help="MODULE:FUNCTION returning a biased_mppi.ros.node.ControllerSpec, e.g. "
                                         "biased_mppi.paper.ros.thrown_box:controller_spec."),
    name: str = typer.Option("biased_mppi_controller", help="The node's name."),
    set_: list[str] = typer.Option([], "--set", help="KEY=VALUE passed to FUNCTION (repeatable)."),
    param: list[str] = typer.Option([], "--param", help="KEY=VALUE, a ROS parameter's start value (repeatable)."),
    autostart: bool = typer.Option(False, help="Configure and activate at once (else wait for lifecycle commands)."),
):
    """Run a controller lifecycle node until Ctrl-C (parameters and topics: docs/robot.md)."""
    _need_ros()
    from biased_mppi.ros.node import PARAMETERS, run_node

    controller_spec = _load_spec(spec, _pairs(set_, "--set"))
    parameters = _pairs(param, "--param")
    unknown = sorted(set(parameters) - set(PARAMETERS))
    if unknown:
        fail(f"unknown parameters {unknown}; the node has {sorted(PARAMETERS)}")
    try:
        parameters = {k: PARAMETERS[k][0](v) for k, v in parameters.items()}
    except (TypeError, ValueError) as e:
        fail(f"--param: {e}")
    run_node(controller_spec, name, autostart=autostart, parameters=parameters)


@ros_app.command()
def simulator(
    mocap_hz: float = typer.Option(100.0, min=1.0, help="Motion-capture rate [Hz] (both poses)."),
    pose_noise: float = typer.Option(0.0, min=0.0, help="Position noise of the motion capture [m] (std)."),
    watchdog: float = typer.Option(0.3, min=0.01, help="The base stops when no command came for this long [s]."),
    seed: int = typer.Option(0, help="Seed of the motion capture's noise."),
):
    """The thrown-box world: a unicycle base with a command watchdog, the box, and their motion capture."""
    _need_ros()
    from biased_mppi.paper.ros.thrown_box import run_simulator

    run_simulator(mocap_hz=mocap_hz, pose_noise=pose_noise, watchdog_s=watchdog, seed=seed)


@ros_app.command("thrown-box")
def thrown_box(
    runs: int = typer.Option(10, min=1, help="Throws (seeds 0..N-1) per method."),
    out: Path = typer.Option(Path("results-ros/thrown-box"), help="Results folder (resumed if it exists)."),
    methods: str = typer.Option("biased,mppi", help="Comma-separated: biased, mppi (formerly classic)."),
    samples: int = typer.Option(300, min=1, help="K, samples per step (the paper's 300)."),
    sampling: str = typer.Option("white", help="Sampling preset both methods use."),
    rate: float = typer.Option(10.0, min=1.0, help="Control rate [Hz]."),
    mocap_hz: float = typer.Option(100.0, min=1.0, help="Motion-capture rate [Hz]."),
    pose_noise: float = typer.Option(0.0, min=0.0, help="Motion-capture position noise [m]."),
    watchdog: float = typer.Option(0.3, min=0.01, help="The base's command watchdog [s]."),
    steps: int = typer.Option(100, min=10, help="Control periods per throw (100 = 10 s at 10 Hz)."),
    domain_id: int = typer.Option(None, help="ROS_DOMAIN_ID (default: drawn at random in 1..100)."),
    render: bool = typer.Option(True, help="Write the folder's table and figures when done."),
):
    """The paper's real-world experiment through ROS 2: a controller node and a simulated base with motion capture
    as separate processes, N throws per method, into a results folder that biased-mppi report renders."""
    _need_ros()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from biased_mppi.experiments.store import ResultsError
    from biased_mppi.paper.ros.campaign import run_thrown_box

    from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario

    chosen = renamed_methods(parse_names(methods), ThrownBoxScenario.legacy_methods)
    unknown = sorted(set(chosen) - set(ThrownBoxScenario.methods))
    if unknown or not chosen:
        fail(f"unknown --methods {unknown or methods!r}; choose from {', '.join(ThrownBoxScenario.methods)}")
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=console, transient=False) as progress:
        task = progress.add_task("throws over ROS 2", total=None)

        def on_row(row, done, total):
            progress.update(task, total=total, completed=done,
                            description=f"{row['method']} seed {row['seed']}: "
                                        f"{'collision' if row['collision'] else 'clear'}, "
                                        f"p99 {row['latency_p99_ms']:.1f} ms, {row['missed_deadlines']} missed")

        try:
            rows = run_thrown_box(out, runs, chosen, samples, sampling, rate, mocap_hz, pose_noise, watchdog, steps,
                                  domain_id, on_row=on_row, log=lambda s: progress.console.print(s))
        except (ResultsError, ValueError, RuntimeError) as e:
            fail(str(e))
    console.print(f"{len(rows)} throws run now; {out / 'results.jsonl'}")
    if render:  # the folder's table and figures, as the campaign commands draw theirs
        from biased_mppi.experiments.store import ResultsStore
        from biased_mppi.paper.registry import EXPERIMENTS
        from biased_mppi.paper.ros.campaign import thrown_box_scenario

        from biased_mppi.paper.reproduce import draw_folder

        scenario, options = thrown_box_scenario(sampling, rate, mocap_hz, pose_noise, watchdog, steps)
        store = ResultsStore(out / "results.jsonl", scenario.name, read_only=True, aliases=scenario.legacy_methods)
        written = draw_folder(EXPERIMENTS[scenario.name], out, store.rows, scenario, options, store.spellings)
        console.print(f"{out}: " + ", ".join(p.name for p in written.values()))
