"""Replayed runs saved beside an experiment's figures (``replay.npz``), so that ``biased-mppi report``
can redraw the figures from the files alone, without simulating again.

A replayed run is a dict of arrays (states, plans, ...) and small JSON-able values (method, seed, K,
metrics, ...). Arrays named in ``half`` are stored as float16 (plans and predictions: ~5 cm at 100 m,
the same figures, files several times smaller). While the file is there and covers the same methods
it is reused, unless it was made of another run than the figures ask for: each saved run keeps the key
of what it replayed (``replay_key``: its seed, K and the settings its results row records), and a run
whose key differs from the one asked for is replayed again (files written before the keys existed are
reused as they are). Delete the file to replay anyway. A folder whose results file spells a method
by a legacy name (``spellings``, {method: name}: ``experiments.store.ResultsStore.spellings``) holds its
replays under that name too: they are read back under the method's id and written with the folder's name.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["REPLAY_FILE", "save_replays", "load_replays", "replayed_runs", "replay_key"]

REPLAY_FILE = "replay.npz"


def save_replays(path: Path, runs: list[dict], arrays: Sequence[str], half: Sequence[str] = ()) -> None:
    """Write ``runs``: the entries named in ``arrays`` as arrays (None skipped), every other entry as JSON."""
    data, meta = {}, []
    for i, r in enumerate(runs):
        for name in arrays:
            if r.get(name) is not None:
                data[f"{i}_{name}"] = np.asarray(r[name], np.float16 if name in half else None)
        meta.append({k: v for k, v in r.items() if k not in arrays})
    data["meta"] = np.asarray(json.dumps(meta))
    np.savez_compressed(path, **data)


def load_replays(path: Path, arrays: Sequence[str]) -> list[dict]:
    """The runs written by ``save_replays`` (float16 arrays come back as float32; absent ones as None)."""
    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
        runs = []
        for i, m in enumerate(meta):
            r = dict(m)
            for name in arrays:
                key = f"{i}_{name}"
                value = data[key] if key in data else None
                r[name] = value.astype(np.float32) if value is not None and value.dtype == np.float16 else value
            runs.append(r)
    return runs


def replay_key(rows: Sequence[Mapping], method: str, num_samples: int, seed: int) -> str | None:
    """What a replay of (method, K, seed) is made of, as 12 hex digits: the seed, K and the settings the
    results row of that run records (``config``); None if ``rows`` hold no such run."""
    for r in rows:
        if r["method"] == method and r["K"] == num_samples and r["seed"] == seed:
            text = json.dumps({"seed": seed, "K": num_samples, "config": r.get("config")}, sort_keys=True)
            return hashlib.sha256(text.encode()).hexdigest()[:12]
    return None


def replayed_runs(out: Path, methods: Sequence[str], run: Callable[[str], dict], arrays: Sequence[str],
                  half: Sequence[str] = (), replay: bool = True, spellings: Mapping[str, str] | None = None,
                  keys: Mapping[str, str | None] | None = None) -> tuple[list[dict] | None, bool]:
    """(the runs the figures show, whether they were replayed now): those saved in ``out/REPLAY_FILE``
    when they cover ``methods`` and, where ``keys`` ({method: ``replay_key``}) name a key and the saved
    run has one, were made of that run; else, if ``replay``, ``run(method)`` for each method, saved
    with its key; else (None, False). The runs hold the methods by id; the file by the folder's
    ``spellings``."""
    spellings = spellings or {}
    keys = keys or {}
    ids = {name: method for method, name in spellings.items()}
    cache = Path(out) / REPLAY_FILE
    if cache.exists():
        runs = [{**r, "method": ids.get(r["method"], r["method"])} for r in load_replays(cache, arrays)]
        current = all(r.get("replay_key") is None or keys.get(r["method"]) in (None, r["replay_key"]) for r in runs)
        if [r["method"] for r in runs] == list(methods) and current:
            return runs, False
    if not (replay and methods):
        return None, False
    runs = [{**run(m), **({"replay_key": keys[m]} if keys.get(m) else {})} for m in methods]
    save_replays(cache, [{**r, "method": spellings.get(r["method"], r["method"])} for r in runs], arrays, half)
    return runs, True
