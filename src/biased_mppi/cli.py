"""The ``biased-mppi`` command line. Heavy imports happen inside the commands, so that ``bench``
can configure XLA threads before JAX loads and ``--help`` stays instant."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Biased-MPPI: sampling-based MPC in JAX.")
console = Console()

# The thrown-box command's --sampling default; reproduce's is registry.THROWN_BOX_SAMPLING (the same; see
# docs/thrown-box.md for why white).
THROWN_BOX_SAMPLING = "white"


def _parse_ints(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise typer.BadParameter(f"{what} must be comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise typer.BadParameter(f"{what} must be positive integers, got {text!r}")
    return values


@app.command()
def demo(
    out: Path = typer.Option(Path("demo.png"), help="Where to write the figure (PNG)."),
    samples: int = typer.Option(8, min=2, help="K, samples per step for both methods."),
    horizon: int = typer.Option(30, min=2, help="T, planning horizon in steps (dt = 0.05 s)."),
    runs: int = typer.Option(10, min=1, help="Episodes (seeds) per method."),
    steps: int = typer.Option(200, min=20, help="Steps per episode (200 = 10 s)."),
    fan_step: int = typer.Option(12, min=0, help="Step whose samples the fan shows."),
):
    """Gym Pendulum-v1 swing-up: classic MPPI vs Biased-MPPI at a small K. Prints a table, writes a figure."""
    if out.exists() and out.is_dir():
        raise typer.BadParameter(f"--out {out} is a directory; give a file name such as {out / 'demo.png'}")
    import dataclasses
    import time

    import jax
    import numpy as np

    from biased_mppi.core import Controller
    from biased_mppi.numerics import wrap_angle
    from biased_mppi.plotting.demo import demo_figure
    from biased_mppi.scenarios import gym_pendulum as scen

    seeds = list(range(runs))
    table = Table(title=f"Pendulum-v1 swing-up, K = {samples}, T = {horizon}, {runs} runs of {steps * 0.05:.0f} s")
    for col in ("method", "swung up", "median total cost", "IQR total cost", "median final |angle|", "time"):
        table.add_column(col, justify="right")
    angles, swung, episodes = {}, {}, {}
    for method in scen.METHODS:
        ctrl = scen.make_controller(method, samples, horizon)
        t0 = time.perf_counter()
        with console.status(f"running {runs} {method} episodes (vmap over seeds, one lax.scan each)..."):
            ep = scen.run_seeds(ctrl, seeds, steps)
            jax.block_until_ready(ep.states)
        m = scen.metrics(ep)
        q1, q3 = np.percentile(m.total_cost, [25, 75])
        table.add_row(method, f"{int(m.swung_up.sum())}/{runs}", f"{np.median(m.total_cost):.1f}",
                      f"{q1:.1f}-{q3:.1f}", f"{np.median(m.final_angle):.3f} rad", f"{time.perf_counter() - t0:.1f} s")
        angles[method] = np.asarray(wrap_angle(ep.states[:, :, 0]))
        swung[method] = m.swung_up
        episodes[method] = (ctrl, ep)
    console.print(table)

    # Replay one step of the first Biased-MPPI run with every sample recorded.
    ctrl, ep = episodes["biased"]
    k = min(fan_step, steps - 1)
    recorder = Controller(dataclasses.replace(ctrl.config, record_samples=True), ctrl.dynamics, ctrl.running_cost,
                          ctrl.terminal_cost, ctrl.ancillary)
    cstate = jax.tree.map(lambda a: a[0, k], ep.controller_states)
    _, _, info = recorder.step(cstate, ep.states[0, k])
    times = np.arange(horizon + 1) * 0.05
    fan = dict(times=times, angles=np.asarray(info.sampled_states[:, :, 0]), costs=np.asarray(info.costs),
               plan=np.asarray(info.planned_states[:, 0]), highlight=list(range(ctrl.num_ancillary)),
               labels=list(ctrl.source_names[: ctrl.num_ancillary]), step=k)
    share = dict(zip(ctrl.source_names, np.asarray(info.shares).round(3).tolist()))
    console.print(f"weight share per proposal at step {k}: {share}")
    demo_figure(out, 0.05, angles, swung, fan,
                title=f"Pendulum-v1 swing-up from hanging down, K = {samples}, T = {horizon}")
    console.print(f"figure written to [bold]{out}[/bold]")


@app.command()
def bench(
    samples: str = typer.Option("100,1000,4000", help="Comma-separated K values."),
    modes: str = typer.Option("classic,biased", help="Comma-separated modes: classic, biased."),
    samplers: str = typer.Option("white", help="Comma-separated samplers: white (the peers' setting), knots "
                                               "(a knot every 5 steps; biased mode only)."),
    warmup: int = typer.Option(30, min=1, help="Untimed warm-up calls."),
    timed: int = typer.Option(50, min=5, help="Timed calls (median reported)."),
    as_json: bool = typer.Option(False, "--json", help="Print only JSON on stdout (notes go to stderr)."),
    json_file: Path | None = typer.Option(None, help="Also write the peer-harness JSON to this file."),
    cpu: int | None = typer.Option(None, help="The core to run on (default: the lowest this process may use)."),
):
    """Time one controller step on the peer benchmark's problem (T = 50, one thread on one core, closed loop)."""
    import sys

    ks = _parse_ints(samples, "--samples")
    mode_list = [m.strip() for m in modes.split(",") if m.strip()]
    for m in mode_list:
        if m not in ("classic", "biased"):
            raise typer.BadParameter(f"unknown mode {m!r}; use classic and/or biased")
    from biased_mppi import benchmarking

    sampler_list = [s.strip() for s in samplers.split(",") if s.strip()]
    for s in sampler_list:
        if s not in benchmarking.SAMPLERS:
            raise typer.BadParameter(f"unknown sampler {s!r}; use {', '.join(benchmarking.SAMPLERS)}")
    notes = Console(stderr=True)
    if benchmarking.backend_started():
        notes.print("[yellow]JAX's backend started before the benchmark: its XLA thread flags may not apply "
                    "(the process is still pinned to one core)[/yellow]")
    benchmarking.single_thread_env()
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    pinned = benchmarking.pin_to_one_core(cpu)

    def progress(row):
        if not as_json:
            console.print(f"  {row['mode']:>14} K={row['K']:<6} {row['median_ms']:.3f} ms")

    try:
        rows = benchmarking.run_benchmark(ks, mode_list, warmup, timed, progress, samplers=sampler_list)
    finally:
        if affinity is not None:
            os.sched_setaffinity(0, affinity)  # the caller (a test runner, a notebook) keeps its cores
    report = benchmarking.peer_json(rows)
    report["pinned_cpu"] = pinned
    if json_file is not None:
        json_file.parent.mkdir(parents=True, exist_ok=True)
        json_file.write_text(json.dumps(report, indent=1))
    if as_json:
        sys.stdout.write(json.dumps(report) + "\n")
        return
    where = f"core {pinned}" if pinned is not None else "unpinned"
    table = Table(title=f"controller step, T = 50, one thread on {where} (jax {report['jax']})")
    for col in ("mode", "K", "median ms", "CPU/wall", "p10-p90 ms", "closed-loop cost", "final |angle|"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["mode"], str(r["K"]), f"{r['median_ms']:.3f}", f"{r['cpu_per_wall']:.2f}",
                      f"{r['p10_ms']:.3f}-{r['p90_ms']:.3f}", f"{r['closed_loop_cost']:.1f}", f"{r['final_abs_th']:.3f}")
    console.print(table)


