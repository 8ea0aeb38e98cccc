"""Signals and exits: a run stopped at any moment keeps whole, resumable records.

The moments are reached with the ``TUNER_TEST_HOLD`` hook (tuner.progress): the run
creates ``<dir>/<moment>`` and waits until the test removes it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from support import ROOT, small_spec, start_tune, wait_for
from tuner.records.checkpoint import CHECKPOINT
from tuner.cli import main
from tuner.records.folder import LOCK, run_records


def gains(run: Path) -> str:
    return (run / "gains.yaml").read_text().split("gains:")[1]


@pytest.fixture(scope="module")
def spec(tmp_path_factory) -> Path:
    return small_spec(tmp_path_factory.mktemp("spec"))


@pytest.fixture(scope="module")
def uninterrupted(spec: Path, tmp_path_factory) -> Path:
    """The spec's run, tuned without interruption."""
    out = tmp_path_factory.mktemp("whole") / "run"
    assert main(["tune", str(spec), "--out", str(out), "--skip-check", "--quiet"]) in (0, 1)
    return out


def assert_resumes_to(out: Path, uninterrupted: Path) -> None:
    """``tune --resume`` completes the run to the uninterrupted run's records."""
    assert main(["tune", "--resume", str(out), "--quiet"]) in (0, 1)
    assert gains(out) == gains(uninterrupted)
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["interrupted"] and summary["missing"] == []
    assert (out / "report.md").is_file() and not (out / LOCK).exists()
    assert (out / "history.jsonl").read_text().count("\n") == 3


# (moment, signal, what the interrupted run's summary says is missing)
MOMENTS = [
    ("generation=1", signal.SIGINT, ["the rest of the search"]),
    ("generation=2", signal.SIGTERM, ["the rest of the search"]),
    ("baselines", signal.SIGINT, ["the baselines"]),
    ("baselines", signal.SIGTERM, ["the baselines"]),
    ("records", signal.SIGTERM, []),   # held back until the records are whole
    ("report", signal.SIGINT, ["the report"]),
    ("report", signal.SIGTERM, ["the report"]),
]


@pytest.mark.parametrize("moment, signum, missing", MOMENTS,
                         ids=[f"{m}-{s.name}" for m, s, _ in MOMENTS])
def test_a_signal_at_each_moment_exits_128_plus_it_and_the_run_resumes(
        tmp_path: Path, spec: Path, uninterrupted: Path, moment: str,
        signum: signal.Signals, missing: list[str]) -> None:
    out = tmp_path / "run"
    proc = start_tune(spec, out, hold=moment, hold_dir=tmp_path)
    wait_for(tmp_path / moment, proc)
    proc.send_signal(signum)
    (tmp_path / moment).unlink()   # a held-back signal waits for the block to finish
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signum, stderr
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["missing"] == missing and summary["interrupted"] == bool(missing)
    assert gains(out) == (out / "best.yaml").read_text().split("gains:")[1]
    assert (out / "report.md").exists() == ("the report" not in missing)
    assert (out / CHECKPOINT).is_file() and not (out / LOCK).exists()
    assert not list(out.rglob(".*.tmp"))
    if missing:
        assert f"`tuner tune --resume {out}` completes the run" in stderr
    assert_resumes_to(out, uninterrupted)


def workers_of(pid: int) -> set[int]:
    """The pool workers (spawned processes) whose parent is ``pid``, from /proc."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"spawn_main" in cmdline:
            found.add(int(entry.name))
    return found


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] \
            != "Z"
    except OSError:
        return False


def poll(condition, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"not so after {timeout} s"
        time.sleep(0.05)


linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
PROCESSES = ("--executor", "processes", "--workers", "2")


@linux_only
def test_sigkill_of_a_processes_run_leaves_no_worker_alive(tmp_path: Path, spec: Path) -> None:
    proc = start_tune(spec, tmp_path / "run", *PROCESSES, hold="generation=1",
                      hold_dir=tmp_path)
    wait_for(tmp_path / "generation=1", proc)
    workers = workers_of(proc.pid)
    assert len(workers) == 2
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    poll(lambda: not any(alive(pid) for pid in workers))


@linux_only
def test_a_killed_worker_is_replaced_and_the_run_ends_as_on_one_process(
        tmp_path: Path, spec: Path, uninterrupted: Path) -> None:
    out = tmp_path / "run"
    proc = start_tune(spec, out, *PROCESSES, hold="generation=1", hold_dir=tmp_path)
    wait_for(tmp_path / "generation=1", proc)
    os.kill(min(workers_of(proc.pid)), signal.SIGKILL)
    (tmp_path / "generation=1").unlink()
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode in (0, 1), stderr
    assert "warning: a worker process died; " in stderr and "Traceback" not in stderr
    assert gains(out) == gains(uninterrupted)


@linux_only
def test_a_worker_killed_again_on_the_retry_ends_the_run_resumable(
        tmp_path: Path, spec: Path, uninterrupted: Path) -> None:
    out = tmp_path / "run"
    proc = start_tune(spec, out, *PROCESSES, hold="generation=1,retry", hold_dir=tmp_path)
    wait_for(tmp_path / "generation=1", proc)
    first = workers_of(proc.pid)
    os.kill(min(first), signal.SIGKILL)
    (tmp_path / "generation=1").unlink()
    wait_for(tmp_path / "retry", proc)   # the fresh pool got the chunks
    fresh = workers_of(proc.pid) - first
    assert fresh
    os.kill(min(fresh), signal.SIGKILL)
    (tmp_path / "retry").unlink()
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == (
        "error: a worker process died, and one of the fresh pool that ran its chunks again "
        f"died too; the checkpoint is intact: `tuner tune --resume {out}` continues the run")
    assert not (out / "gains.yaml").exists() and not (out / LOCK).exists()
    assert_resumes_to(out, uninterrupted)


def test_a_closed_stdout_ends_quietly_with_141() -> None:
    read, write = os.pipe()
    os.close(read)   # the reader is gone before a line is written (as after | head -1)
    proc = subprocess.Popen([sys.executable, "-m", "tuner", "list"], cwd=ROOT, stdout=write,
                            stderr=subprocess.PIPE, text=True)
    os.close(write)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 141 and stderr == ""


@pytest.mark.slow
@settings(max_examples=5, deadline=None, suppress_health_check=list(HealthCheck))
@given(delay=st.floats(0.0, 2.5), signum=st.sampled_from([signal.SIGINT, signal.SIGTERM]))
def test_a_signal_at_a_random_moment_keeps_the_run_resumable(
        spec: Path, uninterrupted: Path, delay: float, signum: signal.Signals) -> None:
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run"
        proc = start_tune(spec, out)
        wait_for(out / LOCK, proc)   # the handlers are in place before the folder is locked
        time.sleep(delay)            # the random moment
        proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=300)
        assert "Traceback" not in stderr
        # it had finished; or the command had returned, its records whole and its folder
        # unlocked, and the signal met the interpreter's shutdown (the default action)
        finished = proc.returncode == -signum and (out / "gains.yaml").exists() \
            and not (out / LOCK).exists()
        if proc.returncode in (0, 1) or finished:
            assert gains(out) == gains(uninterrupted)
            return
        assert proc.returncode == 128 + signum, stderr
        if not (out / CHECKPOINT).exists():   # before the first simulations: no records
            assert not out.exists() or run_records(out) == []
            return
        assert_resumes_to(out, uninterrupted)
