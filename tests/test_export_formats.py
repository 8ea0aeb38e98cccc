"""``tuner export --format control | matlab``: the python-control objects step as tuner's PID
loops do (limits inactive) to 1e-12, the MATLAB script builds the same transfer functions in
GNU Octave, and ``tune --start`` takes the control export as its start."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import control
import numpy as np
import pytest
import yaml

import tuner
from tuner.cli import main
from tuner.commands.export import (CONTROL_FILE, FORMATS, MATLAB_FILE, PRECISIONS, c_identifier,
                                   write_export)
from tuner.maths.ops import NUMPY

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def unlimited(config: str, **first: float) -> tuple[tuner.api.Problem, dict[str, float]]:
    """A shipped config's problem with its loops' limits inactive and the first loop's fields
    replaced by ``first`` (setpoint weights), and its start values."""
    problem = tuner.build_problem(CONFIGS / f"{config}.yaml")
    loops = [dataclasses.replace(loop, output_limits=(-np.inf, np.inf))
             for loop in problem.controller.loops]
    loops[0] = dataclasses.replace(loops[0], **first)
    controller = dataclasses.replace(problem.controller, loops=tuple(loops))
    return dataclasses.replace(problem, controller=controller), dict(problem.values)


PROBLEMS = {"parallel, weighted and on the measurement": ("mimo_state_space_pid",
                                                          {"b": 0.6, "c": 0.3}),
            "standard form": ("linear_third_order_pidstd", {}),
            "standard form, weighted": ("linear_third_order_pidstd", {"b": 0.8, "c": 0.4})}


def pid_steps(loop: object, values: dict[str, float], y: np.ndarray, r: np.ndarray
              ) -> np.ndarray:
    """tuner's PID loop stepped on ``y`` and ``r`` with its limits inactive."""
    state = loop.initial_state(np.array([y[0]]), np.array([r[0]]))
    out = []
    for yk, rk in zip(y, r):
        u, _, partial = loop.output(values, state, np.array([yk]), np.array([rk]), NUMPY)
        state = loop.advance(values, partial, np.array([yk]), np.array([rk]),
                             lambda push: np.zeros(1, dtype=bool), NUMPY)
        out.append(float(u[0]))
    return np.array(out)


