"""``biased-mppi train-predictor``: regenerate the canal experiment's learned trajectory predictor
(``paper.predictor_training``) and compare it with the constant-velocity baseline."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from biased_mppi.cli.output import console, fail, show_table

__all__ = ["train_predictor"]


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
    """Regenerate the vessel-trajectory dataset (tracker-driven single vessels and goal-directed canal episodes of our
    planners), train the route-conditioned, interaction-aware learned trajectory predictor (the canal experiment's learned ancillary, Sec. V-B)
    and compare it with the constant-velocity baseline on the held-out trajectories."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from biased_mppi.paper import predictor_training as training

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
                text = (f"{info['method']} seed {info['seed']}: {info['steps']} steps" if info.get("kept", True)
                        else f"{info['method']} seed {info['seed']}: not goal-directed, skipped")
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
        rows = (("route_known", "route known"), ("route_unknown", "route unknown"),
                *((("no_neighbours", "route known, others hidden"),) if "no_neighbours" in ev else ()),
                ("constant_velocity", "constant velocity"))
        for name, row in rows:
            e = ev[name]
            table.add_row(data, row, *(f"{e[k]:.3f}" for k in ("ade", "fde", "error_1s", "error_2s", "error_5s")))
        speeds.append(f"{data}: true {ev['mean_speed']['true']:.2f}, "
                      + ", ".join(f"{row} {ev['mean_speed'][name]:.2f}" for name, row in rows))
    show_table(table)
    console.print("mean speed over the 10 s (m/s): " + "; ".join(speeds))
    console.print(f"tracker trajectories: {counts['trajectories_kept']} kept, {counts['trajectories_dropped']} "
                  f"dropped; planner: {counts['planner_episodes']} episodes kept ({counts.get('planner_episodes_not_kept', 0)} "
                  f"not goal-directed), {counts['planner_trajectories']} vessel trajectories; windows: {counts['train_windows']} train ({counts['planner_train_windows']} planner), "
                  f"{counts['validation_windows']} + {counts['planner_validation_windows']} validation; "
                  f"dataset {times['dataset']:.1f} s, planner episodes {times['planner_episodes']:.1f} s, "
                  f"training {times['training']:.1f} s")
    written = training.resolve_output(out)
    console.print(f"weights: [bold]{written}[/bold]\nmetadata: [bold]{written.with_suffix('.json')}[/bold]")
