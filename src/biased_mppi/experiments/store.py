"""The results file of a campaign: JSON lines, one finished run per line, append-only.

Line 1 is a header ``{"format": "biased-mppi-results", "format_version": 1, "experiment": NAME, ...}``;
every further line is one tidy row ``{"scenario", "method", "K", "seed", <metrics>, "config", "version",
...}``. A row is written with a single ``write`` of a complete line, flushed and fsynced, as soon as
its run finishes, so a killed campaign loses at most the run in flight.

Every line is strict JSON (RFC 8259 has no NaN or Infinity). A non-finite float anywhere in a line,
nested dicts and lists included, is written as a one-key object naming it, and read back as that float:

    float("nan") -> {"$float": "nan"}    float("inf") -> {"$float": "inf"}    float("-inf") -> {"$float": "-inf"}

so NaN stays distinct from ``null`` (a method without samples has ``"K": null``, an unset setting is
``null``), and the strings "nan" / "inf" stay strings. ``"$float"`` is a reserved key: ``append`` refuses
a row holding a dict with it. ``rows`` (and ``header``) hold the decoded values: real floats, NaN included.
Files written before this encoding hold bare ``NaN`` / ``Infinity`` / ``-Infinity`` tokens; they load
unchanged in meaning (Python's ``json`` reads those tokens as the same floats), which is why the format
version is still 1. A reader older than this encoding would see the ``{"$float": ...}`` objects as dicts.

On opening an existing file:
  * a file whose header is missing or names another format or experiment is *foreign*: ResultsError;
  * a line that is not valid JSON, or a row without its keys, is *corruption*: ResultsError naming
    the line (the file is never rewritten or overwritten);
  * an unterminated last line is the torn write of a run that had not finished: it is reported
    (``torn_tail``), cut off, and that run is simply redone.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path

__all__ = ["ResultsStore", "ResultsError", "FORMAT", "run_key", "dumps_line", "loads_line", "read_header"]

FORMAT = "biased-mppi-results"
FORMAT_VERSION = 1
KEY_FIELDS = ("scenario", "method", "K", "seed")
FLOAT_TAG = "$float"
_NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


class ResultsError(RuntimeError):
    """The results file cannot be used as it is (foreign, corrupt, or not a file)."""


def run_key(row: dict) -> tuple:
    return tuple(row[k] for k in KEY_FIELDS)


def _encode(value):
    """``value`` with every non-finite float (nested in dicts, lists, tuples) replaced by its tag object."""
    if isinstance(value, float) and not math.isfinite(value):
        return {FLOAT_TAG: "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")}
    if isinstance(value, dict):
        if FLOAT_TAG in value:
            raise ResultsError(f"{FLOAT_TAG!r} is a reserved key of the results format; rename it in {value!r}")
        return {k: _encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_encode(v) for v in value]
    return value


def _decode_object(obj: dict):
    """``json.loads`` object hook: a tag object back to its float; any other object unchanged."""
    if FLOAT_TAG not in obj:
        return obj
    if len(obj) != 1 or obj[FLOAT_TAG] not in _NON_FINITE:
        raise ValueError(f"malformed {FLOAT_TAG!r} object {obj!r}")
    return _NON_FINITE[obj[FLOAT_TAG]]


def dumps_line(value: dict) -> str:
    """One strict-JSON line (no newline) of a header or row, non-finite floats tagged (module docstring)."""
    return json.dumps(_encode(value), allow_nan=False)


def loads_line(line: str):
    """The value of one line written by ``dumps_line`` (or an older line with bare NaN / Infinity)."""
    return json.loads(line, object_hook=_decode_object)


def read_header(path: str | os.PathLike) -> dict:
    """The header (line 1) of the results file at ``path``, read alone (no row is parsed, nothing is cut):
    which experiment and options a folder holds. ResultsError if it is not a results file of this format."""
    try:
        with open(path, "rb") as f:
            header = loads_line(f.readline().decode("utf-8", errors="replace"))
    except (OSError, ValueError):  # unreadable, or line 1 is not JSON (or a malformed tag object)
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ResultsError(f"{path}: not a {FORMAT} file")
    return header


class ResultsStore:
    """Append-only JSONL results of one experiment. ``rows`` holds every finished run.

    read_only: look, do not touch (a dry run): a missing file is not created (the store is empty, with
    the header it would have), a torn last line is reported but not cut, and ``append`` is refused."""

    def __init__(self, path: str | os.PathLike, experiment: str, meta: dict | None = None, read_only: bool = False):
        self.path = Path(path)
        self.experiment = experiment
        self.read_only = read_only
        self.torn_tail: str | None = None
        self.rows: list[dict] = []
        if self.path.exists() and not self.path.is_file():
            raise ResultsError(f"{self.path} exists and is not a file")
        if self.path.exists() and self.path.stat().st_size > 0:
            self._load()
        else:
            header = {"format": FORMAT, "format_version": FORMAT_VERSION, "experiment": experiment, **(meta or {})}
            if not read_only:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                with open(self.path, "w") as f:
                    f.write(dumps_line(header) + "\n")
                    f.flush()
                    os.fsync(f.fileno())
            self.header = header
        self._done = {run_key(r) for r in self.rows}

    # ------------------------------------------------------------------
    def _load(self) -> None:
        raw = self.path.read_bytes()
        text = raw.decode("utf-8", errors="replace")
        lines = text.split("\n")
        complete, tail = lines[:-1], lines[-1]
        if not complete:
            raise ResultsError(f"{self.path}: not a {FORMAT} file (no header line)")
        try:
            header = loads_line(complete[0])
        except ValueError:  # JSONDecodeError, or a malformed tag object
            raise ResultsError(f"{self.path}: not a {FORMAT} file (line 1 is not a JSON header)") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise ResultsError(f"{self.path}: not a {FORMAT} file (foreign header {complete[0][:80]!r})")
        if header.get("format_version") != FORMAT_VERSION:
            raise ResultsError(f"{self.path}: format version {header.get('format_version')} is not {FORMAT_VERSION}")
        if header.get("experiment") != self.experiment:
            raise ResultsError(
                f"{self.path}: holds results of experiment {header.get('experiment')!r}, not {self.experiment!r}; "
                "choose another output folder"
            )
        self.header = header
        seen = set()
        for number, line in enumerate(complete[1:], start=2):
            if not line.strip():
                continue
            try:
                row = loads_line(line)
            except ValueError:  # JSONDecodeError, or a malformed tag object
                raise ResultsError(f"{self.path}: line {number} is corrupt (not valid JSON): {line[:80]!r}") from None
            if not isinstance(row, dict) or any(k not in row for k in KEY_FIELDS):
                raise ResultsError(f"{self.path}: line {number} is corrupt (missing {KEY_FIELDS}): {line[:80]!r}")
            key = run_key(row)
            if key in seen:
                raise ResultsError(f"{self.path}: line {number} repeats run {key}")
            seen.add(key)
            self.rows.append(row)
        if tail.strip():
            # The torn write of an unfinished run: cut it off (only it), it will be redone.
            self.torn_tail = tail
            if self.read_only:
                return
            with open(self.path, "r+b") as f:
                f.truncate(len(raw) - len(tail.encode("utf-8", errors="replace")))
                f.flush()
                os.fsync(f.fileno())

    # ------------------------------------------------------------------
    def done(self, key: tuple) -> bool:
        return key in self._done

    def append(self, row: dict) -> None:
        key = run_key(row)
        if self.read_only:
            raise ResultsError(f"{self.path} was opened read-only (a dry run); nothing can be appended")
        if key in self._done:
            raise ResultsError(f"run {key} is already in {self.path}")
        line = dumps_line(row) + "\n"
        with open(self.path, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        self.rows.append(row)
        self._done.add(key)

    def extend(self, rows: Iterable[dict]) -> None:
        for r in rows:
            self.append(r)