def _out_dir(out: Path) -> Path:
    if out.exists() and not out.is_dir():
        raise typer.BadParameter(f"--out {out} is a file; give a folder (it is created if missing)")
    return out


def _run_campaign_cli(scenario_name: str, options: dict, methods: list[str], ks: list[int], runs: int, out: Path,
                      jobs: int) -> list[dict]:
    """Grid, resume, parallel run with a progress bar. Returns every row in the results file."""
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from biased_mppi.experiments import ResultsError, ResultsStore, grid, run_campaign
    from biased_mppi.experiments.store import run_key
    from biased_mppi.experiments.campaign import CampaignInterrupted, resolve_scenario

    scenario = resolve_scenario(scenario_name, options)
    try:
        specs = grid(scenario, methods, ks, range(runs))
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    try:
        store = ResultsStore(out / "results.jsonl", scenario.name, meta={"options": options})
    except ResultsError as e:
        console.print(f"[red]error:[/red] {e}")
        raise typer.Exit(2) from None
    if store.torn_tail:
        console.print("[yellow]the last line of results.jsonl was an unfinished write; it was cut and that run "
                      "will be redone[/yellow]")
    done = sum(store.done(tuple(s)) for s in specs)
    console.print(f"{len(specs)} runs in the grid, {done} already in {store.path}, {len(specs) - done} to run "
                  f"on {jobs} worker(s)")
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("eta"), TimeRemainingColumn())
    t0 = time.perf_counter()
    with Progress(*columns, console=console) as progress:
        task = progress.add_task(scenario.name, total=len(specs) - done)

        def on_row(row, n, total):
            progress.update(task, completed=n, description=f"{scenario.name} {row['method']} K={row['K']}")

        try:
            run_campaign(scenario_name, options, specs, store, jobs=jobs, on_row=on_row)
        except CampaignInterrupted as e:
            progress.stop()
            console.print(f"[yellow]{e}; the finished runs are saved: run the same command to resume[/yellow]")
            raise typer.Exit(130) from None
    wanted = set(map(tuple, specs))
    rows = [r for r in store.rows if run_key(r) in wanted]
    peak = max((r.get("peak_rss_mb", 0) for r in rows), default=0)
    console.print(f"finished in {time.perf_counter() - t0:.0f} s; peak worker memory {peak:.0f} MB")
    return rows


