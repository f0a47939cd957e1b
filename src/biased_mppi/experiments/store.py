"""The results file of a campaign: JSON lines, one finished run per line, append-only.

Line 1 is a header ``{"format": "biased-mppi-results", "format_version": 1, "experiment": NAME, ...}``;
every further line is one tidy row ``{"scenario", "method", "K", "seed", <metrics>, "config", "version",
...}``. A row is written with a single ``write`` of a complete line, flushed and fsynced, as soon as
its run finishes, so a killed campaign loses at most the run in flight.

On opening an existing file:
  * a file whose header is missing or names another format or experiment is *foreign*: ResultsError;
  * a line that is not valid JSON, or a row without its keys, is *corruption*: ResultsError naming
    the line (the file is never rewritten or overwritten);
  * an unterminated last line is the torn write of a run that had not finished: it is reported
    (``torn_tail``), cut off, and that run is simply redone.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

__all__ = ["ResultsStore", "ResultsError", "FORMAT", "run_key"]

FORMAT = "biased-mppi-results"
FORMAT_VERSION = 1
KEY_FIELDS = ("scenario", "method", "K", "seed")


class ResultsError(RuntimeError):
    """The results file cannot be used as it is (foreign, corrupt, or not a file)."""


def run_key(row: dict) -> tuple:
    return tuple(row[k] for k in KEY_FIELDS)


class ResultsStore:
    """Append-only JSONL results of one experiment. ``rows`` holds every finished run."""

    def __init__(self, path: str | os.PathLike, experiment: str, meta: dict | None = None):
        self.path = Path(path)
        self.experiment = experiment
        self.torn_tail: str | None = None
        self.rows: list[dict] = []
        if self.path.exists() and not self.path.is_file():
            raise ResultsError(f"{self.path} exists and is not a file")
        if self.path.exists() and self.path.stat().st_size > 0:
            self._load()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            header = {"format": FORMAT, "format_version": FORMAT_VERSION, "experiment": experiment, **(meta or {})}
            with open(self.path, "w") as f:
                f.write(json.dumps(header) + "\n")
                f.flush()
                os.fsync(f.fileno())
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
            header = json.loads(complete[0])
        except json.JSONDecodeError:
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
                row = json.loads(line)
            except json.JSONDecodeError:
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
            with open(self.path, "r+b") as f:
                f.truncate(len(raw) - len(tail.encode("utf-8", errors="replace")))
                f.flush()
                os.fsync(f.fileno())

    # ------------------------------------------------------------------
    def done(self, key: tuple) -> bool:
        return key in self._done

    def append(self, row: dict) -> None:
        key = run_key(row)
        if key in self._done:
            raise ResultsError(f"run {key} is already in {self.path}")
        line = json.dumps(row, allow_nan=True, sort_keys=False) + "\n"
        with open(self.path, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        self.rows.append(row)
        self._done.add(key)

    def extend(self, rows: Iterable[dict]) -> None:
        for r in rows:
            self.append(r)
