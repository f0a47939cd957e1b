"""Render the canal experiment's folder: table.md (Table II beside the paper's), boxplots.png (the
paper's travel distance / time figure), canal.png (the map with one run's trajectories per method)
and run_<method>.gif.

table.md: per K and method, successes, deadlocks, collisions (vessel-vessel and vessel-wall) and
runs with a rule violation over all runs ("n/N"), each beside the paper's (of 50), and how many of
the vessels reached their goals (a deadlock may leave some there); then one-sided
Fisher exact tests (Biased-IA-MPPI has fewer collisions; more successes) and, for the runs that
succeeded with both methods at the same K and seed, the median travel distance and time.

boxplots.png: the distance travelled per vessel (mean over the four) and the time until all
arrived, per K and method, over the seeds that succeeded with **both** methods at that K.

canal.png and the GIFs replay one seed with both methods at the largest K both have runs at: the
lowest seed where IA-MPPI fails and Biased-IA-MPPI succeeds, else the lowest where IA-MPPI fails,
else the first. The replayed records are saved in replay.npz (the states, each vessel's own plans
and the learned predictions, float16), so that a later render (e.g. ``biased-mppi report DIR``)
draws the figures from the files alone, without simulating again; while replay.npz is there it is
reused (delete it to choose and replay a run again).

Methods are named by id (``ia-mppi``, ``biased``, ``biased-no-learned``), or as a folder written
before the rename names them (``spellings``: ``run_classic.gif``, ``classic`` in the tables).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from biased_mppi.paper.reports.replay import REPLAY_FILE, replay_key, replayed_runs
from biased_mppi.paper.reports.stats import contrast_seed, markdown_table, median_iqr, shown_k
from biased_mppi.paper.scenarios.canal import ABLATION, METRICS, RATE_METRICS, CanalScenario, wall_hits
from biased_mppi.paper.scenarios.vessel_base import vessel_hits

__all__ = ["render", "compare", "table_two", "ablation_table", "paired_rows", "predictor_table", "choose_seed", "replay_run", "PAPER_TABLE_II"]

# Paper Table II (50 runs): successes, deadlocks, collisions, runs with rule violations.
PAPER_TABLE_II = {
    50: {"ia-mppi": (34, 0, 16, 22), "biased": (40, 10, 0, 18)},
    200: {"ia-mppi": (43, 1, 6, 34), "biased": (46, 1, 3, 28)},
    500: {"ia-mppi": (47, 0, 3, 36), "biased": (49, 0, 1, 35)},
    1000: {"ia-mppi": (45, 0, 5, 36), "biased": (50, 0, 0, 33)},
    2000: {"ia-mppi": (47, 0, 3, 36), "biased": (49, 0, 1, 34)},
}
METHOD_ORDER = ("ia-mppi", "biased")
TITLES = {"ia-mppi": "IA-MPPI", "biased": "Biased-IA-MPPI"}
REPLAY_ARRAYS = ("states", "plans", "predicted", "goals", "paths")
COLUMNS = ("success", "deadlock", "collision", "rule_violation")


def _fisher(a: tuple[int, int], b: tuple[int, int], alternative: str) -> float:
    from scipy.stats import fisher_exact

    (x, n), (y, m) = a, b
    return float(fisher_exact([[x, n - x], [y, m - y]], alternative=alternative).pvalue)


def paired_rows(rows: list[dict]) -> list[dict]:
    """The rows whose (K, seed) succeeded with both methods."""
    ok: dict[tuple, set] = {}
    for r in rows:
        if r["success"]:
            ok.setdefault((r["K"], r["seed"]), set()).add(r["method"])
    both = {key for key, methods in ok.items() if {"biased", "ia-mppi"} <= methods}
    return [r for r in rows if (r["K"], r["seed"]) in both]


def table_two(rows: list[dict], spellings: dict[str, str] | None = None) -> str:
    """Markdown Table II, ours beside the paper's, with tests and the paired travel metrics (their columns
    name the methods as ``spellings`` says: module docstring)."""
    spellings = spellings or {}
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["K"], r["method"]), []).append(r)
    head = ["K", "method", "successes", "(paper)", "deadlocks", "(paper)", "collisions", "(paper)",
            "of which wall", "runs with rule violations", "(paper)", "vessels at their goals"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    tests = []
    for k in sorted({key[0] for key in groups}):
        for method in [m for m in METHOD_ORDER if (k, m) in groups]:
            g = groups[(k, method)]
            paper = PAPER_TABLE_II.get(k, {}).get(method)
            cells = [str(k), TITLES.get(method, method)]
            for i, metric in enumerate(COLUMNS):
                cells.append(f"{sum(bool(r[metric]) for r in g)}/{len(g)}")
                cells.append(f"{paper[i]}/50" if paper else "-")
                if metric == "collision":
                    cells.append(str(sum(bool(r["wall_collision"]) for r in g)))
            cells.append(f"{sum(int(r.get('arrived_count', 0)) for r in g)}/{4 * len(g)}")
            lines.append("| " + " | ".join(cells) + " |")
        if (k, "biased") in groups and (k, "ia-mppi") in groups:
            b, c = groups[(k, "biased")], groups[(k, "ia-mppi")]
            count = lambda g, m: (sum(bool(r[m]) for r in g), len(g))  # noqa: E731
            tests.append(f"- K = {k}: one-sided Fisher exact tests, Biased-IA-MPPI fewer collisions: "
                         f"p = {_fisher(count(b, 'collision'), count(c, 'collision'), 'less'):.2g}; more successes: "
                         f"p = {_fisher(count(b, 'success'), count(c, 'success'), 'greater'):.2g}")
    paired = paired_rows(rows)
    biased, baseline = (spellings.get(m, m) for m in ("biased", "ia-mppi"))
    travel = [f"| K | runs successful with both | distance [m]: {biased} | {baseline} | time [s]: {biased} "
              f"| {baseline} |", "|---|---|---|---|---|---|"]
    for k in sorted({r["K"] for r in paired}):
        cells = [str(k), str(len({r['seed'] for r in paired if r['K'] == k}))]
        for metric in METRICS[::-1]:
            for m in ("biased", "ia-mppi"):
                v = np.asarray([r[metric] for r in paired if r["K"] == k and r["method"] == m], float)
                cells.append(f"{np.median(v):.1f} [{np.percentile(v, 25):.1f}, {np.percentile(v, 75):.1f}]")
        travel.append("| " + " | ".join(cells) + " |")
    out = lines + ([""] + tests if tests else [])
    if paired:
        out += ["", "Median [IQR] over the runs that succeeded with both methods (the paper's travel figure):", ""]
        out += travel
    return "\n".join(out)


def _learned_share(row: dict) -> float:
    """The weight on the planners' own vessels' learned sequences (alone or recombined), or NaN."""
    shares = row.get("own_shares") or {}
    return float(shares.get("learned", np.nan))


def ablation_table(rows: list[dict]) -> str:
    """Markdown: Biased-IA-MPPI with and without the learned ancillary (method ``ABLATION``) at every K
    where both ran, on the seeds both ran; two-sided Fisher exact tests on the rates and a two-sided
    Mann-Whitney test on the time until all arrived (runs that succeeded with both). Empty when there
    are no ablation rows."""
    from scipy.stats import mannwhitneyu

    pairs = {}
    for r in rows:
        if r["method"] in ("biased", ABLATION):
            pairs.setdefault(r["K"], {}).setdefault(r["method"], {})[r["seed"]] = r
    ks = [k for k in sorted(pairs) if len(pairs[k]) == 2]
    if not ks:
        return ""
    head = ["K", "seeds", "variant", "learned weight share [%]", "successes", "deadlocks", "collisions",
            "runs with rule violations", "time until all arrived [s]", "distance per vessel [m]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    tests = []
    for k in ks:
        seeds = sorted(set(pairs[k]["biased"]) & set(pairs[k][ABLATION]))
        both = [s for s in seeds if pairs[k]["biased"][s]["success"] and pairs[k][ABLATION][s]["success"]]
        counts = {}
        for method, label in (("biased", "with the learned ancillary"), (ABLATION, "without")):
            g = [pairs[k][method][s] for s in seeds]
            counts[method] = {m: sum(bool(r[m]) for r in g) for m in COLUMNS}
            share = np.asarray([_learned_share(r) for r in g], float)
            share_text = f"{100 * np.nanmean(share):.2f}" if np.isfinite(share).any() else "-"
            paired = [pairs[k][method][s] for s in both]
            lines.append("| " + " | ".join([str(k), str(len(seeds)), label, share_text]
                                           + [f"{counts[method][m]}/{len(seeds)}" for m in COLUMNS]
                                           + [median_iqr([r["time_to_arrival"] for r in paired]),
                                              median_iqr([r["distance_travelled"] for r in paired])]) + " |")
        n = len(seeds)
        fisher = ", ".join(f"{m} p = {_fisher((counts['biased'][m], n), (counts[ABLATION][m], n), 'two-sided'):.2g}"
                           for m in COLUMNS)
        t_with = [pairs[k]["biased"][s]["time_to_arrival"] for s in both]
        t_without = [pairs[k][ABLATION][s]["time_to_arrival"] for s in both]
        mw = (f"{mannwhitneyu(t_with, t_without, alternative='two-sided').pvalue:.2g}" if len(both) >= 2 else "-")
        tests.append(f"- K = {k}: two-sided Fisher exact tests, with vs without: {fisher}; time until all arrived "
                     f"({len(both)} runs successful with both), two-sided Mann-Whitney p = {mw}")
    return "\n".join(lines + [""] + tests)


def predictor_table(rows: list[dict] | None = None) -> str:
    """The learned predictor's errors on held-out trajectories beside the constant-velocity baseline, for
    the tracker-driven and the planner-driven data, with and without the route (and, where measured,
    with the other vessels hidden) (Markdown): of the shipped weights the ``rows`` ran (their settings'
    ``predictor`` digest; default, or none recorded: the default shipped weights)."""
    from biased_mppi.predictors.trajectory import load_metadata, shipped_digests

    ran = {r.get("config", {}).get("predictor") for r in rows or ()} - {None}
    names = shipped_digests()
    if len(ran) > 1 or any(d not in names for d in ran):
        return ("The learned predictor: these runs used the weights " + ", ".join(sorted(ran)) + ", not (all) "
                "shipped ones; their errors are not shown.")
    meta = load_metadata(names[ran.pop()] if ran else None)
    counts, evaluation = meta["counts"], meta["evaluation"]
    lines = ["The learned predictor (`biased-mppi train-predictor`) on held-out data: "
             f"{counts['validation_trajectories']} tracker-driven single-vessel trajectories and "
             f"{counts.get('planner_validation_episodes', 0)} episodes of our planners in the canal (4 vessels each), "
             "none used in training; errors in metres, mean speed along the predicted path over the 10 s:", "",
             "| data | predictor | ADE (10 s) | FDE (10 s) | at 1 s | at 2 s | at 5 s | speed [m/s] (true) |",
             "|---|---|---|---|---|---|---|---|"]
    labels = (("route_known", "learned, own route known"), ("route_unknown", "learned, route unknown"),
              ("no_neighbours", "learned, own route known, other vessels hidden"),
              ("constant_velocity", "constant velocity"))
    for data in ("tracker", "planner"):
        block = evaluation.get(data)
        if not block:
            continue
        speeds = block.get("mean_speed", {})
        for name, label in labels:
            if name not in block:
                continue
            v = block[name]
            speed = f"{speeds[name]:.2f} ({speeds['true']:.2f})" if name in speeds else "-"
            lines.append(f"| {data} | {label} | {v['ade']:.2f} | {v['fde']:.2f} | {v['error_1s']:.3f} | "
                         f"{v['error_2s']:.3f} | {v['error_5s']:.2f} | {speed} |")
    return "\n".join(lines)


def choose_seed(rows: list[dict], k: int | None = None) -> int:
    """At K = k (default: the largest): the lowest seed where IA-MPPI fails and Biased-IA-MPPI succeeds,
    else the lowest where IA-MPPI fails, else the first (``contrast_seed``)."""
    top = max(r["K"] for r in rows) if k is None else k
    return contrast_seed([r for r in rows if r["K"] == top], lambda r: not r["success"], baseline="ia-mppi")


def replay_run(scenario: CanalScenario, method: str, num_samples: int, seed: int) -> dict:
    """Re-run one episode with every planner's plan recorded (deterministic given the seed)."""
    _, run = scenario.episode_fn(method, num_samples, record_plans=True)
    rec = run(seed)
    layout = rec.layout
    metrics = scenario.metrics(rec)
    poses = rec.states.reshape(len(rec.states), -1, 6)[:, :, :3]
    hits = np.flatnonzero(vessel_hits(poses) | wall_hits(scenario.canal, poses).any(axis=1))
    a = layout.goals.shape[0]
    planned = rec.planned_states.reshape(*rec.planned_states.shape[:3], a, -1)  # [N, A, T + 1, A, 6]
    plans = planned[:, np.arange(a), :, np.arange(a), :2].transpose(1, 0, 2, 3)  # own plans [N, A, T + 1, 2]
    return dict(method=method, seed=seed, K=num_samples, states=rec.states, plans=plans,
                predicted=rec.predicted, goals=layout.goals, paths=layout.paths, metrics=metrics,
                collision_step=int(hits[0]) if hits.size else None,
                shares=dict(zip(rec.source_names, np.asarray(rec.shares, float).mean(axis=(0, 1)).round(4).tolist())))


