"""``reproduce`` (every registered experiment at a preset's size, then one report), ``report`` and ``merge``
(campaigns of one grid made in several places, gathered into one results folder)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from biased_mppi.cli.output import console, duration, fail, parse_names
from biased_mppi.paper.cli.campaigns import ADDRESS_HELP, EXECUTOR_HELP, make_executor

__all__ = ["reproduce", "report", "merge"]


def reproduce(
    quick: bool = typer.Option(False, "--quick", help="Fewer runs per cell and fewer K: about 10 minutes on 2 idle "
                                                      "cores (the default)."),
    full: bool = typer.Option(False, "--full", help="The paper's sizes (every experiment's full preset)."),
    tiny: bool = typer.Option(False, "--tiny", help="1 run per cell at the smallest K, short episodes: checks "
                                                    "the machinery in a minute or two (the numbers mean nothing)."),
    out: Path = typer.Option(Path("results/reproduction"), help="Folder: one sub-folder per experiment, "
                                                                "report.md, report.html (resumed if it exists)."),
    executor: str = typer.Option("local", help=EXECUTOR_HELP),
    address: str | None = typer.Option(None, help=ADDRESS_HELP),
    jobs: int | None = typer.Option(None, min=1, help="Local: worker processes (default: all cores). Ray: actors "
                                                      "(default: the cluster's CPUs)."),
    estimate: bool = typer.Option(True, help="Print the estimated duration first (run times measured on a "
                                             "reference machine, scaled by a short probe of this one)."),
    only: str | None = typer.Option(None, help="Comma-separated experiments to run (default: every one)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Check the settings, print the plan and the estimated "
                                                          "duration, and stop: nothing is run or written."),
):
    """Every registered experiment of the paper, then DIR/report.md and a self-contained DIR/report.html."""
    if quick + full + tiny > 1:
        raise typer.BadParameter("choose one of --quick, --full and --tiny")
    preset = "full" if full else "tiny" if tiny else "quick"
    if out.exists() and not out.is_dir():
        raise typer.BadParameter(f"--out {out} is a file; give a folder (it is created if missing)")
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    from biased_mppi.experiments.campaign import CampaignInterrupted
    from biased_mppi.experiments.store import ResultsError
    from biased_mppi.paper.reproduce import Listener, ReproductionError, estimate_duration, plan
    from biased_mppi.paper.reproduce import reproduce as run_reproduction

    names = parse_names(only) if only else None
    ex = make_executor(executor, jobs, address)  # an executor that cannot run fails first, in one line
    try:  # every experiment's settings and grid, checked before anything runs
        items = plan(out, preset, names, read_only=True)
    except ReproductionError as e:
        ex.close()
        fail(str(e))

    def show_plan(items):
        total = sum(len(i.specs) for i in items)
        pending = {i.name: i.pending for i in items}
        console.print(f"{preset} reproduction into {out}: {len(items)} experiments, {total} runs, "
                      f"{sum(pending.values())} to run on {ex.describe()}")
        for i in items:
            console.print(f"  {i.name}: {len(i.specs)} runs ({len(i.specs) - pending[i.name]} done), "
                          f"{i.preset.runs} per method and K, K = {', '.join(map(str, i.preset.samples))}")
        if estimate and preset != "tiny" and sum(pending.values()):  # tiny's episodes: never timed
            with console.status("timing a few closed-loop steps to estimate the duration..."):
                guess = estimate_duration(items, ex)
            parts = ", ".join(f"{name} {duration(v)}" for name, v in guess.items() if v == v and v > 0)
            console.print(f"estimated duration: about {duration(guess.total)} ({parts}; runs measured on the "
                          f"reference machine, scaled by this machine's probe: x{guess.scale:.2f})")
        return pending

    if dry_run:
        try:
            show_plan(items)
        finally:
            ex.close()
        console.print("dry run: nothing was run or written")
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("left"), TimeRemainingColumn())
    progress = Progress(*columns, console=console)

    class Bars(Listener):
        def planned(self, items):
            pending = show_plan(items)
            self.n = len(items)
            self.all = progress.add_task("all runs", total=sum(pending.values()))
            self.base = 0

        def started(self, item, index):
            self.task = progress.add_task(f"[{index + 1}/{self.n}] {item.name}", total=item.pending)

        def row(self, item, row, done, total):
            progress.update(self.task, completed=done)
            progress.update(self.all, completed=self.base + done)

        def rendering(self, item):
            self.base += progress.tasks[self.task].total or 0
            progress.update(self.task, description=f"{item.name}: rendering the table and figures")

        def finished(self, item, written):
            progress.update(self.task, description=f"{item.name}: done ({len(written)} files)")

    try:
        with progress:
            report_md = run_reproduction(out, preset, executor=ex, listener=Bars(), names=names)
    except CampaignInterrupted as e:
        console.print(f"[yellow]{escape(str(e))}; the finished runs are saved: run the same command to "
                      "resume[/yellow]")
        raise typer.Exit(130) from None
    except ReproductionError as e:
        fail(str(e))
    except ResultsError as e:  # a row that could not be written (the disk filled up): said, and rescued
        fail(str(e), code=1)
    finally:
        ex.close()
    console.print(f"report: [bold]{report_md}[/bold] and [bold]{report_md.with_suffix('.html')}[/bold]")


def report(
    folder: Path = typer.Argument(..., metavar="DIR", help="An experiment's results folder or a reproduction folder "
                                                            "(its direct sub-folders, and thrown-box/VARIANT)."),
    replay: bool = typer.Option(False, "--replay", help="Re-run the few episodes a figure replays when their saved "
                                                        "data are missing (otherwise nothing is simulated)."),
    frames: int | None = typer.Option(None, min=2, help="Frames per animation (default: the reproduction's, else "
                                                        "each experiment's)."),
    recursive: bool = typer.Option(False, "--recursive", help="Every results folder below DIR, at any depth."),
    force: bool = typer.Option(False, "--force", help="Redraw every table and figure, even those drawn from "
                                                      "their results as they are."),
):
    """Re-render tables, figures and DIR/report.md + report.html from the results files alone (a folder whose
    table and figures were drawn from its results as they are, by its drawn.json, is left as it is)."""
    from biased_mppi.paper.reproduce import ReproductionError, render_folder

    def drawing(label, index, total):
        console.print(escape(f"[{index + 1}/{total}] drawing {label}..."))

    try:
        report_md, written = render_folder(folder, replay=replay, frames=frames, recursive=recursive, force=force,
                                           on_render=drawing)
    except ReproductionError as e:
        fail(str(e))
    for name, files in written.items():
        console.print(f"{name}: " + (", ".join(p.name for p in files.values()) if files else
                                     "up to date (not redrawn; --force redraws it)"))
    console.print(f"report: [bold]{report_md}[/bold] and [bold]{report_md.with_suffix('.html')}[/bold]")


def merge(
    sources: list[Path] = typer.Argument(..., metavar="SOURCE...", help="Results folders (or their results.jsonl) "
                                                                        "to gather."),
    into: Path = typer.Option(..., "--into", metavar="DIR", help="The results folder that receives their runs "
                                                                 "(created if missing)."),
):
    """Gather the runs of one experiment's campaigns made elsewhere (other machines, other processes) into one
    results folder, refusing any made with other settings; then `biased-mppi report DIR` draws its table."""
    from biased_mppi.experiments.campaign import merge_results
    from biased_mppi.experiments.store import ResultsError
    from biased_mppi.paper.registry import EXPERIMENTS

    def results_file(path: Path) -> Path:
        return path / "results.jsonl" if path.is_dir() or not path.suffix else path

    try:
        added, skipped = merge_results(results_file(into), [results_file(s) for s in sources], EXPERIMENTS)
    except ResultsError as e:
        fail(str(e))
    console.print(f"{added} runs added to {results_file(into)}" + (f", {skipped} already there" if skipped else "")
                  + f"; draw its table and figures with: biased-mppi report {into}")
