"""A results file under two writers, in a read-only folder, on a full disk: one refused in one line, no row lost."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from biased_mppi.experiments import ResultsError, ResultsStore, grid, run_campaign
from biased_mppi.experiments import store as store_module
from biased_mppi.experiments.lock import lock_path
from biased_mppi.experiments.store import ResultsLocked, ResultsWriteError

HERE = Path(__file__).resolve().parent
from toy_scenario import ToyScenario  # noqa: E402  (tests/experiments is on sys.path)

ROW = {"scenario": "toy", "method": "good", "K": 10, "seed": 0, "total_cost": 1.0, "config": {}}

HOLD = """
import sys, time
from biased_mppi.experiments import ResultsStore
store = ResultsStore({path!r}, "toy")
print("holding", flush=True)
time.sleep(60)
"""

CAMPAIGN = """
import os, sys, time
sys.path.insert(0, {here!r})
from biased_mppi.experiments import ResultsError, ResultsStore, grid, run_campaign
from toy_scenario import ToyScenario
specs = grid(ToyScenario(delay=0.01), ["good", "bad", "fixed"], [10, 20], range(4))
try:
    store = ResultsStore({path!r}, "toy")
except ResultsError as e:
    print("refused:", e, flush=True)
    sys.exit(3)
print("holding", flush=True)
while not os.path.exists({go!r}):  # the test says when to go on: the other writer has been answered by then
    time.sleep(0.01)
run_campaign(ToyScenario, {{"delay": 0.01}}, specs, store, jobs=1)
"""


def hold(path):
    """A process holding the writer of ``path`` (started, holding, until killed)."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD.format(path=str(path))], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "holding"
    return proc


def test_a_second_writer_is_refused_naming_the_holder_and_readers_are_not(tmp_path):
    path = tmp_path / "r.jsonl"
    proc = hold(path)
    try:
        with pytest.raises(ResultsLocked, match=f"being written by process {proc.pid} on "):
            ResultsStore(path, "toy")
        reader = ResultsStore(path, "toy", read_only=True)  # a report, a dry run, a merge's source: never locked
        assert reader.rows == [] and reader.header["experiment"] == "toy"
    finally:
        proc.kill()
        proc.wait()
    # the holder died without releasing (SIGKILL): the kernel dropped the lock; its file is stale, taken over
    assert lock_path(path).is_file() and json.loads(lock_path(path).read_text())["pid"] == proc.pid
    with ResultsStore(path, "toy") as store:
        store.append(ROW)
        assert json.loads(lock_path(path).read_text())["pid"] == os.getpid()
    assert not lock_path(path).exists()  # a clean release leaves nothing behind
    assert len(ResultsStore(path, "toy", read_only=True).rows) == 1


def test_a_campaign_started_on_a_file_another_is_writing_is_refused_and_no_run_is_written_twice(tmp_path):
    path = tmp_path / "r.jsonl"
    go = tmp_path / "go"
    code = CAMPAIGN.format(here=str(HERE), path=str(path), go=str(go))

    def start():
        return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)

    first = start()
    assert first.stdout.readline().strip() == "holding"  # its store is open: it is the writer
    second = start()  # the same campaign again, on the same file, while the first has not finished
    assert second.wait(timeout=120) == 3, second.communicate()
    refused = second.stdout.read()
    assert refused.count("\n") == 1 and f"being written by process {first.pid}" in refused
    go.touch()
    assert first.wait(timeout=120) == 0, first.communicate()
    specs = grid(ToyScenario(), ["good", "bad", "fixed"], [10, 20], range(4))
    lines = path.read_text().splitlines()[1:]
    keys = [(r["method"], r["K"], r["seed"]) for r in map(json.loads, lines)]
    assert len(keys) == len(set(keys)) == len(specs)  # 0 duplicates, every run


def test_one_process_may_reopen_its_own_file(tmp_path):
    """Stores of one path in one process are one writer (a campaign resuming its store): the lock is shared."""
    path = tmp_path / "r.jsonl"
    first = ResultsStore(path, "toy")
    second = ResultsStore(path, "toy")
    second.append(ROW)
    second.close()
    assert lock_path(path).exists()  # still held by ``first``
    with pytest.raises(ResultsError, match="closed"):
        second.append({**ROW, "seed": 1})
    first.close()
    assert not lock_path(path).exists()