@app.command()
def pendulum(
    runs: int = typer.Option(20, min=1, help="Runs (seeds) per method and K; the paper uses 50."),
    samples: str = typer.Option("50,100,200,500,1000", help="Comma-separated K values."),
    methods: str = typer.Option("biased,classic,switching", help="Comma-separated methods."),
    out: Path = typer.Option(Path("results/pendulum"), help="Results folder (created; resumed if it exists)."),
    jobs: int = typer.Option(max(1, os.cpu_count() or 1), min=1, help="Worker processes."),
    steps: int = typer.Option(250, min=10, help="Steps per episode (250 = 5 s at 50 Hz)."),
):
    """The paper's rotary-pendulum experiment: campaign, table, box plots and Fig. 6."""
    ks = _parse_ints(samples, "--samples")
    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    out = _out_dir(out)
    rows = _run_campaign_cli("pendulum", {"num_steps": steps}, method_list, ks, runs, out, jobs)
    from biased_mppi.reports.pendulum import render
    from biased_mppi.scenarios.qube import QubeScenario

    _render_and_show(lambda: render(out, rows, QubeScenario(num_steps=steps)), out, "the table and figures")


@app.command("thrown-box")
def thrown_box(
    runs: int = typer.Option(10, min=1, help="Runs (seeds, one random throw each) per method and K; the paper ran 10."),
    samples: str = typer.Option("300", help="Comma-separated K values (the paper: 300)."),
    methods: str = typer.Option("biased,classic", help="Comma-separated methods."),
    out: Path = typer.Option(Path("results/thrown-box"), help="Results folder (created; resumed if it exists)."),
    jobs: int = typer.Option(1, min=1, help="Worker processes (a run takes well under a second; one is plenty)."),
    frames: int = typer.Option(60, min=2, help="Frames per animation (GIF)."),
    sampling: str = typer.Option(THROWN_BOX_SAMPLING, help="How both methods sample: white (white noise, no "
                                 "filter), halton-sg (the authors' Halton-spline noise + Savitzky-Golay filter), "
                                 "halton (without the filter) or knots (a knot every 5 steps, linear). Give each "
                                 "its own --out (docs/thrown-box.md)."),
):
    """The paper's thrown-box experiment (Sec. VI) in simulation: campaign, table, Fig. 8 and one GIF per method."""
    ks = _parse_ints(samples, "--samples")
    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    out = _out_dir(out)
    from biased_mppi.scenarios.thrown_box import SAMPLING, ThrownBoxScenario

    if sampling not in SAMPLING:
        raise typer.BadParameter(f"unknown --sampling {sampling!r}; choose from {list(SAMPLING)}")
    options = {"sampling": sampling}
    _refuse_other_settings(out, "thrown-box", options)
    rows = _run_campaign_cli("thrown-box", options, method_list, ks, runs, out, jobs)
    from biased_mppi.reports.thrown_box import render

    _render_and_show(lambda: render(out, rows, ThrownBoxScenario(**options), frames=frames), out,
                     "the table, Fig. 8 and the animations")


