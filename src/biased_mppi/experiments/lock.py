"""One writer per results file: an exclusive advisory lock beside it, released on exit.

``WriterLock.acquire(results_path)`` takes ``fcntl.flock(LOCK_EX | LOCK_NB)`` on ``<results file>.lock`` in
the same folder, or raises ``LockHeld`` (one line naming the holder: pid, host, command, since when).
The lock file holds that description as one JSON line; the lock itself is the kernel's, so a holder that
dies (kill -9, a crash, a lost machine's local process) releases it and the next writer takes it over:
a stale file is never mistaken for a live writer. A clean release removes the file.

Within one process the lock is shared: every store of a path opened by this process counts as the
same writer (a campaign resuming its own store), and the lock goes when the last of them is released.
Readers (a dry run, ``report``, ``merge``'s sources) never take it.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import json
import os
import socket
import sys
import threading
from pathlib import Path

__all__ = ["WriterLock", "LockHeld", "lock_path"]

_HELD: dict[str, list] = {}  # resolved lock path -> [file descriptor, holders in this process]
_GUARD = threading.Lock()


class LockHeld(RuntimeError):
    """Another process writes this results file now."""


def lock_path(results_path: str | os.PathLike) -> Path:
    results_path = Path(results_path)
    return results_path.with_name(results_path.name + ".lock")


def _holder() -> dict:
    return {"pid": os.getpid(), "host": socket.gethostname(), "command": " ".join(sys.argv)[:300],
            "since": datetime.datetime.now().isoformat(timespec="seconds")}


def _describe(path: Path) -> str:
    try:
        who = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        who = {}
    if not who:
        return "another process (it has not written its name yet)"
    return (f"process {who.get('pid')} on {who.get('host')} since {who.get('since')} "
            f"({who.get('command') or 'unknown command'!r})")


class WriterLock:
    """A held writer lock of one results file (``acquire``); ``release`` it, or let the process exit."""

    def __init__(self, key: str):
        self._key = key
        self._released = False

    @classmethod
    def acquire(cls, results_path: str | os.PathLike) -> WriterLock:
        """Take the lock of ``results_path`` (its folder must exist); ``LockHeld`` if another process has it."""
        path = lock_path(results_path)
        key = str(path.resolve())
        with _GUARD:
            if key in _HELD:
                _HELD[key][1] += 1
                return cls(key)
            while True:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    os.close(fd)
                    raise LockHeld(f"{Path(results_path)} is being written by {_describe(path)}; wait for it to "
                                   f"finish (or stop it), then run this again") from None
                except OSError:
                    os.close(fd)
                    raise
                try:  # the file we locked may have been removed by a holder releasing it meanwhile: retry
                    same = os.fstat(fd).st_ino == os.stat(path).st_ino
                except FileNotFoundError:
                    same = False
                if same:
                    break
                os.close(fd)
            try:  # who holds it, for a refused writer's message (and the folder's write probe)
                os.ftruncate(fd, 0)
                os.write(fd, (json.dumps(_holder()) + "\n").encode())
                os.fsync(fd)
            except OSError:
                with contextlib.suppress(OSError):
                    os.unlink(path)
                os.close(fd)
                raise
            _HELD[key] = [fd, 1]
        return cls(key)

    def release(self) -> None:
        """Give up this holder's share; the last one removes the lock file and unlocks. Idempotent."""
        with _GUARD:
            if self._released:
                return
            self._released = True
            held = _HELD.get(self._key)
            if held is None:
                return
            held[1] -= 1
            if held[1] > 0:
                return
            del _HELD[self._key]
            with contextlib.suppress(OSError):
                os.unlink(self._key)  # while still locked, so nobody locks a file about to vanish
            os.close(held[0])
