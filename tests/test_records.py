"""The records layer: one locked writer per run folder, atomic files, a journal of whole lines."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from support import ROOT, small_spec, start_tune, wait_for
from tuner.cli import main
from tuner.errors import SpecError
from tuner.records.folder import (LOCK, append_history, clear_records, deferred_signals, interrupts,
                                  new_run_dir, open_run, read_history, run_records, write_text)


def dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# --- the lock ------------------------------------------------------------------------------

def test_open_run_locks_the_folder_and_releases_it_on_any_exit(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with open_run(out) as folder:
        holder = json.loads((folder / LOCK).read_text())
        assert holder["pid"] == os.getpid() and holder["host"] and holder["started"]
        with pytest.raises(SpecError, match=rf"^--out: .*run is in use by process {os.getpid()}"):
            with open_run(out):
                pass
        write_text(folder / "summary.json", "{}\n")
    assert not (out / LOCK).exists()
    with pytest.raises(RuntimeError):
        with open_run(out):
            raise RuntimeError("boom")
    assert not (out / LOCK).exists() and (out / "summary.json").exists()


def test_a_new_folder_that_stays_empty_is_removed(tmp_path: Path) -> None:
    with pytest.raises(SpecError):
        with open_run(tmp_path / "a" / "b"):
            raise SpecError("x", "the command failed before writing")
    assert not (tmp_path / "a").exists()   # nor the parent made for it
    existing = tmp_path / "kept"
    existing.mkdir()
    with open_run(existing):
        pass
    assert existing.is_dir()


def test_a_stale_lock_is_taken_over_and_a_torn_one_too(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    stale = {"pid": dead_pid(), "host": os.uname().nodename, "started": "2026-01-01T00:00:00"}
    (out / LOCK).write_text(json.dumps(stale))
    with open_run(out):
        assert json.loads((out / LOCK).read_text())["pid"] == os.getpid()
    assert not (out / LOCK).exists()
    (out / LOCK).write_text("")   # a writer killed between creating and writing it
    old = time.time() - 60
    os.utime(out / LOCK, (old, old))
    with open_run(out):
        assert json.loads((out / LOCK).read_text())["pid"] == os.getpid()
    assert not list(out.glob(f"{LOCK}*"))


def test_open_run_refuses_a_file_and_an_unwritable_folder(tmp_path: Path) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("not a folder\n")
    with pytest.raises(SpecError, match=r"^--out: .*file is a file, not a folder$"):
        with open_run(a_file):
            pass
    with pytest.raises(SpecError, match=r"^--resume: .*nope: no such folder$"):
        with open_run(tmp_path / "nope", option="--resume", create=False):
            pass
    if os.geteuid() == 0:   # root writes anywhere but in the kernel's folders
        if not Path("/sys/kernel").is_dir():
            pytest.skip("no folder that root cannot write")
        unwritable = Path("/sys/kernel")
    else:
        unwritable = tmp_path / "ro"
        unwritable.mkdir(mode=0o500)
    with pytest.raises(SpecError, match=r"^--out: cannot write in .*: "):
        with open_run(unwritable):
            pass
    with pytest.raises(SpecError, match=r"^--out: cannot create .*: "):
        with open_run(unwritable / "run"):
            pass


def test_new_run_dirs_are_distinct_within_one_second(tmp_path: Path) -> None:
    folders = {new_run_dir(tmp_path, "x") for _ in range(5)}
    assert len(folders) == 5 and all(f.is_dir() for f in folders)


# --- files ---------------------------------------------------------------------------------

def test_atomic_files_keep_the_umask_and_leave_no_temporary_file(tmp_path: Path) -> None:
    previous = os.umask(0o022)
    try:
        write_text(tmp_path / "a.txt", "one\n")
    finally:
        os.umask(previous)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_the_journal_is_whole_lines_and_a_torn_last_line_is_ignored(tmp_path: Path) -> None:
    path = tmp_path / "history.jsonl"
    assert read_history(path) == []
    for i in range(3):
        append_history(path, {"generation": i + 1})
    assert [e["generation"] for e in read_history(path)] == [1, 2, 3]
    with path.open("a") as handle:   # a writer killed mid-line
        handle.write('{"generation": 4, "best_lo')
    assert [e["generation"] for e in read_history(path)] == [1, 2, 3]
    path.write_text('{"generation": 1}\n{"gener\n{"generation": 3}\n')
    with pytest.raises(SpecError, match=r"history.jsonl: line 2: not a JSON object"):
        read_history(path)


def test_clear_records_removes_only_tuners_own_files(tmp_path: Path) -> None:
    ours = ["summary.json", "history.jsonl", "figures/responses.png", "traces/tuned_step.csv",
            "frequency/tuned.csv",
            "baselines/zn/baseline.json", ".gains.yaml.0a1b2c3d.tmp", "spec.yaml"]
    theirs = ["notes.txt", "figures/sketch.svg", "data/spec.yaml"]
    for name in ours + theirs:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x\n")
    assert run_records(tmp_path) == ["history.jsonl", "summary.json"]
    clear_records(tmp_path, keep=(tmp_path / "spec.yaml",))
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert left == sorted(theirs + ["spec.yaml"])
    assert not (tmp_path / "traces").exists() and not (tmp_path / "baselines").exists()
    assert run_records(tmp_path) == []


def test_deferred_signals_finish_the_block_then_raise(tmp_path: Path) -> None:
    done = []
    with pytest.raises(KeyboardInterrupt) as caught:
        with interrupts():
            with deferred_signals():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)   # the handler runs here and holds the signal back
                done.append("rest of the block")
    assert done == ["rest of the block"] and caught.value.signum == signal.SIGTERM


# --- one run per folder, on the command line -----------------------------------------------

def history_lines(out: Path) -> int:
    return len((out / "history.jsonl").read_text().splitlines())


def test_tuning_into_a_run_folder_is_refused_and_force_replaces_its_records(
        tmp_path: Path, capsys) -> None:
    spec = small_spec(tmp_path)
    out = tmp_path / "run"
    assert main(["tune", str(spec), "--out", str(out), "--skip-check", "--quiet"]) in (0, 1)
    (out / "notes.txt").write_text("mine\n")
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    assert main(["tune", str(spec), "--out", str(out), "--skip-check", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: --out: {out} holds the records of a run")
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before

    assert main(["tune", str(spec), "--out", str(out), "--skip-check", "--quiet", "--force",
                 "--seed", "7"]) in (0, 1)
    assert history_lines(out) == 3   # one run's generations of 16, not two runs'
    assert json.loads((out / "summary.json").read_text())["seed"] == 7
    assert (out / "notes.txt").read_text() == "mine\n"
    assert not (out / LOCK).exists()

    # evaluate too writes one run's records: none of the tune's history stays
    gains = tmp_path / "gains.yaml"
    gains.write_bytes((out / "gains.yaml").read_bytes())
    assert main(["evaluate", str(spec), "--gains", str(gains), "--out", str(out)]) == 2
    assert main(["evaluate", str(spec), "--gains", str(gains), "--out", str(out),
                 "--force"]) in (0, 1)
    assert not (out / "history.jsonl").exists() and not (out / "checkpoint.json").exists()
    assert (out / "notes.txt").exists()


def test_a_second_tune_into_a_folder_in_use_is_refused_at_once(tmp_path: Path) -> None:
    spec = small_spec(tmp_path)
    out = tmp_path / "run"
    first = start_tune(spec, out, hold="generation=1", hold_dir=tmp_path)
    wait_for(tmp_path / "generation=1", first)   # it holds the lock, mid-search
    began = time.monotonic()
    second = start_tune(spec, out)
    _, err = second.communicate(timeout=120)
    assert second.returncode == 2
    assert err.strip() == (f"error: --out: {out} is in use by process {first.pid} on "
                           f"{os.uname().nodename} (since "
                           f"{json.loads((out / LOCK).read_text())['started']}); "
                           "wait for it to end")
    assert time.monotonic() - began < 60   # no waiting for the first to end
    resumed = subprocess.run([sys.executable, "-m", "tuner", "tune", "--resume", str(out)],
                             cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 2
    assert resumed.stderr.startswith(f"error: --resume: {out} is in use by process {first.pid}")
    (tmp_path / "generation=1").unlink()
    first.communicate(timeout=300)
    assert first.returncode in (0, 1)
    assert history_lines(out) == 3 and not (out / LOCK).exists()


def test_a_tune_takes_over_the_stale_lock_of_a_killed_one(tmp_path: Path) -> None:
    spec = small_spec(tmp_path)
    out = tmp_path / "run"
    killed = start_tune(spec, out, hold="generation=1", hold_dir=tmp_path)
    wait_for(tmp_path / "generation=1", killed)
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=60)
    assert json.loads((out / LOCK).read_text())["pid"] == killed.pid   # left behind
    assert main(["tune", "--resume", str(out), "--quiet"]) in (0, 1)
    assert history_lines(out) == 3 and not (out / LOCK).exists()
