"""The library's commands that are not campaigns: ``demo`` and ``bench`` (``train-predictor``, the canal
experiment's predictor, is the paper's: ``paper.cli.training``).

``demo`` and ``bench`` declare their options (``DEMO_OPTIONS``, ``BENCH_OPTIONS``) as the campaign commands
declare theirs (``biased_mppi.options.Option``, ``cli.options``), and check every one, the output paths and the
controllers before they create or run anything."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import typer
from rich.table import Table

from biased_mppi.cli.options import command
from biased_mppi.cli.output import console, fail, parse_ints, parse_names, show_table
from biased_mppi.options import Option

__all__ = ["demo", "bench"]

# The demo's methods as a table reader should read them: "classic" here is the information-theoretic
# weighting with a fixed lambda, not the paper experiments' "classic" (their weighting, Gaussian samples only).
DEMO_LABELS = {"classic": "classic MPPI (information-theoretic weights, fixed lambda)",
               "biased": "Biased-MPPI (LQR + energy ancillaries, lambda from eta)"}


def _output_file(out: Path, flag: str, example: str, suffixes: Sequence[str] | None = None) -> Path:
    """``out`` if a file can be written there: not a folder, a known format (``suffixes``), and files can be
    created in its nearest existing folder. Nothing is left behind (the caller makes the folder once every
    check passed)."""
    if out.is_dir():
        raise typer.BadParameter(f"{flag} {out} is a directory; give a file name such as {out / example}")
    if suffixes is not None and out.suffix.lower().lstrip(".") not in suffixes:
        raise typer.BadParameter(f"{flag} {out}: unknown format {out.suffix or '(none)'!r}; end it with one of "
                                 + ", ".join(f".{s}" for s in sorted(suffixes)))
    folder = out.absolute().parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise typer.BadParameter(f"{flag} {out}: {folder} is a file, not a folder")
    try:  # a write probe (os.access says yes to root in /proc); the file vanishes when closed
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise typer.BadParameter(f"{flag} {out}: cannot create files in {folder} ({e.strerror})") from None
    return out


def _figure_formats() -> tuple[str, ...]:
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(FigureCanvasBase.get_supported_filetypes())


DEMO_OPTIONS = (
    Option("out", Path, Path("demo.png"), "Where to write the figure (.png, or another format matplotlib writes, "
                                          "e.g. .pdf, .svg); its folder is created."),
    Option("samples", int, 8, "K, samples per step for both methods (Biased-MPPI needs K >= 3: two ancillary "
                              "samples + 1).", minimum=1),
    Option("horizon", int, 30, "T, planning horizon in steps (dt = 0.05 s).", minimum=2),
    Option("runs", int, 10, "Episodes (seeds) per method.", minimum=1),
    Option("steps", int, 200, "Steps per episode (200 = 10 s; the swing-up criterion looks at the last 20).",
           minimum=20),
    Option("fan_step", int, 12, "Step whose samples the fan shows (below --steps).", minimum=0),
)


def _demo(out: Path, samples: int, horizon: int, runs: int, steps: int, fan_step: int) -> None:
    if fan_step >= steps:
        raise typer.BadParameter(f"--fan-step must be below --steps ({steps}), got {fan_step}")
    _output_file(out, "--out", "demo.png", _figure_formats())
    import time

    import jax
    import numpy as np

    from biased_mppi.envs import pendulum as gym_pendulum
    from biased_mppi.plotting.demo import demo_figure
    from biased_mppi.demos import gym_pendulum as scen

    try:  # every controller first: a bad K fails here, before any episode runs
        controllers = {method: scen.make_controller(method, samples, horizon) for method in scen.METHODS}
    except ValueError as e:
        raise typer.BadParameter(f"--samples {samples}: {e}") from None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        fail(f"--out {out}: cannot create its folder ({e.strerror})")
    seeds = list(range(runs))
    table = Table(title=f"gymnasium {gym_pendulum.ENV_ID} swing-up from hanging down, K = {samples}, T = {horizon}, "
                        f"{runs} runs of {steps * 0.05:g} s (total cost: gymnasium's)")
    for col in ("method", "swung up", "median total cost", "IQR total cost", "median final |angle|", "time"):
        table.add_column(col, justify="right")
    angles, swung, episodes = {}, {}, {}
    for method, ctrl in controllers.items():
        t0 = time.perf_counter()
        with console.status(f"running {runs} {method} episodes against gymnasium's {gym_pendulum.ENV_ID} "
                            f"(one env per run, seeds 0..{runs - 1})..."):
            ep = gym_pendulum.run_seeds(ctrl, seeds, steps)
        m = scen.gym_metrics(ep.states, ep.rewards)
        q1, q3 = np.percentile(m.total_cost, [25, 75])
        table.add_row(DEMO_LABELS.get(method, method), f"{int(m.swung_up.sum())}/{runs}",
                      f"{np.median(m.total_cost):.1f}", f"{q1:.1f}-{q3:.1f}", f"{np.median(m.final_angle):.3f} rad",
                      f"{time.perf_counter() - t0:.1f} s")
        angles[method] = ep.states[:, :, 0]
        swung[method] = m.swung_up
        episodes[method] = (ctrl, ep)
    show_table(table)

    # Replay one step of the first Biased-MPPI run with every sample recorded.
    ctrl, ep = episodes["biased"]
    k = fan_step
    cstate = jax.tree.map(lambda a: a[0, k], ep.controller_states)
    _, _, info = ctrl.recording().step(cstate, ep.states[0, k])
    times = np.arange(horizon + 1) * 0.05
    fan = dict(times=times, angles=np.asarray(info.sampled_states[:, :, 0]), costs=np.asarray(info.costs),
               plan=np.asarray(info.planned_states[:, 0]), highlight=list(range(ctrl.num_ancillary)),
               labels=list(ctrl.source_names[: ctrl.num_ancillary]), step=k)
    share = dict(zip(ctrl.source_names, np.asarray(info.shares).round(3).tolist()))
    console.print(f"weight share per proposal at step {k}: {share}")
    demo_figure(out, 0.05, angles, swung, fan,
                title=f"gymnasium's {gym_pendulum.ENV_ID} swing-up from hanging down (our JAX model in the planner), "
                      f"K = {samples}, T = {horizon}")
    console.print(f"figure written to [bold]{out}[/bold]")


demo = command("demo", "gymnasium's Pendulum-v1 swing-up: classic MPPI vs Biased-MPPI at a small K, planning with "
                       "our JAX model of it. Prints a table, writes a figure.", DEMO_OPTIONS, _demo)


def _allowed_cores() -> tuple[int, ...] | None:
    """The cores this process may run on (None where the platform cannot say: any --cpu passes)."""
    return tuple(sorted(os.sched_getaffinity(0))) if hasattr(os, "sched_getaffinity") else None


BENCH_OPTIONS = (
    Option("samples", str, "100,1000,4000", "Comma-separated K values (Biased-MPPI needs K >= 3)."),
    Option("modes", str, "classic,biased", "Comma-separated modes: classic, biased."),
    Option("samplers", str, "white", "Comma-separated samplers: white (the peers' setting), knots (a knot every 5 "
                                     "steps; biased mode only)."),
    Option("warmup", int, 30, "Untimed warm-up calls.", minimum=1),
    Option("timed", int, 50, "Timed calls (median reported).", minimum=5),
    Option("json", bool, False, "Print only JSON on stdout (notes go to stderr)."),
    Option("json_file", Path, None, "Also write the peer-harness JSON to this file (its folder is created)."),
    Option("cpu", int, None, "The core to run on (default: the lowest this process may use).",
           choices=_allowed_cores),
)


def _bench(samples: str, modes: str, samplers: str, warmup: int, timed: int, json: bool, json_file: Path | None,
           cpu: int | None) -> None:
    import json as jsonlib
    import sys

    from rich.console import Console

    ks = parse_ints(samples, "--samples")
    mode_list = parse_names(modes)
    for m in mode_list:
        if m not in ("classic", "biased"):
            raise typer.BadParameter(f"unknown mode {m!r}; use classic and/or biased")
    if json_file is not None:
        _output_file(json_file, "--json-file", "bench.json")
    from biased_mppi import benchmarking

    sampler_list = parse_names(samplers)
    for s in sampler_list:
        if s not in benchmarking.SAMPLERS:
            raise typer.BadParameter(f"unknown sampler {s!r}; use {', '.join(benchmarking.SAMPLERS)}")
    if not any(m != "classic" or s == "white" for m in mode_list for s in sampler_list):
        raise typer.BadParameter("nothing to time: the classic mode has no density for knot noise; add --modes "
                                 "biased or --samplers white")
    notes = Console(stderr=True)
    if benchmarking.backend_started():
        notes.print("[yellow]JAX's backend started before the benchmark: its XLA thread flags may not apply "
                    "(the process is still pinned to one core)[/yellow]")
    benchmarking.single_thread_env()
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    pinned = benchmarking.pin_to_one_core(cpu)  # before JAX starts its threads: they inherit the core

    def progress(row):
        if not json:
            console.print(f"  {row['mode']:>14} K={row['K']:<6} {row['median_ms']:.3f} ms")

    try:
        try:  # every controller first: a K too small for a mode fails here, before anything is timed
            cases = benchmarking.benchmark_cases(ks, mode_list, sampler_list)
        except ValueError as e:
            raise typer.BadParameter(f"--samples {samples}: {e}") from None
        if json_file is not None:
            try:
                json_file.parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                fail(f"--json-file {json_file}: cannot create its folder ({e.strerror})")
        rows = benchmarking.run_benchmark(cases, warmup, timed, progress)
    finally:
        if affinity is not None:
            os.sched_setaffinity(0, affinity)  # the caller (a test runner, a notebook) keeps its cores
    report = benchmarking.peer_json(rows)
    report["pinned_cpu"] = pinned
    if json_file is not None:
        json_file.write_text(jsonlib.dumps(report, indent=1))
    if json:
        sys.stdout.write(jsonlib.dumps(report) + "\n")
        return
    where = f"core {pinned}" if pinned is not None else "unpinned"
    table = Table(title=f"controller step, T = 50, one thread on {where} (jax {report['jax']}, {report['device']})")
    for col in ("mode", "K", "median ms", "CPU/wall", "p10-p90 ms", "closed-loop cost", "final |angle|"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["mode"], str(r["K"]), f"{r['median_ms']:.3f}", f"{r['cpu_per_wall']:.2f}",
                      f"{r['p10_ms']:.3f}-{r['p90_ms']:.3f}", f"{r['closed_loop_cost']:.1f}", f"{r['final_abs_th']:.3f}")
    show_table(table)


bench = command("bench", "Time one controller step on the peer benchmark's problem (T = 50, one thread on one core, "
                         "closed loop).", BENCH_OPTIONS, _bench)
