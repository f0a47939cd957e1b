"""Render the thrown-box experiment's folder: table.md, fig8.png, run_<method>.gif.

The title and the first note name the sampling both methods ran with (``ThrownBoxScenario.sampling``);
rows of another sampling than the scenario's are refused (one folder, one sampling).

table.md: collisions per method and K ("n/N", beside the paper's 6/10 for MPPI and 0/10 for
Biased-MPPI, with a one-sided Fisher exact test), then median [IQR] of the clearance and the time to
the goal and the rates (``paper.reports.stats.markdown_table``).

fig8.png (the paper's Fig. 8) and the GIFs replay one seed with every method: the lowest seed where
MPPI collides and Biased-MPPI does not, else the lowest seed where MPPI collides, else the first one.
Fig. 8 shows, for each method, the 50 lowest-cost sampled trajectories of the control step at which
the box lands (its first estimate at rest on the path), coloured by cost. The replay re-runs the
episodes (a few seconds; the runs are deterministic given the seed) and records that step's samples;
its data are saved next to the figures (replay_<method>.npz) so that re-rendering needs no simulation.

Methods are named by id (``mppi``, ``biased``), or as a folder written before the rename names them
(``spellings``: ``run_classic.gif``, ``replay_classic.npz``, ``trajectories/classic-...``, ``classic`` in
the tables).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from biased_mppi.models import unicycle
from biased_mppi.paper.reports.stats import contrast_seed, markdown_table
from biased_mppi.paper.scenarios.thrown_box import (
    BOX_RADIUS, COST_MARGIN, GOAL, METRICS, RATE_METRICS, ROBOT_RADIUS, SUBSTEPS, BoxEstimate, ThrownBoxScenario,
    box_state, clearances,
)
from biased_mppi.sampling_presets import PRESETS

__all__ = ["render", "compare", "render_loop", "loop_table", "LOOP_FIGURES", "collision_table", "sampling_of", "choose_seed", "replay_run", "save_replay", "load_replay"]

PAPER_COLLISIONS = {"mppi": "6/10", "biased": "0/10"}
METHOD_ORDER = ("biased", "mppi")
# The figures of a folder run through ROS 2 (``ThrownBoxScenario(loop="ros2")``), in report order.
LOOP_FIGURES = (("paths.png", "Every throw's robot path (the simulator's ground truth) per method; runs that hit "
                              "the box in red."),
                ("loop.png", "The control loop per run: latency from the state's stamp to the command's "
                             "publication (99th percentile), the controller step's compute time (median), missed "
                             "deadlines."))


def _fisher_less(ours: tuple[int, int], theirs: tuple[int, int]) -> float:
    """One-sided Fisher exact p-value that ``ours`` (hits, n) collides less often than ``theirs``."""
    from scipy.stats import fisher_exact

    (a, n), (b, m) = ours, theirs
    return float(fisher_exact([[a, n - a], [b, m - b]], alternative="less").pvalue)


def collision_table(rows: list[dict], spellings: dict[str, str] | None = None) -> str:
    """Markdown: per method and K (named as ``spellings`` says: module docstring), collisions n/N (the
    paper's beside), min clearance and time to goal."""
    spellings = spellings or {}
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["K"]), []).append(r)
    head = ["method", "K", "collisions (ours)", "collisions (paper, real robot)", "min clearance [m] median (min-max)",
            "time to goal [s] median (min-max)", "reached"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = sorted(groups, key=lambda g: (g[1] or 0, METHOD_ORDER.index(g[0]) if g[0] in METHOD_ORDER else 9))
    for method, k in order:
        g = groups[(method, k)]
        hits = sum(bool(r["collision"]) for r in g)
        clear = np.asarray([r["min_clearance"] for r in g], float)
        ttg = np.asarray([r["time_to_goal"] for r in g], float)
        ttg = ttg[np.isfinite(ttg)]
        ttg_cell = f"{np.median(ttg):.1f} ({ttg.min():.1f}-{ttg.max():.1f})" if ttg.size else "-"
        lines.append(
            f"| {spellings.get(method, method)} | {k} | {hits}/{len(g)} | {PAPER_COLLISIONS.get(method, '-')} | "
            f"{np.median(clear):.2f} ({clear.min():.2f} to {clear.max():.2f}) | {ttg_cell} | "
            f"{sum(bool(r['reached']) for r in g)}/{len(g)} |"
        )
    tests = []
    for (method, k) in order:
        if method == "biased" and ("mppi", k) in groups:
            b, c = groups[("biased", k)], groups[("mppi", k)]
            p = _fisher_less((sum(r["collision"] for r in b), len(b)), (sum(r["collision"] for r in c), len(c)))
            tests.append(f"K = {k}: one-sided Fisher exact test, H1: Biased-MPPI collides less often than MPPI: "
                         f"p = {p:.2g}")
    return "\n".join(lines + ([""] + tests if tests else []))


def sampling_of(rows: list[dict]) -> set[str]:
    """The sampling presets the rows were run with (rows from before the option existed: white)."""
    return {(r.get("config") or {}).get("sampling", "white") for r in rows}


def choose_seed(rows: list[dict]) -> int:
    """The lowest seed where MPPI fails and Biased-MPPI does not (see ``contrast_seed``)."""
    return contrast_seed(rows, lambda r: r["collision"], baseline="mppi")


def replay_run(scenario: ThrownBoxScenario, method: str, num_samples: int, seed: int) -> dict:
    """Re-run one episode and record every sample at the step the box lands."""
    import jax


    ctrl, run = scenario.episode_fn(method, num_samples)
    ep = run(seed)
    throw = ep.throw
    n = scenario.num_steps
    dt = unicycle.DT
    k = int(min(n - 1, math.ceil(float(throw.landing_time) / dt - 1e-6)))
    recorder = ctrl.recording()
    cstate = jax.tree.map(lambda a: a[k], ep.controller_states)
    estimate = BoxEstimate(ep.box_position[k], ep.box_velocity[k])
    _, _, info = recorder.step(cstate, ep.states[k], estimate)
    states = np.asarray(ep.states, np.float64)
    times = np.arange(n + 1) * dt
    _, gaps = clearances(states, throw)
    braking = ctrl.source_names.index("braking") if "braking" in ctrl.source_names else None
    return dict(
        method=method, seed=seed, K=num_samples, step=k, time=k * dt, states=states, times=times,
        box_positions=np.asarray(box_state(throw, times).position, np.float64),
        box_velocities=np.concatenate([np.asarray(ep.box_velocity, np.float64), np.zeros((1, 2))]),
        planned=np.asarray(ep.planned_states, np.float64)[:, :, :2], gaps=gaps[::SUBSTEPS],
        samples=np.asarray(info.sampled_states, np.float64)[:, :, :2], costs=np.asarray(info.costs, np.float64),
        braking=braking, share=None if braking is None else float(info.shares[braking]),
        plan=np.asarray(info.planned_states, np.float64)[:, :2], collided=bool(gaps.min() < 0.0), dt=dt,
        throw_step=int(math.floor(float(throw.time) / dt)),
    )


def save_replay(path: Path, data: dict) -> None:
    """``replay``'s data as an .npz (no pickles: a missing braking sample is -1, its share NaN)."""
    data = dict(data, braking=-1 if data["braking"] is None else data["braking"],
                share=math.nan if data["share"] is None else data["share"])
    np.savez(path, **data)


def load_replay(path: Path, seed: int, num_samples: int, method: str | None = None) -> dict | None:
    """The saved replay of (seed, K), or None if there is none (or it is of another seed or K); method: the
    id it is returned under (default: the name saved in it)."""
    if not Path(path).exists():
        return None
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    if int(data["seed"]) != seed or int(data["K"]) != num_samples:
        return None
    for key in ("seed", "K", "step", "throw_step", "braking"):
        data[key] = int(data[key])
    for key in ("time", "dt", "share"):
        data[key] = float(data[key])
    data.update(method=method or str(data["method"]), collided=bool(data["collided"]),
                braking=None if data["braking"] < 0 else data["braking"],
                share=None if math.isnan(data["share"]) else data["share"])
    return data


def render(out: Path, rows: list[dict], scenario: ThrownBoxScenario | None = None, replay: bool = True,
           frames: int = 60, spellings: dict[str, str] | None = None) -> dict[str, Path]:
    """Write the table and figures of ``rows`` into ``out``; returns what was written.

    replay: re-run the replayed episodes whose saved data (replay_<method>.npz) are missing;
    False renders from saved data only and skips the figures when they are missing. spellings: {method:
    the name the folder's results file gives it} (module docstring)."""
    from biased_mppi.paper.plotting.thrown_box import METHOD_TITLES, animate_run, fig8

    out = Path(out)
    scenario = scenario or ThrownBoxScenario()
    spellings = spellings or {}
    if scenario.loop != "in-process":
        return render_loop(out, rows, scenario, spellings)
    ran = sampling_of(rows)
    if ran - {scenario.sampling}:
        raise ValueError(f"the rows were run with sampling {sorted(ran)}, the scenario samples with "
                         f"{scenario.sampling!r}: one folder, one sampling")
    written = {}
    sampler, plan_filter = scenario.sampler_and_filter()
    header = (
        f"# Thrown box (paper Sec. VI), simulated unicycle: sampling {scenario.sampling}\n\n"
        f"Both methods sample with `{scenario.sampling}`: {PRESETS[scenario.sampling].description} "
        f"(`{sampler!r}`, plan filter `{plan_filter!r}`).\n\n"
        f"Collision: the robot disc (radius {ROBOT_RADIUS} m) overlaps the true box (radius {BOX_RADIUS} m). "
        f"The cost penalises being within {BOX_RADIUS + COST_MARGIN:.1f} m of the *predicted* box "
        "(constant velocity from the current estimate). Time to goal: within 0.2 m of the goal. The paper's "
        "numbers are from ten runs on the real Jackal.\n\n"
    )
    summary = markdown_table(rows, METRICS, RATE_METRICS, spellings=spellings)
    (out / "table.md").write_text(header + collision_table(rows, spellings) + "\n\nMedian [IQR] over the runs:\n\n"
                                  + summary + "\n")
    written["table"] = out / "table.md"
    methods = [m for m in METHOD_ORDER if any(r["method"] == m for r in rows)]
    if not methods:
        return written
    seed = choose_seed(rows)
    runs = {}
    for m in methods:
        k = sorted({r["K"] for r in rows if r["method"] == m})[-1]
        saved = out / f"replay_{spellings.get(m, m)}.npz"
        runs[m] = load_replay(saved, seed, k, method=m)
        if runs[m] is None:
            if not replay:
                return written
            runs[m] = replay_run(scenario, m, k, seed)
            save_replay(saved, {**runs[m], "method": spellings.get(m, m)})
    panels = []
    for m in methods:
        r = runs[m]
        panels.append(dict(method=m, time=r["time"], robot=r["states"][r["step"]], trail=r["states"][: r["step"] + 1, :2],
                           box=r["box_positions"][r["step"]], box_velocity=r["box_velocities"][r["step"]],
                           samples=r["samples"], costs=r["costs"], plan=r["plan"], braking=r["braking"], share=r["share"],
                           collided=r["collided"]))
    fig8(out / "fig8.png", panels, GOAL, ROBOT_RADIUS, BOX_RADIUS, BOX_RADIUS + COST_MARGIN,
         title=f"Sampled trajectories when the box lands (seed {seed}, K = {runs[methods[0]]['K']}), coloured by cost")
    written["fig8"] = out / "fig8.png"
    for m in methods:
        r = runs[m]
        path = out / f"run_{spellings.get(m, m)}.gif"
        animate_run(path, r["times"], r["states"], r["box_positions"], r["box_velocities"], r["planned"], GOAL,
                    ROBOT_RADIUS, BOX_RADIUS, BOX_RADIUS + COST_MARGIN, r["dt"], r["gaps"],
                    title=f"{METHOD_TITLES.get(m, m)}, seed {seed}", frames=frames,
                    focus=(r["throw_step"] - 3, r["step"] + 15))
        written[f"run_{spellings.get(m, m)}"] = path
    return written


def loop_table(rows: list[dict], spellings: dict[str, str] | None = None) -> str:
    """Markdown: the control loop's figures per method and K (over the runs: medians, the worst p99, sums);
    methods named as ``spellings`` says (module docstring)."""
    spellings = spellings or {}
    head = ["method", "K", "runs", "missed deadlines (sum)", "latency p50 [ms] (median)", "latency p99 [ms] (worst)",
            "compute p50 [ms] (median)", "compute p99 [ms] (worst)", "dropped messages (sum)", "stale cycles (sum)",
            "watchdog stops (sum)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((spellings.get(r["method"], r["method"]), r["K"]), []).append(r)

    def values(g, key):
        v = np.asarray([r.get(key) for r in g if r.get(key) is not None], float)
        return v[np.isfinite(v)]

    def cell(v, fn, fmt="{:.1f}"):
        return fmt.format(fn(v)) if v.size else "-"

    for (method, k), g in sorted(groups.items(), key=lambda item: (item[0][1] or 0, str(item[0][0]))):
        lines.append(" | ".join([
            f"| {method}", str(k), str(len(g)), cell(values(g, "missed_deadlines"), np.sum, "{:.0f}"),
            cell(values(g, "latency_p50_ms"), np.median), cell(values(g, "latency_p99_ms"), np.max),
            cell(values(g, "compute_p50_ms"), np.median, "{:.2f}"), cell(values(g, "compute_p99_ms"), np.max, "{:.2f}"),
            cell(values(g, "dropped_messages"), np.sum, "{:.0f}"), cell(values(g, "stale_cycles"), np.sum, "{:.0f}"),
            cell(values(g, "watchdog_stops"), np.sum, "{:.0f}")]) + " |")
    return "\n".join(lines)


def render_loop(out: Path, rows: list[dict], scenario: ThrownBoxScenario,
                spellings: dict[str, str] | None = None) -> dict[str, Path]:
    """A folder run through ROS 2 (``biased_mppi.paper.ros.campaign``): table.md (collisions, the loop's figures,
    the metrics), paths.png from the saved trajectories, loop.png (``LOOP_FIGURES``); methods named as
    ``spellings`` says (module docstring)."""
    spellings = spellings or {}
    from biased_mppi.paper.plotting.campaign import box_plots
    from biased_mppi.paper.plotting.thrown_box import run_paths

    out = Path(out)
    written = {}
    header = (
        f"# Thrown box (paper Sec. VI) through ROS 2: sampling {scenario.sampling}\n\n"
        f"The controller ran as a ROS 2 lifecycle node at {scenario.rate_hz:g} Hz and the robot as a separate "
        f"simulator process: a unicycle base (exact arcs, a {scenario.watchdog_s:g} s command watchdog) whose motion "
        f"capture published the robot's and the box's poses at {scenario.mocap_hz:g} Hz (position noise "
        f"{scenario.pose_noise:g} m); the node estimated the box's velocity from its poses. Collision: the robot disc "
        f"(radius {ROBOT_RADIUS} m) overlaps the true box (radius {BOX_RADIUS} m), from the simulator's ground truth. "
        "The paper's numbers are from ten runs on the real Jackal.\n\n"
    )
    summary = markdown_table(rows, METRICS, RATE_METRICS, spellings=spellings)
    (out / "table.md").write_text(header + collision_table(rows, spellings) + "\n\nThe control loop:\n\n"
                                  + loop_table(rows, spellings)
                                  + "\n\nMedian [IQR] over the runs:\n\n" + summary + "\n")
    written["table"] = out / "table.md"
    methods = [m for m in METHOD_ORDER if any(r["method"] == m for r in rows)]
    panels = []
    for m in methods:
        runs = []
        for r in sorted((r for r in rows if r["method"] == m), key=lambda r: r["seed"]):
            saved = out / "trajectories" / f"{spellings.get(m, m)}-K{r['K']}-seed{r['seed']}.npz"
            if not saved.is_file():
                continue
            with np.load(saved) as f:
                path = f["trajectory"][:, 1:3]
            runs.append(dict(seed=r["seed"], path=path, collided=bool(r["collision"]),
                             landing=np.asarray(scenario.throw(r["seed"]).landing, np.float64)))
        if runs:
            panels.append(dict(method=m, runs=runs))
    if panels:
        run_paths(out / "paths.png", panels, GOAL, ROBOT_RADIUS, BOX_RADIUS,
                  title=f"Thrown box through ROS 2, K = {', '.join(str(k) for k in sorted({r['K'] for r in rows}))}")
        written["paths"] = out / "paths.png"
    if rows:
        box_plots(out / "loop.png", rows, ["latency_p99_ms", "compute_p50_ms", "missed_deadlines"],
                  labels={"latency_p99_ms": "latency p99 [ms]", "compute_p50_ms": "compute time p50 [ms]",
                          "missed_deadlines": "missed deadlines per run"}, methods=methods, names=spellings)
        written["loop"] = out / "loop.png"
    return written


# ---------------------------------------------------------------------- beside the paper
def compare(rows: list[dict], spellings: dict[str, str] | None = None) -> str:
    """Ours beside the paper's collisions (MPPI 6/10, Biased-MPPI 0/10 on the robot) per K, in one line;
    methods named as the folder names them."""
    parts = []
    for k in sorted({r["K"] for r in rows}):
        cells = []
        for m, paper in (("mppi", "6/10"), ("biased", "0/10")):
            g = [r for r in rows if r["method"] == m and r["K"] == k]
            if g:  # the method as the folder names it
                name = (spellings or {}).get(m, m)
                cells.append(f"{name} {sum(bool(r['collision']) for r in g)}/{len(g)} (paper {paper})")
        parts.append(f"K = {k}: collisions " + ", ".join(cells))
    return f"Ours (sampling {', '.join(sorted(sampling_of(rows)))}): " + "; ".join(parts) + "."