def _refuse_other_settings(out: Path, scenario_name: str, options: dict) -> None:
    """Exit with one line if ``out`` holds runs of ``scenario_name`` made with other options (the results
    header's; an option at its default equals one left out: ``campaign.same_options``)."""
    from biased_mppi.experiments.campaign import same_options

    path = out / "results.jsonl"
    if not (path.is_file() and path.stat().st_size > 0):
        return
    with open(path, "rb") as f:
        first = f.readline().decode("utf-8", errors="replace")
    try:
        header = json.loads(first)
    except json.JSONDecodeError:
        return  # not a results file: the store says so
    if not isinstance(header, dict) or header.get("experiment") != scenario_name:
        return  # foreign, or another experiment's file: the store says so
    held = header.get("options", {})
    if not same_options(scenario_name, held, options):
        console.print(f"[red]error:[/red] {escape(str(path))} holds runs made with options {escape(str(held))}, not "
                      f"{escape(str(options))}; choose another --out")
        raise typer.Exit(2)


def _make_executor(kind: str, jobs: int | None, address: str | None):
    """The campaign executor asked for on the command line; one clear line if it cannot run."""
    from biased_mppi.experiments.executors import ExecutorUnavailable, make_executor

    try:
        return make_executor(kind, jobs=jobs if kind == "ray" else (jobs or max(1, os.cpu_count() or 1)),
                             address=address)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    except ExecutorUnavailable as e:
        console.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(2) from None


