"""The ``biased-mppi`` command line. Heavy imports happen inside the commands, so that ``bench``
can configure XLA threads before JAX loads and ``--help`` stays instant."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Biased-MPPI: sampling-based MPC in JAX.")
console = Console()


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
    warmup: int = typer.Option(30, min=1, help="Untimed warm-up calls."),
    timed: int = typer.Option(50, min=5, help="Timed calls (median reported)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
    json_file: Path | None = typer.Option(None, help="Also write the peer-harness JSON to this file."),
    cpu: int | None = typer.Option(None, help="Pin the process to this CPU core (Linux)."),
):
    """Time one controller step on the peer benchmark's problem (T = 50, one thread, closed loop)."""
    ks = _parse_ints(samples, "--samples")
    mode_list = [m.strip() for m in modes.split(",") if m.strip()]
    for m in mode_list:
        if m not in ("classic", "biased"):
            raise typer.BadParameter(f"unknown mode {m!r}; use classic and/or biased")
    import sys

    from biased_mppi import benchmarking

    if "jax" in sys.modules:
        console.print("[yellow]JAX was imported before the benchmark: XLA may use several threads[/yellow]")
    benchmarking.single_thread_env()
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})

    def progress(row):
        if not as_json:
            console.print(f"  {row['mode']:>8} K={row['K']:<6} {row['median_ms']:.3f} ms")

    rows = benchmarking.run_benchmark(ks, mode_list, warmup, timed, progress)
    report = benchmarking.peer_json(rows)
    if json_file is not None:
        json_file.parent.mkdir(parents=True, exist_ok=True)
        json_file.write_text(json.dumps(report, indent=1))
    if as_json:
        print(json.dumps(report))
        return
    table = Table(title=f"controller step, T = 50, one thread (jax {report['jax']})")
    for col in ("mode", "K", "median ms", "CPU ms", "p10-p90 ms", "closed-loop cost", "final |angle|"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["mode"], str(r["K"]), f"{r['median_ms']:.3f}", f"{r['cpu_median_ms']:.3f}",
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
    rows = [r for r in store.rows if tuple((r["scenario"], r["method"], r["K"], r["seed"])) in set(map(tuple, specs))]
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

    with console.status("rendering the table and figures..."):
        written = render(out, rows, QubeScenario(num_steps=steps))
    from rich.markdown import Markdown

    console.print(Markdown((out / "table.md").read_text()))
    for name, path in written.items():
        console.print(f"{name}: [bold]{path}[/bold]")


@app.command("thrown-box")
def thrown_box(
    runs: int = typer.Option(10, min=1, help="Runs (seeds, one random throw each) per method and K; the paper ran 10."),
    samples: str = typer.Option("300", help="Comma-separated K values (the paper: 300)."),
    methods: str = typer.Option("biased,classic", help="Comma-separated methods."),
    out: Path = typer.Option(Path("results/thrown-box"), help="Results folder (created; resumed if it exists)."),
    jobs: int = typer.Option(1, min=1, help="Worker processes (a run takes well under a second; one is plenty)."),
    frames: int = typer.Option(60, min=2, help="Frames per animation (GIF)."),
):
    """The paper's thrown-box experiment (Sec. VI) in simulation: campaign, table, Fig. 8 and one GIF per method."""
    ks = _parse_ints(samples, "--samples")
    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    out = _out_dir(out)
    rows = _run_campaign_cli("thrown-box", {}, method_list, ks, runs, out, jobs)
    from biased_mppi.reports.thrown_box import render
    from biased_mppi.scenarios.thrown_box import ThrownBoxScenario

    with console.status("rendering the table, Fig. 8 and the animations..."):
        written = render(out, rows, ThrownBoxScenario(), frames=frames)
    from rich.markdown import Markdown

    console.print(Markdown((out / "table.md").read_text()))
    for name, path in written.items():
        console.print(f"{name}: [bold]{path}[/bold]")


if __name__ == "__main__":
    app()
