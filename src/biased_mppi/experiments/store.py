"""The results file of a campaign: JSON lines, one finished run per line, append-only.

Line 1 is a header ``{"format": "biased-mppi-results", "format_version": 1, "experiment": NAME, ...}``;
every further line is one tidy row ``{"scenario", "method", "K", "seed", <metrics>, "config", "version",
"machine", ...}`` (``machine``: ``worker.machine()``; rows from before it have none). A row is written with
a single ``write`` of a complete line, flushed and fsynced, as soon as its run finishes, so a killed
campaign loses at most the run in flight.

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

A writer (not ``read_only``) is the file's only one: it holds ``experiments.lock``'s lock beside the file
from opening until ``close()`` (or the end of the process), and a second process opening it for writing
gets ``ResultsLocked`` naming the holder. Opening a writer is its write probe: a folder that cannot be
created or written (read-only, permission denied, full, a path that cannot exist) is a one-line
``ResultsError`` before any run. A row whose write fails later (the disk filled up) is retried, then
undone to the last complete line and raised as ``ResultsWriteError`` carrying the row, so the caller can
put it elsewhere (``rescue``); a torn line is never left behind by a failed write.

Renamed methods: ``aliases`` ({legacy name: method}, a scenario's ``legacy_methods``) are the names that
files written before a method was renamed hold in ``"method"``. Such a row is read as the renamed method
(``rows`` and ``done`` know only the current names, so a resumed campaign finds its finished runs and
reruns nothing); the file itself is never rewritten. A file keeps one spelling per method: ``spellings``
({method: legacy name}) records which methods this file names the legacy way, and ``append`` (and
``rescue``) writes a new row of such a method with the legacy name too. A new file, or one without
legacy rows, gets the current names.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
import weakref
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from biased_mppi.experiments.lock import LockHeld, WriterLock

__all__ = ["ResultsStore", "ResultsError", "ResultsLocked", "ResultsWriteError", "FORMAT", "run_key", "dumps_line",
           "loads_line", "read_header"]

FORMAT = "biased-mppi-results"
FORMAT_VERSION = 1
KEY_FIELDS = ("scenario", "method", "K", "seed")
FLOAT_TAG = "$float"
_NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


WRITE_ATTEMPTS = 3  # a row's write is tried this often, RETRY_SECONDS apart, before it is given up
RETRY_SECONDS = 0.5


class ResultsError(RuntimeError):
    """The results file cannot be used as it is (foreign, corrupt, not a file, or not writable)."""


class ResultsLocked(ResultsError):
    """Another process is writing this results file."""


class ResultsWriteError(ResultsError):
    """A finished run's row could not be written (``row``); the file ends with its last complete line."""

    def __init__(self, message: str, row: dict):
        super().__init__(message)
        self.row = row