@app.command()
def reproduce(
    quick: bool = typer.Option(False, "--quick", help="Fewer runs per cell and fewer K: about 10 minutes on 2 idle "
                                                      "cores (the default)."),
    full: bool = typer.Option(False, "--full", help="The paper's sizes (pendulum 50 runs x 5 K, thrown box 10)."),
    tiny: bool = typer.Option(False, "--tiny", hidden=True, help="For tests: 1 run per cell, smallest K, short "
                                                                 "episodes."),
    out: Path = typer.Option(Path("results/reproduction"), help="Folder: one sub-folder per experiment, "
                                                                "report.md, report.html (resumed if it exists)."),
    executor: str = typer.Option("local", help="local (worker processes) or ray (needs biased-mppi[cluster])."),
    address: str | None = typer.Option(None, help="Ray cluster address (auto, HOST:6379, ray://HOST:10001); "
                                                  "without it a local Ray instance is started."),
    jobs: int | None = typer.Option(None, min=1, help="Local: worker processes (default: all cores). Ray: actors "
                                                      "(default: the cluster's CPUs)."),
    estimate: bool = typer.Option(True, help="Time a few closed-loop steps first and print the estimated duration "
                                             "(from run times measured on the reference machine)."),
):
    """Every implemented experiment of the paper, then DIR/report.md and a self-contained DIR/report.html."""
    if quick + full + tiny > 1:
        raise typer.BadParameter("choose one of --quick, --full (and --tiny)")
    preset = "full" if full else "tiny" if tiny else "quick"
    out = _out_dir(out)
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    from biased_mppi.experiments.campaign import CampaignInterrupted
    from biased_mppi.reports.reproduce import Listener, ReproductionError, reproduce as run_reproduction

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("left"), TimeRemainingColumn())
    progress = Progress(*columns, console=console)

    class Bars(Listener):
        def planned(self, items):
            total = sum(len(i.specs) for i in items)
            pending = {i.name: i.pending for i in items}
            self.n = len(items)
            console.print(f"{preset} reproduction into {out}: {self.n} experiments, {total} runs, "
                          f"{sum(pending.values())} to run on {ex.describe()}")
            for i in items:
                console.print(f"  {i.name}: {len(i.specs)} runs ({len(i.specs) - pending[i.name]} done), "
                              f"{i.preset.runs} per method and K, K = {', '.join(map(str, i.preset.samples))}")
            if estimate and preset != "tiny" and sum(pending.values()):  # tiny's short episodes were never measured
                from biased_mppi.reports.reproduce import estimate_duration

                with console.status("timing a few closed-loop steps to estimate the duration..."):
                    guess = estimate_duration(items, ex)
                parts = ", ".join(f"{name} {_duration(v)}" for name, v in guess.items() if v == v and v > 0)
                console.print(f"estimated duration: about {_duration(guess.total)} ({parts}; runs measured on the "
                              f"reference machine, scaled by this machine's probe: x{guess.scale:.2f})")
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

    ex = _make_executor(executor, jobs, address)
    try:
        with progress:
            report_md = run_reproduction(out, preset, executor=ex, listener=Bars())
    except CampaignInterrupted as e:
        console.print(f"[yellow]{escape(str(e))}; the finished runs are saved: run the same command to "
                      "resume[/yellow]")
        raise typer.Exit(130) from None
    except ReproductionError as e:
        console.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(2) from None
    finally:
        ex.close()
    console.print(f"report: [bold]{report_md}[/bold] and [bold]{report_md.with_suffix('.html')}[/bold]")


@app.command()
def report(
    folder: Path = typer.Argument(..., metavar="DIR", help="An experiment's results folder or a reproduction folder."),
    replay: bool = typer.Option(False, "--replay", help="Re-run the few episodes a figure replays when their saved "
                                                        "data are missing (otherwise nothing is simulated)."),
):
    """Re-render tables, figures and DIR/report.md + report.html from the results files alone."""
    from biased_mppi.reports.reproduce import ReproductionError, render_folder

    try:
        with console.status("rendering...") as status:
            report_md, written = render_folder(folder, replay=replay,
                                               on_render=lambda name: status.update(f"rendering {name}..."))
    except ReproductionError as e:
        console.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(2) from None
    for name, files in written.items():
        console.print(f"{name}: " + ", ".join(p.name for p in files.values()))
    console.print(f"report: [bold]{report_md}[/bold] and [bold]{report_md.with_suffix('.html')}[/bold]")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _print_estimate(scenario, ks: list[int], num_methods: int, runs: int, jobs: int, typical_steps: int,
                    what: str) -> None:
    """Time a few closed-loop steps at the smallest and largest K (``scenario.step_seconds``), interpolate
    linearly in K and print the campaign's estimated duration: the steps of every run on ``jobs`` workers,
    plus compiling every (method, K) once per worker (measured at the probes), and a penalty for workers
    sharing the machine: in the committed crossing campaign (2 workers on a 2-core machine) a K = 2000
    step took 54 ms against 46 ms timed alone, so each worker runs ~1.2x slower; fewer cores than
    workers serialise. (That campaign ran 19 min; its probe timings give ~18 min with these numbers.)"""
    with console.status("timing a few closed-loop steps to estimate the duration..."):
        probe = sorted({min(ks), max(ks)})
        timing = {k: scenario.step_seconds("biased", k) for k in probe}
    per_step = {k: v[0] for k, v in timing.items()}
    compile_s = max(v[1] for v in timing.values())
    if len(probe) == 1:
        at = lambda k: per_step[probe[0]] * k / probe[0]  # noqa: E731
    else:
        slope = (per_step[probe[1]] - per_step[probe[0]]) / (probe[1] - probe[0])
        at = lambda k: per_step[probe[0]] + slope * (k - probe[0])  # noqa: E731
    cores = os.cpu_count() or 1
    workers = max(1, min(jobs, runs * len(ks) * num_methods))
    slowdown = 1.0 if min(workers, cores) == 1 else 1.2
    speedup = min(workers, cores) / slowdown
    steps_s = sum(runs * typical_steps * at(k) for k in ks) * num_methods / speedup
    total = steps_s + compile_s * len(ks) * num_methods * slowdown
    timed = ", ".join(f"K={k}: {1e3 * v:.0f} ms" for k, v in per_step.items())
    console.print(f"one closed-loop step ({what}) takes {timed} (compiling ~{compile_s:.0f} s per K and method); "
                  f"with ~{typical_steps} steps per run the campaign should take about {_duration(total)} on "
                  f"{workers} worker(s) (runs already in the results file are skipped; the progress bar's "
                  "remaining time, from the runs finished, is the better figure once it runs)")


