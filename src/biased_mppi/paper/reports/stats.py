"""Summaries of campaign rows: medians, spreads, success rates, one-sided Mann-Whitney tests.

A table names a method by its id, or by ``spellings`` ({method: name}) where given: the name a results
folder written before a method was renamed gives it (``experiments.store.ResultsStore.spellings``), so
that folder's tables read as its results file does."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["group_rows", "summarize", "markdown_table", "mann_whitney_less", "contrast_seed"]


def group_rows(rows: Sequence[dict]) -> dict[tuple, list[dict]]:
    """Rows grouped by (method, K)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["K"]), []).append(r)
    return groups


def shown_k(rows: Sequence[dict], methods: Sequence[str]) -> int:
    """The K a figure replays: the largest at which every one of ``methods`` has a run (so an unfinished
    campaign never shows a method at a K it has no rows for); the largest K of all if there is none."""
    by_method = [{r["K"] for r in rows if r["method"] == m} for m in methods]
    common = set.intersection(*by_method) if by_method else set()
    return max(common) if common else max(r["K"] for r in rows)


def contrast_seed(rows: Sequence[dict], failed, baseline: str, method: str = "biased") -> int:
    """The seed to show in a figure: the lowest where ``baseline`` fails and ``method`` does not; else
    the lowest where ``baseline`` fails; else the lowest seed. ``failed(row) -> bool``."""
    by_seed: dict[int, dict[str, bool]] = {}
    for r in rows:
        by_seed.setdefault(int(r["seed"]), {})[r["method"]] = bool(failed(r))
    seeds = sorted(by_seed)
    for want in (lambda d: d.get(baseline) and d.get(method) is False, lambda d: d.get(baseline)):
        hits = [s for s in seeds if want(by_seed[s])]
        if hits:
            return hits[0]
    return seeds[0]


def mann_whitney_less(a: Sequence[float], b: Sequence[float]) -> float:
    """One-sided p-value that a is stochastically smaller than b (Mann-Whitney U, scipy)."""
    from scipy.stats import mannwhitneyu

    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) == 0 or len(b) == 0:
        return math.nan
    return float(mannwhitneyu(a, b, alternative="less").pvalue)


def finite(values) -> np.ndarray:
    """The finite entries of ``values`` as a float array (NaN: a metric a run does not have)."""
    v = np.asarray(values, float)
    return v[np.isfinite(v)]


def median_iqr(values, digits: int = 1) -> str:
    """'median [q25, q75]' of the finite values, '-' when there are none."""
    v = finite(values)
    if not v.size:
        return "-"
    return f"{np.median(v):.{digits}f} [{np.percentile(v, 25):.{digits}f}, {np.percentile(v, 75):.{digits}f}]"


def _fmt(x: float, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def summarize(rows: Sequence[dict], metrics: Sequence[str], rate_metrics: Sequence[str] = ()) -> list[dict]:
    """One summary per (method, K): n, median and IQR of each metric, the rate of each boolean one."""
    out = []
    for (method, k), group in group_rows(rows).items():
        s = {"method": method, "K": k, "n": len(group)}
        for m in metrics:
            v = np.asarray([g[m] for g in group], float)
            v = v[np.isfinite(v)]
            s[m] = {"median": float(np.median(v)) if v.size else math.nan,
                    "q1": float(np.percentile(v, 25)) if v.size else math.nan,
                    "q3": float(np.percentile(v, 75)) if v.size else math.nan}
        for m in rate_metrics:
            s[m] = float(np.mean([bool(g[m]) for g in group]))
        out.append(s)
    return out


def markdown_table(rows: Sequence[dict], metrics: Sequence[str], rate_metrics: Sequence[str] = (),
                   test_metric: str | None = None, method: str | None = None, baselines: Sequence[str] = (),
                   samples: Sequence[int] = (), spellings: Mapping[str, str] | None = None) -> str:
    """Per (method, K): n, median [IQR] of each metric, rates; and, for ``method`` against each
    baseline at each K, the one-sided Mann-Whitney p-value on ``test_metric`` (paired by K; a baseline
    without samples is compared at every K). Methods named as ``spellings`` says (module docstring)."""
    spellings = spellings or {}
    summaries = summarize(rows, metrics, rate_metrics)
    summaries.sort(key=lambda s: (s["K"] is not None, s["K"] or 0, s["method"]))
    head = ["method", "K", "n"] + [f"{m} median [IQR]" for m in metrics] + [f"{m} rate" for m in rate_metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summaries:
        cells = [spellings.get(s["method"], s["method"]), "-" if s["K"] is None else str(s["K"]), str(s["n"])]
        cells += [f"{_fmt(s[m]['median'])} [{_fmt(s[m]['q1'])}, {_fmt(s[m]['q3'])}]" for m in metrics]
        cells += [f"{100 * s[m]:.0f}%" for m in rate_metrics]
        lines.append("| " + " | ".join(cells) + " |")
    if test_metric and method and baselines:
        groups = group_rows(rows)
        lines += ["", f"One-sided Mann-Whitney U tests, H1: {spellings.get(method, method)} has lower {test_metric} "
                  "than the baseline (p-value; median difference ours - baseline):", "",
                  "| K | " + " | ".join(spellings.get(b, b) for b in baselines) + " |",
                  "|---|" + "---|" * len(baselines)]
        ks = sorted({k for (m, k) in groups if m == method and k is not None}) or list(samples)
        for k in ks:
            ours = [g[test_metric] for g in groups.get((method, k), [])]
            cells = []
            for b in baselines:
                theirs = groups.get((b, k)) or groups.get((b, None)) or []
                theirs = [g[test_metric] for g in theirs]
                if not ours or not theirs:
                    cells.append("-")
                    continue
                p = mann_whitney_less(ours, theirs)
                diff = float(np.median(ours) - np.median(theirs))
                cells.append(f"p = {p:.2g} ({diff:+.1f})")
            lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