def _os_reason(e: OSError) -> str:
    return e.strerror or str(e)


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

    read_only: look, do not touch (a dry run, a report): a missing file is not created (the store is empty,
    with the header it would have), a torn last line is reported but not cut, no lock is taken, and
    ``append`` is refused. Otherwise the store is the file's writer until ``close()`` (module docstring).

    aliases: {legacy name: method}; ``rows`` hold the methods by their current names and ``spellings``
    ({method: legacy name}) the methods this file names the legacy way (module docstring)."""

    def __init__(self, path: str | os.PathLike, experiment: str, meta: dict | None = None, read_only: bool = False,
                 aliases: Mapping[str, str] | None = None):
        self.path = Path(path)
        self.experiment = experiment
        self.read_only = read_only
        self.aliases = dict(aliases or {})
        self.spellings: dict[str, str] = {}
        self.torn_tail: str | None = None
        self.rows: list[dict] = []
        self._lock: WriterLock | None = None
        if self.path.exists() and not self.path.is_file():
            raise ResultsError(f"{self.path} exists and is not a file")
        if not read_only:
            self._lock = self._take_lock()
            self._unlock = weakref.finalize(self, self._lock.release)  # a store dropped unclosed lets go too
        try:
            if self.path.exists() and self.path.stat().st_size > 0:
                self._load()
                if not read_only:
                    self._probe()
            else:
                header = {"format": FORMAT, "format_version": FORMAT_VERSION, "experiment": experiment, **(meta or {})}
                if not read_only:
                    self._write_new(dumps_line(header) + "\n")
                self.header = header
        except BaseException:
            self.close()
            raise
        self._done = {run_key(r) for r in self.rows}

    def _take_lock(self) -> WriterLock:
        folder = self.path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            return WriterLock.acquire(self.path)
        except LockHeld as e:
            raise ResultsLocked(str(e)) from None
        except OSError as e:
            raise ResultsError(f"{folder}: cannot write results there ({_os_reason(e)}); choose another "
                               "folder or fix this one") from None

    def _probe(self) -> None:
        """The existing file can be appended to (its permissions; the lock already wrote in the folder)."""
        try:
            os.close(os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CLOEXEC))
        except OSError as e:
            raise ResultsError(f"{self.path}: cannot append results to it ({_os_reason(e)})") from None

    def _write_new(self, text: str) -> None:
        try:
            with open(self.path, "w") as f:  # missing or empty, and ours (the lock)
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            self.path.unlink(missing_ok=True)  # no half header: the folder stays as it was
            raise ResultsError(f"{self.path}: cannot write results there ({_os_reason(e)}); choose another "
                               "folder or fix this one") from None

    def close(self) -> None:
        """Stop being the file's writer (releases the lock; later ``append``s are refused). Idempotent."""
        if self._lock is not None:
            self._unlock()
            self._lock = None
            self.read_only = True

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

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
            if row["method"] in self.aliases:
                self.spellings.setdefault(self.aliases[row["method"]], row["method"])
                row = self._current(row)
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
    def _current(self, row: dict) -> dict:
        """``row`` with its method by its current name (a legacy name in ``aliases`` renamed)."""
        method = self.aliases.get(row["method"], row["method"])
        return row if method == row["method"] else {**row, "method": method}

    def spelled(self, row: dict) -> dict:
        """``row`` with its method as this file names it (``spellings``): what a line of this file holds."""
        method = self.spellings.get(row["method"], row["method"])
        return row if method == row["method"] else {**row, "method": method}

    def done(self, key: tuple) -> bool:
        return key in self._done

    def append(self, row: dict) -> None:
        """Write ``row`` as one line (its method as this file names it, ``spelled``); ``rows`` gets it with
        the method's current name."""
        row = self._current(row)
        key = run_key(row)
        if self.read_only:
            raise ResultsError(f"{self.path} was opened read-only (a dry run) or closed; nothing can be appended")
        if key in self._done:
            raise ResultsError(f"run {key} is already in {self.path}")
        data = (dumps_line(self.spelled(row)) + "\n").encode()
        for attempt in range(WRITE_ATTEMPTS):
            try:
                self._append_line(data)
                break
            except OSError as e:
                if attempt + 1 == WRITE_ATTEMPTS:
                    raise ResultsWriteError(f"{self.path}: the row of run {key} could not be written "
                                            f"({_os_reason(e)}, {WRITE_ATTEMPTS} tries)", row) from None
                time.sleep(RETRY_SECONDS)
        self.rows.append(row)
        self._done.add(key)

    def _append_line(self, data: bytes) -> None:
        """Append one complete line, fsynced; on failure the file is cut back to where it ended (no torn line)."""
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CLOEXEC)
        try:
            end = os.fstat(fd).st_size
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view):]
                os.fsync(fd)
            except OSError:
                try:
                    os.ftruncate(fd, end)
                    os.fsync(fd)
                except OSError:
                    pass  # the folder went read-only: a torn tail is cut when the file is next opened
                raise
        finally:
            os.close(fd)

    def rescue(self, rows: Sequence[dict], folder: str | os.PathLike | None = None) -> Path | None:
        """Write ``rows`` (that could not be appended here) with this file's header to a new results file in
        ``folder`` (default: the system's temporary folder); returns it, or None if that fails too. Gather it
        back with ``campaign.merge_results`` (``biased-mppi merge``)."""
        base = Path(folder or tempfile.gettempdir())
        stamp = time.strftime("%Y%m%d-%H%M%S")
        target = base / f"biased-mppi-unsaved-{self.experiment}-{stamp}-{os.getpid()}" / self.path.name
        try:
            target.parent.mkdir(parents=True)
            with open(target, "x") as f:
                f.write("".join(dumps_line(v) + "\n" for v in [self.header, *map(self.spelled, rows)]))
                f.flush()
                os.fsync(f.fileno())
        except OSError:
            return None
        return target

    def extend(self, rows: Iterable[dict]) -> None:
        for r in rows:
            self.append(r)