def _vessel_options(sampling: str | None, costs: str | None, stages: str | None) -> dict:
    """The vessel scenarios' shared options (--sampling, --costs, --stages), checked; those left out are omitted."""
    from biased_mppi.scenarios.ia_mppi import COST_VARIANTS, SAMPLING
    from biased_mppi.scenarios.sampling import SAMPLING_PRESETS

    options = {}
    for flag, value, choices in (("sampling", sampling, SAMPLING_PRESETS), ("costs", costs, COST_VARIANTS),
                                 ("stages", stages, SAMPLING)):
        if value is not None:
            if value not in choices:
                raise typer.BadParameter(f"unknown --{flag} {value!r}; choose from {list(choices)}")
            options[flag] = value
    return options


@app.command("crossing")
def crossing(
    runs: int = typer.Option(50, min=1, help="Runs (seeds: start jitter and sampling noise) per method and K; "
                                             "the paper ran 50."),
    samples: str = typer.Option("50,200,500,1000,2000", help="Comma-separated K values (the paper's)."),
    methods: str = typer.Option("biased,classic", help="Comma-separated methods: biased (Biased-IA-MPPI), "
                                                       "classic (IA-MPPI)."),
    out: Path = typer.Option(Path("results/crossing"), help="Results folder (created; resumed if it exists)."),
    jobs: int = typer.Option(max(1, os.cpu_count() or 1), min=1, help="Worker processes."),
    frames: int = typer.Option(50, min=2, help="Frames per animation (GIF)."),
    estimate: bool = typer.Option(True, help="Time a few steps at the smallest and largest K first and print the "
                                             "campaign's estimated duration."),
    sampling: str | None = typer.Option(None, help="How both methods sample (a preset of scenarios/sampling.py: "
                                                   "white, knots, halton, halton-sg); default: the scenario's."),
    costs: str | None = typer.Option(None, help="Cost weights and ranges of both methods: ours or authors (the "
                                                "authors' code's); default: the scenario's. Give each its own --out."),
    stages: str | None = typer.Option(None, help="Sampling stages of both methods: joint (one stage over the joint "
                                                 "state) or two-stage (IA-MPPI's); default: the scenario's."),
):
    """The paper's two-vessel crossing (Sec. V-A): campaign, Table I beside the paper's, the crossing figure and
    one GIF per method."""
    ks = _parse_ints(samples, "--samples")
    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    out = _out_dir(out)
    from biased_mppi.scenarios.crossing import TYPICAL_STEPS, CrossingScenario

    options = _vessel_options(sampling, costs, stages)
    scenario = CrossingScenario(**options)
    unknown = [m for m in method_list if m not in scenario.methods]
    if unknown:
        raise typer.BadParameter(f"unknown method(s) {unknown}; choose from {list(scenario.methods)}")
    _refuse_other_settings(out, "crossing", options)
    if estimate:
        _print_estimate(scenario, ks, len(method_list), runs, jobs, TYPICAL_STEPS, "both planners")
    rows = _run_campaign_cli("crossing", options, method_list, ks, runs, out, jobs)
    from biased_mppi.reports.crossing import render

    _render_and_show(lambda: render(out, rows, scenario, frames=frames), out,
                     "Table I, the crossing figure and the animations")


