"""One campaign command per registered experiment (``paper.registry``), generated from its entry.

Every command takes the same grid options (--runs, --samples, --methods, --out, --jobs, --executor,
--address, --frames, --estimate, --dry-run; defaults: the experiment's full preset, the paper's size) plus the
experiment's own (``Option``), and does the same things in the same order: check every input and
setting (one line and exit 2 on the first bad one, before anything runs), print the estimated
duration, run the pending runs with a progress bar, render the table and figures.
"""

from __future__ import annotations

import inspect
import time
from pathlib import Path

import typer
from rich.markup import escape

from biased_mppi.cli.options import parameters
from biased_mppi.cli.output import (console, default_jobs, duration, fail, parse_ints, parse_names, renamed_methods,
                                    show_markdown)
from biased_mppi.paper.registry import EXPERIMENTS, Experiment

__all__ = ["add_campaign_commands", "campaign_command", "make_executor"]

EXECUTOR_HELP = "local (worker processes) or ray (needs biased-mppi[cluster])."
ADDRESS_HELP = "Ray cluster address (auto, HOST:6379, ray://HOST:10001); without it a local Ray instance is started."


def make_executor(kind: str, jobs: int | None, address: str | None, local_cap: int | None = None):
    """The campaign executor asked for on the command line; one clear line if it cannot run."""
    from biased_mppi.experiments.executors import ExecutorUnavailable, make_executor as make

    if kind == "local":
        jobs = jobs or default_jobs()
        jobs = min(jobs, local_cap) if local_cap else jobs
    try:
        return make(kind, jobs=jobs, address=address)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    except ExecutorUnavailable as e:
        fail(str(e))


def _print_estimate(experiment: Experiment, options: dict, specs, store, executor) -> None:
    from biased_mppi.experiments.executors import LocalExecutor
    from biased_mppi.paper import durations

    pending = durations.pending_runs(specs, store)
    if not pending:
        return
    jobs = executor.jobs if isinstance(executor, LocalExecutor) else default_jobs()
    try:
        with console.status("timing a few closed-loop steps to scale the measured run times to this machine..."):
            guess = durations.estimate({experiment.name: pending}, {experiment.name: jobs},
                                       options={experiment.name: options})
    except KeyError:  # a method never measured
        guess = {experiment.name: float("nan")}
    seconds = guess[experiment.name]
    if seconds != seconds:
        console.print(f"no run times measured for some of these {experiment.name} runs: no estimate")
        return
    measured = durations.load_table()["experiments"].get(experiment.name, {}).get("options", {})
    scaled = {"num_steps"} & set(measured)  # durations.steps_factor; other settings are not scaled for
    other = sorted(k for k, v in options.items() if k not in scaled and measured.get(k) != v)
    settings = f" at the default {', '.join(other)}" if other else ""
    console.print(f"estimated duration: about {duration(seconds)} on {executor.describe()} (runs measured{settings} on "
                  f"the reference machine, scaled by this machine's probe: x{guess.scale:.2f}; the progress bar's "
                  "remaining time is the better figure once runs finish)")


def _print_grid(specs, store, executor) -> int:
    """Print how many runs the grid has, are done and are left; returns the number done."""
    from biased_mppi.experiments.store import run_key

    done = sum(store.done(run_key(s._asdict())) for s in specs)
    console.print(f"{len(specs)} runs in the grid, {done} already in {store.path}, {len(specs) - done} to run on "
                  f"{executor.describe()}")
    return done


def run_with_progress(experiment: Experiment, options: dict, specs, store, executor) -> list[dict]:
    """Run the pending specs with a progress bar; returns every row in the results file (the table and figures
    cover the whole folder, as ``report`` does, not only this invocation's grid)."""
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    from biased_mppi.experiments.campaign import CampaignInterrupted, run_campaign

    done = _print_grid(specs, store, executor)
    if done < len(specs):
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   TextColumn("eta"), TimeRemainingColumn())
        t0 = time.perf_counter()
        with Progress(*columns, console=console) as progress:
            task = progress.add_task(experiment.name, total=len(specs) - done)

            def on_row(row, n, total):
                k = f" K={row['K']}" if row["K"] is not None else ""
                progress.update(task, completed=n, description=f"{experiment.name} {row['method']}{k}")

            try:
                written = run_campaign(experiment.factory(), options, specs, store, executor=executor, on_row=on_row)
            except CampaignInterrupted as e:
                progress.stop()
                console.print(f"[yellow]{escape(str(e))}; the finished runs are saved: run the same command to "
                              "resume[/yellow]")
                raise typer.Exit(130) from None
        peak = max((r.get("peak_rss_mb", 0) for r in written), default=0)
        console.print(f"{len(written)} runs finished in {time.perf_counter() - t0:.0f} s; peak worker memory "
                      f"{peak:.0f} MB")
    return list(store.rows)  # the whole folder (one settings, checked): its table is the same as `report` draws


