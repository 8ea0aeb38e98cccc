"""The command line end to end, into temporary folders."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from support import CONFIG, PAPER_GAINS, ROOT, small_spec
from tuner.cli import main

def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tuner", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


def test_tune_writes_every_record_and_gains_load_in_evaluate(tmp_path: Path) -> None:
    spec = small_spec(tmp_path)
    out = tmp_path / "run"
    status = main(["tune", str(spec), "--out", str(out), "--skip-check", "--quiet"])
    assert status in (0, 1)
    for name in ("spec.yaml", "gains.yaml", "best.yaml", "history.jsonl", "summary.json",
                 "report.md"):
        assert (out / name).is_file(), name
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [h["simulations"] for h in history] == [16, 32, 48]
    assert all(b["best_loss"] <= a["best_loss"] for a, b in zip(history, history[1:]))
    summary = json.loads((out / "summary.json").read_text())
    assert [c["label"] for c in summary["controllers"]] == ["paper (Ziegler-Nichols)", "tuned"]
    tuned = summary["controllers"][1]
    for c in tuned["constraints"]:
        assert c["pass"] == (c["value"] is not None and c["value"] <= c["bound"])
        if c["value"] is not None:
            assert c["margin"] == pytest.approx(c["bound"] - c["value"])
    assert summary["seed"] == 1 and "numpy" in summary["versions"]
    # the LQR optimum bounds the quadratic cost of the tuned loop from below
    assert any("ratio" in ratio for ratio in summary["lqr"].values())
    for ratio in summary["lqr"].values():
        if "ratio" in ratio:
            assert ratio["ratio"] == pytest.approx(ratio["cost"] / ratio["lqr_bound"])
            assert ratio["ratio"] > 1
    report = (out / "report.md").read_text()
    assert "paper (Ziegler-Nichols)" in report and "| Overshoot (%) |" in report
    traces = sorted(p.name for p in (out / "traces").iterdir())
    assert traces == ["paper_recover.csv", "paper_step.csv", "tuned_recover.csv",
                      "tuned_step.csv"]
    header = (out / "traces" / "tuned_step.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "x", "x_dot", "theta", "theta_dot", "delta", "delta_dot",
                      "VL", "VR", "x_ref", "theta_ref"]

    again = tmp_path / "again"
    status = main(["evaluate", str(spec), "--gains", str(out / "gains.yaml"),
                   "--out", str(again)])
    evaluated = json.loads((again / "summary.json").read_text())["controllers"][0]
    assert evaluated["feasible"] == tuned["feasible"]
    assert status == (0 if tuned["feasible"] else 1)
    for a, b in zip(evaluated["constraints"], tuned["constraints"]):
        assert a["value"] == b["value"]


def test_same_seed_gives_bit_identical_gains(tmp_path: Path) -> None:
    spec = small_spec(tmp_path)
    gains = []
    for name in ("a", "b"):
        main(["tune", str(spec), "--out", str(tmp_path / name), "--skip-check", "--quiet"])
        gains.append((tmp_path / name / "gains.yaml").read_text().split("gains:")[1])
    assert gains[0] == gains[1]
    main(["tune", str(spec), "--out", str(tmp_path / "c"), "--skip-check", "--quiet",
          "--seed", "7"])
    assert (tmp_path / "c" / "gains.yaml").read_text().split("gains:")[1] != gains[0]


def test_paper_gains_fall_in_evaluate(tmp_path: Path) -> None:
    status = main(["evaluate", str(CONFIG), "--gains", str(PAPER_GAINS),
                   "--out", str(tmp_path)])
    assert status == 1
    summary = json.loads((tmp_path / "summary.json").read_text())["controllers"][0]
    assert summary["fell"]
    # the position loop's clamp delays the step's fall a little (1.04 s)
    assert all(0 < t < 1.2 for t in summary["failed_at"].values())


@pytest.mark.parametrize("edit, expected", [
    (lambda s: s["controller"]["loops"][1].update(kp="fast"),
     "controller.loops[1].kp: expected a number"),
    (lambda s: s["controller"]["loops"][0].update(measrue="x"),
     "controller.loops[0].measrue: unknown key (did you mean 'measure'?)"),
    (lambda s: s["plant"].update(id="segway"), "plant.id: unknown plant 'segway'"),
    (lambda s: s["scenarios"][0].update(duration=-1),
     "scenarios[0].duration: expected a positive number"),
    (lambda s: s["controller"]["loops"][0]["kp"].update(bounds=[5, -5]),
     "controller.loops[0].kp.bounds: lower bound 5 is not below upper bound -5"),
    (lambda s: s["scenarios"][1]["specs"]["x"].update(wobble=3),
     "scenarios[1].specs.x.wobble: unknown key"),
    (lambda s: s["scenarios"][0]["x0"].update(tilt=0.1),
     "scenarios[0].x0.tilt: unknown state"),
    (lambda s: s["simulation"].update(dt=0.003),
     "controller.dt: expected a whole multiple of simulation.dt"),
    (lambda s: s["scenarios"][0]["specs"]["x"].pop("scale"),
     "scenarios[0].specs.x: the signal neither steps nor starts off its reference"),
    (lambda s: s["scenarios"][1]["specs"]["x"].update(target="final"),
     "scenarios[1].specs.x: a signal that settles to its final value needs 'scale'"),
    (lambda s: s["scenarios"][0]["specs"]["VL"].update(target="final"),
     "scenarios[0].specs.VL.target: an input has no target"),
    (lambda s: s["scenarios"][0]["specs"]["x"].update(target="last"),
     "scenarios[0].specs.x.target: unknown value 'last'"),
    (lambda s: s["controller"].update(feedforward={"VX": 1.0}),
     "controller.feedforward.VX: unknown input"),
])
def test_bad_input_is_one_line_with_its_path_and_exit_2(tmp_path: Path, edit, expected) -> None:
    spec = yaml.safe_load(CONFIG.read_text())
    edit(spec)
    spec["baseline"]["gains"] = str(PAPER_GAINS)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(spec))
    result = run_cli("validate", str(path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {expected}"), lines


def test_tune_rejects_a_bad_optimiser(tmp_path: Path) -> None:
    result = run_cli("tune", str(CONFIG), "--optimiser", "annealing", "--skip-check",
                     "--out", str(tmp_path / "run"))
    assert result.returncode == 2 and "unknown optimiser 'annealing'" in result.stderr
    assert not (tmp_path / "run").exists()   # the folder made for the run is removed


def fuzzy_run(folder: Path) -> Path:
    """A run folder whose controller has fuzzy loops (a 4-simulation tune of the paper FLC)."""
    spec = yaml.safe_load((ROOT / "configs" / "nasir2011_flc.yaml").read_text())
    for scenario in spec["scenarios"]:
        scenario["duration"] = 1
        for channel in scenario["specs"].values():
            channel.pop("settling_time", None)
    spec["baseline"]["gains"] = str(ROOT / "configs" / "gains" / "nasir2011_flc_baseline.yaml")
    spec["optimiser"] = {"name": "cmaes", "budget": 4, "options": {"popsize": 4}}
    path = folder / "flc.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    assert main(["tune", str(path), "--out", str(folder / "run"), "--skip-check",
                 "--quiet"]) in (0, 1)
    return folder / "run"


@pytest.mark.parametrize("args, expected", [
    (["tune", "SPEC", "--seed", "-1"], "error: --seed: expected an integer >= 0, got -1"),
    (["tune", "SPEC", "--seed", "one"], "error: --seed: expected an integer, got 'one'"),
    (["tune", "SPEC", "--budget", "0"], "error: --budget: expected an integer >= 1, got 0"),
    (["tune", "SPEC", "--workers", "0"], "error: --workers: expected an integer >= 1, got 0"),
    (["pareto", "SPEC", "--budget", "0"], "error: --budget: expected an integer >= 1, got 0"),
    (["tune", "SPEC", "--skip-check", "--out", "FILE"], "error: --out: FILE is a file, not a "
                                                        "folder"),
    (["evaluate", "SPEC", "--gains", "GAINS", "--out", "FILE"],
     "error: --out: FILE is a file, not a folder"),
    (["baseline", "SPEC", "--method", "zn", "--out", "FILE"],
     "error: --out: FILE is a file, not a folder"),
    (["tune", "SPEC", "--skip-check", "--out", "FILE/run"], "error: --out: cannot create "
                                                            "FILE/run: "),
    (["linearise", "SPEC", "--out", "FOLDER"], "error: --out: FOLDER is a folder; expected a "
                                               "file name"),
    (["export", "RUN", "--out", "FILE"], "error: --out: FILE is a file, not a folder"),
    (["tune", "--resume", "FOLDER/nope"], "error: --resume: FOLDER/nope: no such folder"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path: Path, args: list[str],
                                               expected: str) -> None:
    (tmp_path / "file.txt").write_text("a file\n")
    names = {"SPEC": str(small_spec(tmp_path)), "GAINS": str(PAPER_GAINS),
             "FILE": str(tmp_path / "file.txt"), "FOLDER": str(tmp_path),
             "RUN": str(fuzzy_run(tmp_path)) if "RUN" in args else ""}

    def filled(text: str) -> str:
        for key, value in names.items():
            text = text.replace(key, value)
        return text

    result = run_cli(*map(filled, args))
    expected = filled(expected)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(expected), lines


def test_an_unwritable_out_folder_is_one_line_and_exit_2(tmp_path: Path) -> None:
    if os.geteuid() == 0:
        if not Path("/sys/kernel").is_dir():
            pytest.skip("no folder that root cannot write")
        folder = Path("/sys/kernel")
    else:
        folder = tmp_path / "ro"
        folder.mkdir(mode=0o500)
    result = run_cli("tune", str(small_spec(tmp_path)), "--skip-check", "--out", str(folder))
    assert result.returncode == 2
    assert result.stderr.strip() == (f"error: --out: cannot write in {folder}: "
                                     "Permission denied")


def test_version_and_the_last_wall_against_internal_errors(monkeypatch, capsys) -> None:
    from importlib import metadata

    from tuner import cli

    result = run_cli("--version")
    assert result.returncode == 0 and result.stdout == f"tuner {metadata.version('tuner')}\n"

    def broken(args) -> int:
        raise ZeroDivisionError("a bug " + "x" * 200)

    monkeypatch.setitem(cli.COMMANDS, "list", (broken, "list", []))
    monkeypatch.delenv("TUNER_DEBUG", raising=False)
    assert main(["list"]) == 1
    err = capsys.readouterr().err
    assert err == ("error: internal error: ZeroDivisionError: a bug " + "x" * 71 + "... "
                   "(set TUNER_DEBUG=1 for the traceback)\n")
    monkeypatch.setenv("TUNER_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["list"])


def test_another_optimiser_on_the_command_line_keeps_the_spec_options_it_takes(
        tmp_path: Path) -> None:
    # the spec's CMA-ES popsize 16 is also DE's total population: its first report comes
    # after the initial population and one generation, 2 x 16 rows, not 2 x max(15, 5 dim)
    # = 60; cmaes's sigma0 is not DE's and is dropped
    spec = small_spec(tmp_path, optimiser={"name": "cmaes", "budget": 48,
                                           "options": {"popsize": 16, "sigma0": 0.2}})
    out = tmp_path / "run"
    result = run_cli("tune", str(spec), "--optimiser", "de", "--skip-check", "--out", str(out))
    assert result.returncode in (0, 1), result.stderr
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [h["simulations"] for h in history] == [32, 48]


def test_missing_file_and_broken_yaml_exit_2(tmp_path: Path) -> None:
    assert run_cli("validate", str(tmp_path / "nope.yaml")).returncode == 2
    broken = tmp_path / "broken.yaml"
    broken.write_text("plant: [unclosed\n")
    result = run_cli("validate", str(broken))
    assert result.returncode == 2 and "not valid YAML" in result.stderr


def test_validate_and_list_shipped_configs() -> None:
    configs = sorted((ROOT / "configs").glob("*.yaml"))
    assert len(configs) >= 5
    for config in configs:
        assert main(["validate", str(config)]) == 0, config
    result = run_cli("list")
    assert result.returncode == 0
    for word in ("balancing-robot", "cmaes", "de", "nelder-mead", "settling_time", "pid"):
        assert word in result.stdout


@pytest.mark.slow
def test_check_declares_the_papers_scenario_infeasible() -> None:
    result = run_cli("check", str(ROOT / "configs" / "nasir2011_literal.yaml"))
    assert result.returncode == 1
    assert "INFEASIBLE" in result.stdout
    line = next(l for l in result.stdout.splitlines() if "largest recoverable theta" in l)
    assert 0.20 <= float(line.split(":")[1].split()[0]) <= 0.25
    result = run_cli("tune", str(ROOT / "configs" / "nasir2011_literal.yaml"), "--quiet")
    assert result.returncode == 1
    assert "infeasible" in result.stderr and "use --skip-check to tune anyway" in result.stderr


@pytest.mark.slow
def test_main_job_meets_every_constraint_and_is_linearly_stable(tmp_path: Path) -> None:
    # The position loop's clamp lets a stable pair meet every constraint: tune exits 0
    # with the shipped gains, and nothing grows on the linearisation.
    result = run_cli("tune", str(CONFIG), "--out", str(tmp_path), "--quiet")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "tuned controller meets every constraint;" in result.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    convex, paper, tuned = summary["controllers"]   # zn and relay design no loop
    assert convex["label"] == "convex (Ms 1.4, Mt 1.4)" and not convex["feasible"]
    assert [b["method"] for b in summary["baselines"]] == ["zn", "relay", "convex"]
    assert paper["fell"] and not tuned["fell"]
    assert all(c["pass"] for c in tuned["constraints"])
    assert summary["stability"]["stable"] is True
    assert "growing" not in summary["stability"]["lines"][0]
    assert summary["first_feasible"] is not None
    shipped = yaml.safe_load((ROOT / "configs" / "gains" /
                              "balancing_robot_pid_tuned.yaml").read_text())["gains"]
    # bit for bit within one numerical environment; another NumPy/BLAS/libm build moves
    # the last digits of the same search (1e-14 relative, measured)
    assert yaml.safe_load((tmp_path / "gains.yaml").read_text())["gains"] == \
        pytest.approx(shipped, rel=1e-9)


def test_interrupted_tune_keeps_its_best_result(tmp_path: Path) -> None:
    import signal
    import time

    spec = small_spec(tmp_path, optimiser={"name": "cmaes", "budget": 100000,
                                           "options": {"popsize": 16}})
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "tuner", "tune", str(spec), "--out",
                             str(out), "--skip-check"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / "history.jsonl").exists() or len(
            (out / "history.jsonl").read_text().splitlines()) < 2:
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in stderr
    assert "interrupted: best so far" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and summary["message"] == "interrupted"
    assert (out / "gains.yaml").read_text().split("gains:")[1] == \
        (out / "best.yaml").read_text().split("gains:")[1]


@pytest.mark.slow
def test_fuzzy_job_meets_every_constraint_beside_paper_flc_and_tuned_pid(tmp_path: Path) -> None:
    result = run_cli("tune", str(ROOT / "configs" / "balancing_robot_flc.yaml"), "--out",
                     str(tmp_path), "--quiet")
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    labels = [c["label"] for c in summary["controllers"]]
    assert labels == ["paper FLC (Table II)", "tuned PID", "tuned"]
    paper, pid, tuned = summary["controllers"]
    assert paper["fell"] and all(c["pass"] for c in tuned["constraints"])
    report = (tmp_path / "report.md").read_text()
    assert "| Specification | Bound | paper FLC (Table II) | tuned PID | tuned |" in report


def test_staged_search_keeps_what_earlier_stages_found(tmp_path: Path) -> None:
    spec = small_spec(tmp_path, optimiser={
        "name": "cmaes", "budget": 64, "options": {"popsize": 8},
        "stages": [{"share": 0.5, "parameters": ["tilt.*"]}, {"share": 0.5}]})
    out = tmp_path / "run"
    main(["tune", str(spec), "--out", str(out), "--skip-check", "--quiet"])
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [h["stage"] for h in history] == [0] * 4 + [1] * 4
    assert history[-1]["simulations"] == 64
    losses = [h["best_loss"] for h in history]
    assert all(b <= a for a, b in zip(losses, losses[1:]))


def test_a_stage_searches_only_its_parameters(tmp_path: Path) -> None:
    spec = small_spec(tmp_path, optimiser={
        "name": "cmaes", "budget": 32, "options": {"popsize": 8},
        "stages": [{"share": 1.0, "parameters": ["tilt.*"]}]})
    out = tmp_path / "run"
    main(["tune", str(spec), "--out", str(out), "--skip-check", "--quiet"])
    gains = yaml.safe_load((out / "gains.yaml").read_text())["gains"]
    # position gains stay at the middle of their ranges ([-50, 10], [-5, 5], [-50, 10])
    assert [gains[f"position.{g}"] for g in ("kp", "ki", "kd")] == pytest.approx(
        [-20.0, 0.0, -20.0], abs=1e-12)
    assert gains["tilt.kp"] != pytest.approx(-275.0)


def test_stage_patterns_that_match_nothing_are_a_path_error(tmp_path: Path) -> None:
    spec = small_spec(tmp_path, optimiser={
        "name": "cmaes", "budget": 16, "stages": [{"share": 1.0, "parameters": ["yaw.*"]}]})
    result = run_cli("tune", str(spec), "--skip-check", "--out", str(tmp_path / "r"))
    assert result.returncode == 2
    assert result.stderr.startswith("error: optimiser.stages[0].parameters: matches no")


def test_paper_gains_stay_up_only_on_the_printed_model(tmp_path: Path) -> None:
    main(["evaluate", str(ROOT / "configs" / "nasir2011_printed.yaml"), "--gains",
          str(PAPER_GAINS), "--out", str(tmp_path / "printed")])
    printed = json.loads((tmp_path / "printed" / "summary.json").read_text())["controllers"][0]
    assert not printed["fell"]
    assert printed["metrics"]["paper"]["theta"]["rise_time"] < 0.5  # paper: 0.26 s
    main(["evaluate", str(ROOT / "configs" / "nasir2011_literal.yaml"), "--gains",
          str(PAPER_GAINS), "--out", str(tmp_path / "corrected")])
    corrected = json.loads((tmp_path / "corrected" / "summary.json").read_text())
    assert corrected["controllers"][0]["failed_at"]["paper"] < 0.3