def _render_and_show(render, out: Path, what: str) -> None:
    """Run ``render() -> {name: path}`` under a status line, then print table.md and the files written."""
    from rich.markdown import Markdown

    with console.status(f"rendering {what}..."):
        written = render()
    console.print(Markdown((out / "table.md").read_text()))
    for name, path in written.items():
        console.print(f"{name}: [bold]{path}[/bold]")


@app.command("canal")
def canal(
    runs: int = typer.Option(50, min=1, help="Runs (seeds: starts, goals and sampling noise) per method and K; the "
                                             "paper ran 50."),
    samples: str = typer.Option("50,200,500,1000,2000", help="Comma-separated K values (the paper's)."),
    methods: str = typer.Option("biased,classic", help="Comma-separated methods: biased (Biased-IA-MPPI), "
                                                       "classic (IA-MPPI), biased-no-learned (the ablation: "
                                                       "Biased-IA-MPPI without the learned ancillary)."),
    out: Path = typer.Option(Path("results/canal"), help="Results folder (created; resumed if it exists)."),
    jobs: int = typer.Option(max(1, os.cpu_count() or 1), min=1, help="Worker processes."),
    learned: bool = typer.Option(True, help="Give Biased-IA-MPPI the learned ancillary (the trajectory predictor "
                                            "tracked by H-infinity); --no-learned: only the crossing's four."),
    time_limit: float = typer.Option(120.0, min=1.0, help="Seconds per run before it counts as a deadlock."),
    frames: int = typer.Option(60, min=2, help="Frames per animation (GIF)."),
    estimate: bool = typer.Option(True, help="Time a few steps at the smallest and largest K first and print the "
                                             "campaign's estimated duration."),
    sampling: str | None = typer.Option(None, help="How both methods sample (a preset of scenarios/sampling.py: "
                                                   "white, knots, knots10, halton, halton-sg); default: the "
                                                   "scenario's."),
    costs: str | None = typer.Option(None, help="Cost weights and ranges of both methods: ours or authors (the "
                                                "authors' code's); default: the scenario's. Give each its own --out."),
    stages: str | None = typer.Option(None, help="Sampling stages of both methods: joint (one stage over the joint "
                                                 "state) or two-stage (IA-MPPI's); default: the scenario's."),
):
    """Four vessels in an urban canal (Sec. V-B): campaign, Table II beside the paper's, the travel distance / time
    box plots, a map figure with one run's trajectories and one GIF per method."""
    ks = _parse_ints(samples, "--samples")
    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    out = _out_dir(out)
    from biased_mppi.scenarios.canal import CHUNK, TYPICAL_STEPS, CanalScenario

    steps = max(CHUNK, int(round(time_limit * 10 / CHUNK)) * CHUNK)
    options = {"num_steps": steps} if steps != CanalScenario.num_steps else {}
    if not learned:
        options["learned"] = False
    options.update(_vessel_options(sampling, costs, stages))
    scenario = CanalScenario(**options)
    unknown = [m for m in method_list if m not in scenario.methods]
    if unknown:
        raise typer.BadParameter(f"unknown method(s) {unknown}; choose from {list(scenario.methods)}")
    _refuse_other_settings(out, "canal", options)
    if estimate:
        _print_estimate(scenario, ks, len(method_list), runs, jobs, min(TYPICAL_STEPS, steps), "all four planners")
    rows = _run_campaign_cli("canal", options, method_list, ks, runs, out, jobs)
    from biased_mppi.reports.canal import render

    _render_and_show(lambda: render(out, rows, scenario, frames=frames), out,
                     "Table II, the box plots, the map figure and the animations")


