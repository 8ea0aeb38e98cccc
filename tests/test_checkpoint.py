"""Resumable runs: a run killed at any point continues to the uninterrupted result."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from test_cli import ROOT, small_spec
from test_optimisers import Recorder, sphere
from tuner.checkpoint import CHECKPOINT, Journal, RunStart
from tuner.cli import main
from tuner.optimisers import NEEDS_PROBLEM, OPTIMISERS, get_optimiser

START = RunStart("", None, 0, 300, "cmaes", {}, [])


@pytest.mark.parametrize("name", sorted(set(OPTIMISERS) - NEEDS_PROBLEM))
def test_replay_continues_exactly_where_the_record_stops(tmp_path: Path, name: str) -> None:
    """Answering the first calls from the record, the optimiser asks what it asked before."""
    def run(journal: Journal, fun: Recorder):
        return get_optimiser(name)(journal.wrap(fun), 4, 300, np.random.default_rng(5))

    full = Journal(tmp_path / CHECKPOINT, START)
    whole = Recorder(sphere)
    expected = run(full, whole)
    full.save(0, 0.0)
    cut = len(full.calls) // 3
    recorded = json.loads((tmp_path / CHECKPOINT).read_text())["calls"][:cut]
    rest = Recorder(sphere)
    resumed = run(Journal(tmp_path / CHECKPOINT, START, recorded), rest)
    assert np.array_equal(resumed.x, expected.x) and resumed.fun == expected.fun
    assert (resumed.nfev, resumed.nit) == (expected.nfev, expected.nit)
    assert len(rest.batches) == len(whole.batches) - cut  # the recorded calls were not re-run
    assert all(np.array_equal(a, b) for a, b in zip(rest.batches, whole.batches[cut:]))


def test_a_replay_that_asks_for_other_rows_is_refused(tmp_path: Path) -> None:
    journal = Journal(tmp_path / CHECKPOINT, START)
    journal.wrap(sphere)(np.full((2, 4), 0.5))
    changed = Journal(tmp_path / CHECKPOINT, START, journal.calls)
    with pytest.raises(ValueError, match="cannot resume: objective call 0 asks for other"):
        changed.wrap(sphere)(np.full((2, 4), 0.25))


def resumable_spec(tmp_path: Path, name: str = "cmaes", budget: int = 96,
                   options: dict | None = None) -> Path:
    """Two stages, 2 s scenarios; with CMA-ES 12 generations of 8, a run of a few seconds."""
    spec = small_spec(tmp_path, optimiser={
        "name": name, "budget": budget, "options": {"popsize": 8} if options is None else options,
        "stages": [{"share": 0.5, "parameters": ["tilt.*"]}, {"share": 0.5}]})
    text = spec.read_text().replace("duration: 3", "duration: 2")
    spec.write_text(text)
    return spec


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    """The run directory of the resumable spec, tuned without interruption."""
    tmp_path = tmp_path_factory.mktemp("uninterrupted")
    spec = resumable_spec(tmp_path)
    main(["tune", str(spec), "--out", str(tmp_path / "whole"), "--skip-check", "--quiet"])
    assert len((tmp_path / "whole" / "history.jsonl").read_text().splitlines()) == 12
    return tmp_path / "whole"


def start_tune(spec: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tuner", "tune", str(spec), "--out", str(out),
                             "--skip-check", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for_generations(proc: subprocess.Popen, out: Path, generations: int) -> None:
    deadline = time.time() + 120
    while True:
        try:
            if json.loads((out / CHECKPOINT).read_text())["generations"] >= generations:
                return
        except (OSError, ValueError):
            pass
        assert time.time() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)


def gains(run: Path) -> str:
    return (run / "gains.yaml").read_text().split("gains:")[1]


def test_a_killed_tune_resumes_to_the_uninterrupted_gains(tmp_path: Path,
                                                          uninterrupted: Path) -> None:
    spec = resumable_spec(tmp_path)
    whole = (uninterrupted / "history.jsonl").read_text().splitlines()

    out = tmp_path / "killed"
    proc = start_tune(spec, out)
    wait_for_generations(proc, out, 3)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    saved = json.loads((out / CHECKPOINT).read_text())["generations"]
    assert 3 <= saved < 12 and not (out / "gains.yaml").exists()  # killed mid-run

    status = main(["tune", "--resume", str(out), "--quiet"])
    assert status in (0, 1)
    assert gains(out) == gains(uninterrupted)
    resumed = (out / "history.jsonl").read_text().splitlines()
    assert [json.loads(l)["best_loss"] for l in resumed] == \
        [json.loads(l)["best_loss"] for l in whole]
    assert json.loads((out / "summary.json").read_text())["nfev"] == 96


def test_sigterm_keeps_the_best_and_a_resumable_checkpoint(tmp_path: Path,
                                                           uninterrupted: Path) -> None:
    spec = resumable_spec(tmp_path)
    out = tmp_path / "terminated"
    proc = start_tune(spec, out)
    wait_for_generations(proc, out, 2)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert "Traceback" not in stderr and "interrupted: best so far" in stdout
    assert json.loads((out / "summary.json").read_text())["interrupted"]
    assert gains(out) == (out / "best.yaml").read_text().split("gains:")[1]
    assert not list(out.glob(".*.tmp"))  # no temporary file left behind

    main(["tune", "--resume", str(out), "--quiet"])
    assert gains(out) == gains(uninterrupted)


def test_resume_refuses_a_changed_run_and_a_folder_without_checkpoint(tmp_path: Path,
                                                                      capsys) -> None:
    assert main(["tune", "--resume", str(tmp_path), "--seed", "3"]) == 2
    assert capsys.readouterr().err.startswith("error: --resume: continues the run as it "
                                              "started: drop --seed")
    assert main(["tune", "--resume", str(tmp_path)]) == 2
    assert "cannot read the checkpoint" in capsys.readouterr().err
    assert main(["tune"]) == 2
    assert "expected a SPEC file, or --resume RUN" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("name, options", [("de", {"popsize": 8}), ("nelder-mead", {})])
def test_every_optimiser_resumes_after_sigkill(tmp_path: Path, name: str, options: dict) -> None:
    spec = resumable_spec(tmp_path, name, 48, options)
    main(["tune", str(spec), "--out", str(tmp_path / "whole"), "--skip-check", "--quiet"])
    out = tmp_path / "killed"
    proc = start_tune(spec, out)
    wait_for_generations(proc, out, 3)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert not (out / "gains.yaml").exists()
    main(["tune", "--resume", str(out), "--quiet"])
    assert gains(out) == gains(tmp_path / "whole")
    assert (out / "history.jsonl").read_text().count("\n") == \
        (tmp_path / "whole" / "history.jsonl").read_text().count("\n")