def _replayed_runs(out: Path, rows: list[dict], scenario: CanalScenario, replay: bool, spellings: dict[str, str]):
    """The runs the figures show (``reports.replay``): the ``choose_seed`` run of every method at the
    largest K they all have runs at (``shown_k``)."""
    methods = [m for m in METHOD_ORDER if any(r["method"] == m for r in rows)]
    k = shown_k(rows, methods) if rows else 0
    seed = choose_seed(rows, k) if rows else 0
    return replayed_runs(out, methods, lambda m: replay_run(scenario, m, k, seed), REPLAY_ARRAYS,
                         half=("plans", "predicted"), replay=replay, spellings=spellings,
                         keys={m: replay_key(rows, m, k, seed) for m in methods})


def render(out: Path, rows: list[dict], scenario: CanalScenario | None = None, replay: bool = True,
           frames: int = 60, spellings: dict[str, str] | None = None) -> dict[str, Path]:
    """Write the table and figures of ``rows`` into ``out``; returns what was written. spellings: {method:
    the name the folder's results file gives it} (module docstring)."""
    from biased_mppi.paper.plotting.campaign import box_plots
    from biased_mppi.paper.plotting.canal import animate_canal, map_figure
    from biased_mppi.paper.plotting.vessels import METHOD_TITLES

    out = Path(out)
    scenario = scenario or CanalScenario()
    spellings = spellings or {}
    written = {}
    header = (
        "# Four vessels in an urban canal (paper Sec. V-B, Table II)\n\n"
        "Map: **our stand-in** for the paper's Herengracht section (not public): a 139 x 71 m 3-way junction with "
        "two bridges that narrow the 12 m channel to 6 m (`maps/data/herengracht_standin.json`). Four quarter-scale "
        "Roboats start at rest in the three branches (every branch gets one, a random one a second) and sail to goals "
        "in other branches along global paths, following a local goal 20 m ahead; seeds set the layout and the "
        "sampling noise, identical for both methods. Success: every vessel within 1 m of its goal, no collision. "
        "Deadlock: the time limit (see the settings) with no collision and not all at their goals. Collision: two "
        "0.90 m x 0.45 m hulls overlap, or a hull touches land (checked 10 times per control period). Rule "
        "violation: a head-on meeting on the wrong side, or a vessel crossing the course of one with the right of "
        "way less than 6 m ahead of it. Biased-IA-MPPI samples five ancillary controllers: Go-Slow, Go-Fast, "
        "Braking, Go-to-Goal and our learned trajectory predictor tracked by the H-infinity controller "
        "(`predictors`). The paper's numbers are from 50 runs per K on the real map with its own simulator and "
        "predictor.\n\n"
    )
    ablation = ablation_table(rows)
    rows = [r for r in rows if r["method"] in METHOD_ORDER]
    runs, replayed = _replayed_runs(out, rows, scenario, replay, spellings)
    table = (header + table_two(rows, spellings) + "\n\nMedian [IQR] over all runs:\n\n"
             + markdown_table(rows, METRICS, RATE_METRICS, spellings=spellings) + "\n\n" + predictor_table(rows)
             + "\n")
    if ablation:
        table += ("\n## The learned ancillary: ablation\n\nBiased-IA-MPPI with its five ancillary controllers "
                  "against the same without the learned one (method `biased-no-learned`), the same seeds. The "
                  "learned weight share is the weight each planner puts on its own vessel's learned sequence "
                  "(alone or recombined in stage 2), averaged over the steps, the four planners and the runs. "
                  "Times and distances: median [IQR] over the runs that succeeded with both.\n\n"
                  + ablation + "\n")
    if runs:
        table += (f"\nWeight share of each proposal in the replayed runs (seed {runs[0]['seed']}, K = {runs[0]['K']}; "
                  "mean over the four planners and every step):\n\n")
        table += "".join(f"- {TITLES.get(r['method'], r['method'])}: "
                         + ", ".join(f"{name} {v:.3f}" for name, v in r["shares"].items()) + "\n"
                         for r in runs if r.get("shares"))
    (out / "table.md").write_text(table)
    written["table"] = out / "table.md"
    if replayed:
        written["replay"] = out / REPLAY_FILE
    paired = paired_rows(rows)
    if paired:
        box_plots(out / "boxplots.png", paired, METRICS, methods=[m for m in METHOD_ORDER if any(
            r["method"] == m for r in paired)], labels={"distance_travelled": "distance travelled per vessel [m]",
                                                       "time_to_arrival": "time until all arrived [s]"},
                  names=spellings)
        written["boxplots"] = out / "boxplots.png"
    if not runs:
        return written
    seed, k = runs[0]["seed"], runs[0]["K"]
    map_figure(out / "canal.png", scenario.canal, runs,
               title=f"Canal, seed {seed}, K = {k}: trails with hulls every 10 s (drawn 2x), squares: starts, "
                     "circles: goals, dotted: global paths")
    written["canal"] = out / "canal.png"
    for r in runs:
        name = spellings.get(r["method"], r["method"])
        path = out / f"run_{name}.gif"
        animate_canal(path, scenario.canal, r["states"], r["goals"], r["paths"], r["plans"], r["predicted"],
                      title=f"{METHOD_TITLES.get(r['method'], r['method'])}, seed {seed}, K = {k}", frames=frames,
                      collision_step=r["collision_step"])
        written[f"run_{name}"] = path
    return written