def campaign_command(experiment: Experiment):
    """The typer command function of ``experiment`` (its signature generated from the entry)."""
    full = experiment.presets["full"]
    out_default = experiment.folder_name(full.options) + (
        " at the default options, one folder per variant" if experiment.subfolder else "")
    jobs_help = "Local worker processes (default: all cores" + (
        f", at most {experiment.local_jobs} for this experiment)." if experiment.local_jobs else ")." ) + \
        " Ray: actors (default: the cluster's CPUs)."
    common = [
        ("runs", int, typer.Option(full.runs, min=1, help=f"Runs (seeds 0..runs-1) per method and K; the paper: "
                                                           f"{full.runs}.")),
        ("samples", str, typer.Option(",".join(map(str, full.samples)), help="Comma-separated K values (the "
                                                                               "paper's).")),
        ("methods", str, typer.Option(",".join(experiment.methods), help="Comma-separated methods: "
                                                                          + experiment.methods_help)),
        ("out", Path | None, typer.Option(None, help="Results folder (created; resumed if it exists; refused if "
                                                      "its runs were made with other settings); default: "
                                                      f"results/{out_default}.")),
        ("jobs", int | None, typer.Option(None, min=1, help=jobs_help)),
        ("executor", str, typer.Option("local", help=EXECUTOR_HELP)),
        ("address", str | None, typer.Option(None, help=ADDRESS_HELP)),
        ("frames", int, typer.Option(experiment.frames, min=2, help="Frames per animation (GIF).")),
        ("estimate", bool, typer.Option(True, help="Print the campaign's estimated duration first (run times "
                                                  "measured on a reference machine, scaled to this one).")),
        ("dry_run", bool, typer.Option(False, "--dry-run", help="Check every setting, print what would run and "
                                                                "the estimated duration, and stop: nothing is run "
                                                                "or written.")),
    ]
    params = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=annotation)
              for name, annotation, default in common] + parameters(experiment.options)

    def command(**kw):
        run_command(experiment, kw)

    command.__signature__ = inspect.Signature(params)
    command.__annotations__ = {p.name: p.annotation for p in params}
    command.__doc__ = experiment.summary
    command.__name__ = experiment.name.replace("-", "_")
    return command


def run_command(experiment: Experiment, kw: dict) -> None:
    """Check everything, estimate, run, render (module docstring)."""
    ks = parse_ints(kw["samples"], "--samples")
    methods = renamed_methods(parse_names(kw["methods"]), experiment.legacy_methods())
    options: dict = {}
    try:
        for o in experiment.options:
            options.update(o.options(kw[o.name]))
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    out: Path = kw["out"] or Path("results") / experiment.folder_name(options)
    if out.exists() and not out.is_dir():
        raise typer.BadParameter(f"--out {out} is a file; give a folder (it is created if missing)")

    from biased_mppi.experiments.campaign import open_results
    from biased_mppi.experiments.contract import check_grid, grid
    from biased_mppi.experiments.store import ResultsError

    try:
        scenario = experiment.build(options)
        specs = grid(scenario, methods, ks, range(kw["runs"]))
        check_grid(scenario, specs)
    except (TypeError, ValueError) as e:
        raise typer.BadParameter(str(e)) from None

    def results(read_only: bool):
        return open_results(out / "results.jsonl", scenario, experiment.factory(), options, specs, read_only=read_only)

    try:  # look first: nothing is created until every input, the folder's runs and the executor are checked
        store = results(read_only=True)
    except ResultsError as e:
        fail(str(e))
    executor = make_executor(kw["executor"], kw["jobs"], kw["address"], experiment.local_jobs)
    try:
        if not kw["dry_run"]:
            try:  # now the folder's writer (its lock, its write probe, the header of a new file)
                store = results(read_only=False)
            except ResultsError as e:
                fail(str(e))
        if store.torn_tail:
            console.print("[yellow]the last line of results.jsonl " + (
                "is an unfinished write; a run would cut it and redo that run" if kw["dry_run"] else
                "was an unfinished write; it was cut and that run will be redone") + "[/yellow]")
        if kw["dry_run"]:
            _print_grid(specs, store, executor)
            if kw["estimate"]:
                _print_estimate(experiment, options, specs, store, executor)
            console.print("dry run: nothing was run or written")
            return
        if kw["estimate"]:
            _print_estimate(experiment, options, specs, store, executor)
        try:
            rows = run_with_progress(experiment, options, specs, store, executor)
        except ResultsError as e:  # a row that could not be written (the disk filled up): said, and rescued
            fail(str(e), code=1)
    finally:
        store.close()
        executor.close()
    with console.status("rendering the table and figures..."):
        from biased_mppi.paper.reproduce import draw_folder

        written = draw_folder(experiment, out, rows, scenario, options, store.spellings, replay=True,
                              frames=kw["frames"])
    show_markdown((out / "table.md").read_text())
    for name, path in written.items():
        console.print(f"{name}: [bold]{escape(str(path))}[/bold]")


def add_campaign_commands(app: typer.Typer) -> None:
    """One command per registered experiment, in registry order."""
    for experiment in EXPERIMENTS.values():
        app.command(experiment.name, help=experiment.summary,
                    short_help=f"{experiment.title} (paper {experiment.where}).")(campaign_command(experiment))