@pytest.mark.parametrize("case", list(PROBLEMS))
def test_the_control_objects_step_as_tuner_s_pid_loops(case: str, tmp_path: Path) -> None:
    config, first = PROBLEMS[case]
    problem, values = unlimited(config, **first)
    write_export(problem, values, "control", tmp_path)
    loops = tuner.control_loops(tmp_path / CONTROL_FILE)
    assert set(loops) == {loop.name for loop in problem.controller.loops}
    rng = np.random.default_rng(3)
    n = 400
    y, r = rng.normal(size=n), np.repeat(rng.normal(size=n // 40), 40)
    y[0] = r[0] = 0.0   # from rest: the transfer functions' initial state
    for loop in problem.controller.loops:
        feedback, reference = loops[loop.name]
        assert feedback.dt == reference.dt == problem.controller.dt
        t = np.arange(n) * loop.dt
        u = (control.forced_response(reference, t, r).outputs
             - control.forced_response(feedback, t, y).outputs)
        expected = pid_steps(loop, values, y, r)
        assert np.max(np.abs(u - expected)) <= 1e-12 * max(1.0, np.abs(expected).max())
    document = yaml.safe_load((tmp_path / CONTROL_FILE).read_text())
    loop = problem.controller.loops[0]
    assert document["parallel"][loop.name]["b"] == loop.weights(values)[0]
    assert document["parallel"][loop.name]["kp"] == loop.parallel(values)[0]


def test_tune_starts_from_a_control_export(tmp_path: Path) -> None:
    config = CONFIGS / "linear_third_order_pidstd.yaml"
    problem = tuner.build_problem(config)
    start = {n: float(v) for n, v in problem.values.items()}
    start = {**start, **{p.name: 0.5 * (p.low + p.high) if not p.log else
                         float(np.sqrt(p.low * p.high)) for p in problem.space.parameters}}
    write_export(problem, start, "control", tmp_path)
    assert main(["tune", str(config), "--start", str(tmp_path / CONTROL_FILE), "--budget", "2",
                 "--seed", "1", "--skip-check", "--out", str(tmp_path / "run"),
                 "--quiet"]) in (0, 1)
    started = tuner.api._start_from(problem, tmp_path / CONTROL_FILE)
    for p in started.space.parameters:
        assert started.space.decode(started.space.start()[None, :])[p.name][0] == pytest.approx(
            start[p.name], rel=1e-9)


def test_a_control_file_without_transfer_functions_is_one_line(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture
                                                                ) -> None:
    path = tmp_path / "gains.yaml"
    path.write_text("gains: {pid.kp: 1.0}\n")
    with pytest.raises(tuner.errors.SpecError, match=r"gains.yaml: transfer"):
        tuner.control_loops(path)
    path.write_text("gains: {pid.kp: 1.0}\ntransfer: {pid: {dt: -1, numerator: [1], "
                    "denominator: [1], reference_numerator: [1], reference_denominator: [1]}}\n")
    with pytest.raises(tuner.errors.SpecError, match=r"transfer.pid.dt"):
        tuner.control_loops(path)


def test_fuzzy_only_runs_refuse_the_pid_formats(tmp_path: Path,
                                                capsys: pytest.CaptureFixture) -> None:
    result = tuner.tune(CONFIGS / "balancing_robot_flc_smooth.yaml", budget=2, seed=1,
                        out=tmp_path / "run", check=False, baselines=False, report=False)
    for fmt in ("matlab", "control"):
        assert main(["export", str(result.run_dir), "--format", fmt]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "has none" in err and "Traceback" not in err
    with pytest.raises(SystemExit) as stopped:
        main(["export", str(result.run_dir), "--format", "c", "--precision", "half"])
    assert stopped.value.code == 2
    with pytest.raises(tuner.errors.SpecError, match="--precision"):
        tuner.export(result.run_dir, "c", precision="half")


def test_the_command_line_offers_the_formats_the_export_writes() -> None:
    from tuner.cli import COMMANDS

    options = {names[0]: spec for names, spec in COMMANDS["export"][2]}
    assert tuple(options["--format"]["choices"]) == FORMATS
    assert tuple(options["--precision"]["choices"]) == PRECISIONS


def octave_control() -> str | None:
    """Why the MATLAB script cannot be checked here, or None when it can."""
    octave = shutil.which("octave")
    if octave is None:
        return "GNU Octave is not installed (apt-get install octave octave-control)"
    ran = subprocess.run([octave, "--no-gui", "--quiet", "--eval", "pkg load control"],
                         capture_output=True, text=True, timeout=120)
    if ran.returncode != 0:
        return "Octave's control package does not load (apt-get install octave-control)"
    return None


@pytest.mark.parametrize("case", list(PROBLEMS))
def test_the_matlab_script_builds_the_loops_in_octave(case: str, tmp_path: Path) -> None:
    why = octave_control()
    if why:
        pytest.skip(why)
    config, first = PROBLEMS[case]
    problem, values = unlimited(config, **first)
    write_export(problem, values, "matlab", tmp_path)
    script = (tmp_path / MATLAB_FILE).read_text()
    loops = problem.controller.loops
    form = "pidstd" if loops[0].form == "standard" else "pid"
    weighted = "" if loops[0].weights(values) == (1.0, 1.0) else "2"
    assert f"C_{c_identifier(loops[0].name).lower()} = {form}{weighted}(" in script
    printing = "; ".join(
        f"[n, d] = tfdata(C_{c_identifier(loop.name).lower()}, 'v'); printf('%.17g ', n / d(1)); "
        f"printf('|'); printf('%.17g ', d / d(1)); "
        f"printf('|%.17g\\n', C_{c_identifier(loop.name).lower()}.Ts)" for loop in loops)
    ran = subprocess.run(["octave", "--no-gui", "--quiet", "--eval",
                          f"pkg load control; tuner_controller; {printing}; disp(M)"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert ran.returncode == 0, ran.stderr
    lines = ran.stdout.splitlines()
    for loop, line in zip(loops, lines):
        numerator, denominator, ts = line.split("|")
        num, den = loop.transfer(values)
        got_num = np.array(numerator.split(), dtype=float)
        got_den = np.array(denominator.split(), dtype=float)
        np.testing.assert_allclose(got_num, num[-got_num.size:] / den[0], rtol=1e-12)
        np.testing.assert_allclose(got_den, den[-got_den.size:] / den[0], rtol=1e-12)
        assert float(ts) == loop.dt
    matrix = np.array([row.split() for row in lines[len(loops):]], dtype=float)
    assert matrix.shape == (len(problem.controller.inputs), len(loops))