@app.command("train-predictor")
def train_predictor(
    out: Path | None = typer.Option(None, help="An .npz file, or a folder that receives vessel_predictor.npz (the "
                                               ".json goes beside it); default: overwrite the shipped weights."),
    trajectories: int | None = typer.Option(None, min=2, help="Simulated tracker trajectories (default: the shipped "
                                                               "recipe's)."),
    planner_episodes: int | None = typer.Option(None, min=0, help="Canal episodes of our planners (4 vessels each; "
                                                                   "default: the shipped recipe's; 0: none)."),
    steps: int | None = typer.Option(None, min=1, help="Optimiser steps (default: the shipped recipe's)."),
    seed: int = typer.Option(0, help="Seed of the dataset, the planner episodes, the split, the initial weights "
                                     "and the batches."),
):
    """Regenerate the vessel-trajectory dataset (tracker-driven single vessels and canal episodes of our planners),
    train the route-conditioned learned trajectory predictor (the canal experiment's learned ancillary, Sec. V-B)
    and compare it with the constant-velocity baseline on the held-out trajectories."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from biased_mppi.predictors import training

    options = {k: v for k, v in (("trajectories", trajectories), ("steps", steps),
                                 ("planner_episodes", planner_episodes)) if v is not None}
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                  TimeElapsedColumn(), console=console) as bar:
        tasks = {}

        def progress(stage, done, total, info):
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total, info="")
            if stage == "training":
                text = f"loss {info['train']:.3f} / {info['validation']:.3f}"
            elif stage == "planner episodes":
                text = f"{info['method']} seed {info['seed']}: {info['steps']} steps"
            else:
                text = ""
            bar.update(tasks[stage], completed=done, total=total, info=text)

        meta = training.train(out, seed=seed, progress=progress, **options)
    counts, times = meta["counts"], meta["time_s"]
    table = Table(title=f"held-out data: tracker {counts['validation_trajectories']} trajectories "
                        f"({counts['validation_windows']} windows), planner {counts['planner_validation_episodes']} "
                        f"episodes ({counts['planner_validation_windows']} windows); errors in metres: ADE, FDE "
                        "(10 s), at 1, 2, 5 s")
    for col in ("data", "predictor", "ADE", "FDE", "1 s", "2 s", "5 s"):
        table.add_column(col, justify="right", no_wrap=col == "predictor")
    speeds = []
    for data in ("tracker", "planner"):
        ev = meta["evaluation"][data]
        if not ev:
            continue
        rows = (("route_known", "route known"), ("route_unknown", "route unknown"), ("constant_velocity", "constant velocity"))
        for name, row in rows:
            e = ev[name]
            table.add_row(data, row, *(f"{e[k]:.3f}" for k in ("ade", "fde", "error_1s", "error_2s", "error_5s")))
        speeds.append(f"{data}: true {ev['mean_speed']['true']:.2f}, "
                      + ", ".join(f"{row} {ev['mean_speed'][name]:.2f}" for name, row in rows))
    console.print(table)
    console.print("mean speed over the 10 s (m/s): " + "; ".join(speeds))
    console.print(f"tracker trajectories: {counts['trajectories_kept']} kept, {counts['trajectories_dropped']} "
                  f"dropped; planner: {counts['planner_episodes']} episodes, {counts['planner_trajectories']} vessel "
                  f"trajectories; windows: {counts['train_windows']} train ({counts['planner_train_windows']} planner), "
                  f"{counts['validation_windows']} + {counts['planner_validation_windows']} validation; "
                  f"dataset {times['dataset']:.1f} s, planner episodes {times['planner_episodes']:.1f} s, "
                  f"training {times['training']:.1f} s")
    written = training.resolve_output(out)
    console.print(f"weights: [bold]{written}[/bold]\nmetadata: [bold]{written.with_suffix('.json')}[/bold]")


if __name__ == "__main__":
    app()
