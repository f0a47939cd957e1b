"""benchmarks/peers.sh answers a missing piece (the peer harness, which is not in the repository; the peers'
virtual environments; this project's) in one line on stderr with exit 2, naming what is missing and how to
supply it, before it writes anything. Fake harnesses stand in for the real one: nothing is timed."""

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "peers.sh"
pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="no bash")


def _executable(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


def _run(tmp_path, **env):
    out = tmp_path / "results"
    full = {**os.environ, "HOME": str(tmp_path / "home"), **env}
    for name in ("PEER_HARNESS", "PEER_VENVS", "VENV"):
        if name not in env:
            full.pop(name, None)
    proc = subprocess.run(["bash", str(SCRIPT), str(out)], env=full, capture_output=True, text=True, timeout=60,
                          check=False)
    return proc, out


@pytest.fixture
def harness(tmp_path):
    """A harness folder whose run.sh writes one peer's results file."""
    folder = tmp_path / "harness"
    _executable(folder / "run.sh", 'echo \'{"lib": "peer", "rows": [{"K": 100, "median_ms": 1.0}]}\' > "$1/peer.json"\n')
    return folder


@pytest.fixture
def venvs(tmp_path):
    folder = tmp_path / "venvs"
    _executable(folder / "jax" / "bin" / "python", "#!/bin/sh\nexit 0\n")
    return folder


def test_no_harness_is_one_line_naming_where_it_was_looked_for_and_the_variable(tmp_path):
    proc, out = _run(tmp_path, PEER_HARNESS=str(tmp_path / "nowhere"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(tmp_path / "nowhere") in lines[0] and "PEER_HARNESS" in lines[0] and "not part of" in lines[0]
    assert not out.exists()


def test_the_default_harness_is_the_shared_folder_beside_the_checkout(tmp_path):
    proc, _ = _run(tmp_path)
    expected = SCRIPT.parents[2] / "shared" / "bench" / "peers"
    if (expected / "run.sh").is_file():
        assert "no peer harness" not in proc.stderr
    else:
        assert proc.returncode == 2 and f"no peer harness at {expected} " in proc.stderr


def test_no_peer_environment_points_at_the_harness_setup(tmp_path, harness):
    proc, out = _run(tmp_path, PEER_HARNESS=str(harness), PEER_VENVS=str(tmp_path / "empty"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert f"bash {harness}/setup.sh" in proc.stderr and "PEER_VENVS" in proc.stderr
    assert not out.exists()


def test_no_project_environment_says_how_to_make_one(tmp_path, harness, venvs):
    proc, out = _run(tmp_path, PEER_HARNESS=str(harness), PEER_VENVS=str(venvs), VENV=str(tmp_path / "novenv"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "make test" in proc.stderr and "VENV=" in proc.stderr
    assert not out.exists()


def test_a_failing_harness_is_reported_with_its_log(tmp_path, venvs):
    broken = tmp_path / "broken"
    _executable(broken / "run.sh", "echo 'peer exploded' >&2\nexit 3\n")
    venv = tmp_path / "venv"
    _executable(venv / "bin" / "biased-mppi", "#!/bin/sh\nexit 0\n")
    proc, out = _run(tmp_path, PEER_HARNESS=str(broken), PEER_VENVS=str(venvs), VENV=str(venv))
    assert proc.returncode == 2 and "failed (exit 3)" in proc.stderr
    assert "peer exploded" in (out / "peers.log").read_text()


def test_with_every_piece_the_combined_table_is_printed(tmp_path, harness, venvs):
    venv = tmp_path / "venv"
    bench = ('#!/bin/sh\nwhile [ "$1" != "--json-file" ]; do shift; done\n'
             'echo \'{"lib": "biased_mppi", "rows": [{"K": 100, "median_ms": 0.5, "mode": "biased"}]}\' > "$2"\n')
    _executable(venv / "bin" / "biased-mppi", bench)
    (venv / "bin" / "python").symlink_to(sys.executable)
    proc, out = _run(tmp_path, PEER_HARNESS=str(harness), PEER_VENVS=str(venvs), VENV=str(venv), BENCH_CPU="0")
    assert proc.returncode == 0, proc.stderr
    assert "| biased_mppi (biased) | 0.500 |" in proc.stdout
    assert "| speed-up of biased_mppi (biased) over the fastest peer | 2.00x |" in proc.stdout
