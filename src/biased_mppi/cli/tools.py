"""The commands that are not campaigns: ``demo``, ``bench`` and ``train-predictor``."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer
from rich.table import Table

from biased_mppi.cli.output import console, fail, parse_ints, parse_names, show_table

__all__ = ["demo", "bench", "train_predictor"]

# The demo's methods as a table reader should read them: "classic" here is the information-theoretic
# weighting with a fixed lambda, not the paper experiments' "classic" (their weighting, Gaussian samples only).
DEMO_LABELS = {"classic": "classic MPPI (information-theoretic weights, fixed lambda)",
               "biased": "Biased-MPPI (LQR + energy ancillaries, lambda from eta)"}


def _writable_file(out: Path, example: str) -> Path:
    """``out``, a file whose folder exists (created now) — checked before anything is computed."""
    if out.exists() and out.is_dir():
        raise typer.BadParameter(f"--out {out} is a directory; give a file name such as {out / example}")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise typer.BadParameter(f"--out {out}: cannot create its folder ({e.strerror})") from None
    if not os.access(out.parent, os.W_OK):
        raise typer.BadParameter(f"--out {out}: its folder is not writable")
    return out


def demo(
    out: Path = typer.Option(Path("demo.png"), help="Where to write the figure (PNG); its folder is created."),
    samples: int = typer.Option(8, min=1, help="K, samples per step for both methods (Biased-MPPI needs K >= 3: "
                                               "two ancillary samples + 1)."),
    horizon: int = typer.Option(30, min=2, help="T, planning horizon in steps (dt = 0.05 s)."),
    runs: int = typer.Option(10, min=1, help="Episodes (seeds) per method."),
    steps: int = typer.Option(200, min=20, help="Steps per episode (200 = 10 s)."),
    fan_step: int = typer.Option(12, min=0, help="Step whose samples the fan shows."),
):
    """gymnasium's Pendulum-v1 swing-up: classic MPPI vs Biased-MPPI at a small K, planning with our JAX model
    of it. Prints a table, writes a figure."""
    _writable_file(out, "demo.png")
    import time

    import jax
    import numpy as np

    from biased_mppi.envs import pendulum as gym_pendulum
    from biased_mppi.plotting.demo import demo_figure
    from biased_mppi.scenarios import gym_pendulum as scen

    try:  # every controller first: a bad K fails here, before any episode runs
        controllers = {method: scen.make_controller(method, samples, horizon) for method in scen.METHODS}
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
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
    k = min(fan_step, steps - 1)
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

    from rich.console import Console

    ks = parse_ints(samples, "--samples")
    mode_list = parse_names(modes)
    for m in mode_list:
        if m not in ("classic", "biased"):
            raise typer.BadParameter(f"unknown mode {m!r}; use classic and/or biased")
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
    table = Table(title=f"controller step, T = 50, one thread on {where} (jax {report['jax']}, {report['device']})")
    for col in ("mode", "K", "median ms", "CPU/wall", "p10-p90 ms", "closed-loop cost", "final |angle|"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["mode"], str(r["K"]), f"{r['median_ms']:.3f}", f"{r['cpu_per_wall']:.2f}",
                      f"{r['p10_ms']:.3f}-{r['p90_ms']:.3f}", f"{r['closed_loop_cost']:.1f}", f"{r['final_abs_th']:.3f}")
    show_table(table)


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

    if out is not None and out.exists() and not out.is_dir() and out.suffix != ".npz":
        raise typer.BadParameter(f"--out {out} exists and is not an .npz file or a folder")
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

        try:
            meta = training.train(out, seed=seed, progress=progress, **options)
        except ValueError as e:
            fail(str(e))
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
    show_table(table)
    console.print("mean speed over the 10 s (m/s): " + "; ".join(speeds))
    console.print(f"tracker trajectories: {counts['trajectories_kept']} kept, {counts['trajectories_dropped']} "
                  f"dropped; planner: {counts['planner_episodes']} episodes, {counts['planner_trajectories']} vessel "
                  f"trajectories; windows: {counts['train_windows']} train ({counts['planner_train_windows']} planner), "
                  f"{counts['validation_windows']} + {counts['planner_validation_windows']} validation; "
                  f"dataset {times['dataset']:.1f} s, planner episodes {times['planner_episodes']:.1f} s, "
                  f"training {times['training']:.1f} s")
    written = training.resolve_output(out)
    console.print(f"weights: [bold]{written}[/bold]\nmetadata: [bold]{written.with_suffix('.json')}[/bold]")