# ---------------------------------------------------------------------- beside the paper
def compare(rows: list[dict], spellings: dict[str, str] | None = None) -> str:
    """Ours beside the paper's Table II: successes, deadlocks, collisions and runs with rule violations per K
    and method with the paper's counts of 50 (Markdown), then a one-line verdict; methods as the folder names them."""
    lines = ["| K | method | successes | deadlocks | collisions | runs with rule violations "
             "| paper (of 50): S, D, C, V |", "|---|---|---|---|---|---|---|"]
    for k in sorted({r["K"] for r in rows}):
        for m in ("ia-mppi", "biased"):
            g = [r for r in rows if r["method"] == m and r["K"] == k]
            if not g:
                continue
            cells = [f"{sum(bool(r[c]) for r in g)}/{len(g)}" for c in COLUMNS]
            paper = PAPER_TABLE_II.get(k, {}).get(m)
            name = (spellings or {}).get(m, m)  # as the folder names it
            lines.append(f"| {k} | {name} | " + " | ".join(cells)
                         + f" | {', '.join(map(str, paper)) if paper else '-'} |")
    return ("Ours beside the paper's Table II (travel distance and time are in our table below):\n\n"
            + "\n".join(lines) + "\n\n" + _verdict_canal(rows))


def _verdict_canal(rows) -> str:
    """One line: the paper's claim (Biased-IA-MPPI succeeds more often than IA-MPPI at every K, with fewer
    collisions) measured on ``rows``."""
    ks = sorted({r["K"] for r in rows if r["method"] == "biased"} & {r["K"] for r in rows if r["method"] == "ia-mppi"})
    if not ks:
        return "Ours: both methods are needed for a verdict."
    group = {m: [r for r in rows if r["method"] == m and r["K"] in ks] for m in ("biased", "ia-mppi")}

    def count(m, metric, k=None):
        return sum(bool(r[metric]) for r in group[m] if k is None or r["K"] == k)

    more = [k for k in ks if count("biased", "success", k) > count("ia-mppi", "success", k)]
    hits = count("biased", "collision")
    collisions = f"{hits} collision{'' if hits == 1 else 's'}"
    return (f"Ours: Biased-IA-MPPI succeeded in more runs than IA-MPPI at {len(more)} of {len(ks)} K values "
            f"({count('biased', 'success')} of {len(group['biased'])} runs against {count('ia-mppi', 'success')} of "
            f"{len(group['ia-mppi'])}), with {collisions} against "
            f"{count('ia-mppi', 'collision')} (the paper: more at every K, 234 against 216 of 250, with 0-3 "
            f"collisions per K against 3-16).")