# ---------------------------------------------------------------------- filesystem faults
def _mount_tmpfs(where: Path, size: str) -> None:
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root (CAP_SYS_ADMIN); as a user the permission bits are tested instead")
    where.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True,
                         text=True)
    if res.returncode != 0:
        pytest.skip(f"mount -t tmpfs is not permitted here: {res.stderr.strip()}")


@pytest.fixture
def tmpfs(tmp_path):
    """A small tmpfs (root only: a mount) at tmp_path/mnt, unmounted afterwards; yields (folder, remount)."""
    where = tmp_path / "mnt"
    mounted = []

    def mount(size="256k"):
        _mount_tmpfs(where, size)
        mounted.append(where)
        return where

    yield mount
    for m in mounted:
        subprocess.run(["umount", "-l", str(m)], check=False)


def _read_only(folder: Path) -> None:
    res = subprocess.run(["mount", "-o", "remount,ro", str(folder)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"mount -o remount,ro is not permitted here: {res.stderr.strip()}")


def fill(path: Path) -> None:
    """Write ``path`` until the disk is full, to the last byte."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT)
    try:
        for chunk in (b"x" * 4096, b"x"):
            try:
                while True:
                    os.write(fd, chunk)
            except OSError:
                pass
    finally:
        os.close(fd)


def test_a_read_only_folder_is_one_line_before_any_run_and_keeps_its_rows(tmpfs):
    folder = tmpfs()
    path = folder / "r.jsonl"
    with ResultsStore(path, "toy") as store:
        store.append(ROW)
    before = path.read_bytes()
    _read_only(folder)
    with pytest.raises(ResultsError, match="Read-only file system") as err:
        ResultsStore(path, "toy")
    assert "\n" not in str(err.value)
    with pytest.raises(ResultsError, match="cannot write results there"):
        ResultsStore(folder / "new" / "r.jsonl", "toy")
    assert path.read_bytes() == before and len(ResultsStore(path, "toy", read_only=True).rows) == 1


def test_a_full_disk_is_one_line_no_torn_line_and_the_row_is_rescued(tmpfs, tmp_path, monkeypatch):
    monkeypatch.setattr(store_module, "RETRY_SECONDS", 0.01)
    folder = tmpfs("64k")
    path = folder / "r.jsonl"
    store = ResultsStore(path, "toy")
    specs = grid(ToyScenario(), ["good", "bad", "fixed"], [10, 20], range(12))  # more rows than a page holds
    run_campaign(ToyScenario, {}, specs[:2], store)
    fill(folder / "filler")  # the disk is full; the rows go on filling the file's last page, then fail
    with pytest.raises(ResultsWriteError, match="No space left on device") as err:
        run_campaign(ToyScenario, {}, specs, store)
    message = str(err.value)
    text = path.read_text()
    assert "\n" not in message and text.endswith("\n")  # one line; nothing torn
    kept = ResultsStore(path, "toy", read_only=True)
    assert kept.torn_tail is None and kept.rows == store.rows and 2 <= len(kept.rows) < len(specs)
    assert f"{len(kept.rows) - 2} runs of this session are saved" in message
    rescued = Path(message.split("saved in ")[1].split(" ")[0])
    try:
        assert ResultsStore(rescued, "toy", read_only=True).rows == [err.value.row]  # the failed row, not lost
    finally:
        rescued.unlink()
        rescued.parent.rmdir()
    store.close()
    (folder / "filler").unlink()  # space again: the same campaign resumes and finishes
    with ResultsStore(path, "toy") as again:
        run_campaign(ToyScenario, {}, specs, again)
    assert len(ResultsStore(path, "toy", read_only=True).rows) == len(specs)


def test_a_full_disk_at_opening_is_one_line(tmpfs):
    folder = tmpfs("16k")
    fill(folder / "filler")
    with pytest.raises(ResultsError, match="No space left on device") as err:
        ResultsStore(folder / "r.jsonl", "toy")
    assert "\n" not in str(err.value) and not (folder / "r.jsonl").exists()


def test_a_path_that_cannot_exist_is_one_line():
    with pytest.raises(ResultsError, match="/proc/nope: cannot write results there"):
        ResultsStore("/proc/nope/results.jsonl", "toy")

