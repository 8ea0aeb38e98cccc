"""Sensors and actuators: measurement noise, quantisation, delay, rate limits, random
disturbances; the same realisation for every candidate, executor and resumed run."""

from __future__ import annotations

import csv
import dataclasses
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from scipy.signal import welch

import tuner
from support import PAPER_GAINS, ROOT, small_spec
from tuner.cli import main
from tuner.controllers.loops import LoopController
from tuner.controllers.pid import PIDLoop
from tuner.maths.ops import NUMPY
from tuner.model.signals import noise
from tuner.problem.build import build
from tuner.records.executors import open_executor
from tuner.simulation.compiled import compiler_available
from tuner.spec import load, read_gains_file
from tuner.spec.settings import ExecutorSpec

NOISY = ROOT / "configs" / "balancing_robot_pid_noisy.yaml"
SENSORS = {"theta": {"noise": 0.002, "bandwidth": 20.0, "quantum": 0.0005, "delay": 0.01},
           "x": {"quantum": 0.0005}}
ACTUATORS = {"VL": {"rate_limit": 600.0}, "VR": {"rate_limit": 600.0}}


def real_spec(tmp_path: Path, **changes: object) -> Path:
    """The shipped noisy robot spec with band-limited tilt noise, both sensors quantised,
    the tilt delayed by a sample and the motors' rate limited; ``changes`` replace
    top-level sections."""
    spec = yaml.safe_load(NOISY.read_text())
    spec["baseline"]["gains"] = str(PAPER_GAINS)
    spec.update(sensors=SENSORS, actuators=ACTUATORS, **changes)
    path = tmp_path / "real.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def candidates(problem, k: int, seed: int = 0) -> np.ndarray:
    """Unit-cube candidates near the shipped tuned gains (so that most stand)."""
    tuned = read_gains_file(ROOT / "configs" / "gains" / "balancing_robot_pid_tuned.yaml",
                            tuple(problem.values))
    rng = np.random.default_rng(seed)
    return np.clip(problem.space.encode(tuned) + 0.02 * rng.standard_normal(
        (k, problem.space.dim)), 0, 1)


def p_controller(**hardware: object) -> LoopController:
    """One proportional loop ``u = y_ref - y`` (kp 1) on input ``u``, no limits."""
    loop = PIDLoop("p", 0.01, 0.0, (-np.inf, np.inf))
    return LoopController(0.01, (loop,), ("y",), ("u",), (("u", "p"),), ((-np.inf, np.inf),),
                          **hardware)


P_GAINS = {"p.kp": 1.0, "p.ki": 0.0, "p.kd": 0.0, "mix.u.p": 1.0}


def commands(controller: LoopController, ys: np.ndarray) -> np.ndarray:
    """The controller's input at each sample, measuring ``ys`` (samples, rows) with r = 0."""
    params = controller.prepare({n: np.full(ys.shape[1], v) for n, v in P_GAINS.items()})
    r = np.zeros((ys.shape[1], 1))
    state = controller.initial_state(ys[0][:, None], r, NUMPY)
    out = []
    for y in ys:
        u, state = controller.step(params, state, y[:, None], r, NUMPY)
        out.append(u[:, 0])
    return np.array(out)


# --- the sensor and actuator formulas ------------------------------------------------------

def test_quantisation_rounds_to_the_nearest_multiple_of_the_quantum() -> None:
    q = 0.0005
    y = np.array([0.0007, 0.0008, -0.0007, -0.0008, 0.0, 0.00024, -0.00026, 1.23456])
    expected = np.array([0.0005, 0.001, -0.0005, -0.001, 0.0, 0.0, -0.0005, 1.2345])
    u = commands(p_controller(quanta=(q,)), y[None])[0]
    np.testing.assert_allclose(-u, expected, rtol=0, atol=1e-15)
    # a sweep: always a whole number of quanta, never more than half a quantum off
    sweep = np.random.default_rng(1).uniform(-0.01, 0.01, 1000)
    measured = -commands(p_controller(quanta=(q,)), sweep[None])[0]
    np.testing.assert_allclose(measured / q, np.round(measured / q), rtol=0, atol=1e-9)
    assert np.all(np.abs(measured - sweep) <= q / 2 + 1e-15)


def test_a_delay_of_three_samples_shifts_the_controller_input_by_three_samples() -> None:
    ys = np.random.default_rng(2).standard_normal((40, 5))
    plain = commands(p_controller(), ys)
    delayed = commands(p_controller(delays=(3,)), ys)
    np.testing.assert_array_equal(delayed[3:], plain[:-3])
    np.testing.assert_array_equal(delayed[:3], np.broadcast_to(plain[0], (3, 5)))


def test_a_rate_limit_bounds_every_change_of_the_input_exactly() -> None:
    rate, dt = 30.0, 0.01
    ys = np.concatenate([np.zeros((3, 2)), np.full((20, 2), [-2.0, 0.1])])
    u = commands(p_controller(rate_limits=(rate,)), ys)
    steps = np.diff(np.vstack([np.zeros((1, 2)), u]), axis=0)
    assert np.abs(steps).max() <= rate * dt + 1e-15   # to the rounding of u - u_previous
    # the 2 V push ramps at exactly rate * dt per sample; the 0.1 V one is not limited
    np.testing.assert_allclose(u[3:9, 0], 0.3 * np.arange(1, 7), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(u[3:, 1], -0.1)


# --- the noise ---------------------------------------------------------------------------------

def test_band_limited_noise_has_its_standard_deviation_and_falls_above_its_bandwidth() -> None:
    dt, fc, std = 0.01, 2.0, 0.3
    e = noise(std, fc, dt, 400_000, np.random.default_rng(3))
    assert abs(e.std() / std - 1) < 0.03
    f, psd = welch(e, fs=1 / dt, nperseg=4096)
    low = psd[(f > 0) & (f < fc / 4)].mean()
    assert psd[(f > 10 * fc) & (f < 15 * fc)].mean() < low / 50     # first order: ~1/100
    assert psd[(f > 0.9 * fc) & (f < 1.1 * fc)].mean() == pytest.approx(low / 2, rel=0.25)
    # stationary from the first sample: across realisations every sample has the std
    starts = np.array([noise(std, fc, dt, 3, np.random.default_rng(s)) for s in range(4000)])
    np.testing.assert_allclose(starts.std(axis=0), std, rtol=0.05)


def test_white_noise_is_flat_and_has_its_standard_deviation() -> None:
    e = noise(0.5, None, 0.01, 200_000, np.random.default_rng(4))
    assert abs(e.std() / 0.5 - 1) < 0.02
    f, psd = welch(e, fs=100, nperseg=1024)
    assert psd[(f > 1) & (f < 5)].mean() == pytest.approx(psd[(f > 40) & (f < 49)].mean(),
                                                          rel=0.15)


def test_the_noise_is_drawn_from_the_seed_per_scenario_and_signal(tmp_path: Path) -> None:
    spec = load(real_spec(tmp_path))
    a, b = build(spec).schedule.noise, build(spec).schedule.noise
    np.testing.assert_array_equal(a, b)
    theta = list(spec.controller.loops).index(
        next(l for l in spec.controller.loops if l.measure == "theta"))
    assert a.shape == (1001, 2, 2) and not a[:, :, 1 - theta].any()
    assert not np.array_equal(a[:, 0, theta], a[:, 1, theta])   # independent scenarios
    other = build(dataclasses.replace(spec, seed=spec.seed + 1)).schedule.noise
    assert not np.array_equal(other, a)


# --- common random numbers ----------------------------------------------------------------------

def test_every_candidate_sees_the_same_noise_whatever_its_batch(tmp_path: Path) -> None:
    problem = build(load(real_spec(tmp_path)))
    z = candidates(problem, 6)
    whole = problem.loss(z)
    assert np.isfinite(whole).all() and len(set(whole)) == 6
    alone = np.concatenate([problem.loss(z[i:i + 1]) for i in range(6)])
    np.testing.assert_array_equal(alone, whole)
    twice = problem.simulate(problem.candidate_values(np.vstack([z[2], z[0], z[2]])))
    np.testing.assert_array_equal(twice.x[0], twice.x[2])
    np.testing.assert_array_equal(twice.u[3], twice.u[5])    # second scenario, rows 0 and 2


@pytest.mark.parametrize("name", ["processes", pytest.param("dask", marks=pytest.mark.slow)])
def test_executors_give_the_serial_losses_with_noise(tmp_path: Path, name: str) -> None:
    if name == "dask":
        pytest.importorskip("distributed")
    spec = load(real_spec(tmp_path))
    problem = build(spec)
    z = candidates(problem, 7, seed=5)
    with open_executor(spec, ExecutorSpec(name, 2)) as executor:
        losses = executor.objective(problem)(z)
    np.testing.assert_array_equal(losses, problem.loss(z))


@pytest.mark.skipif(not compiler_available(), reason="needs a C compiler")
def test_numpy_and_compiled_agree_with_every_sensor_and_actuator_on(tmp_path: Path) -> None:
    spec = yaml.safe_load(real_spec(tmp_path).read_text())
    spec["scenarios"][1]["disturbances"] = {
        "fdp": [{"type": "pulse", "at": 1, "duration": 0.2, "value": 0.3},
                {"type": "noise", "std": 0.2, "bandwidth": 5}]}
    path = tmp_path / "all.yaml"
    path.write_text(yaml.safe_dump(spec))
    problem = build(load(path))
    values = problem.candidate_values(candidates(problem, 10, seed=6))
    numpy = dataclasses.replace(problem, backend_request="numpy").simulate(values)
    compiled = dataclasses.replace(problem, backend_request="compiled").simulate(values)
    np.testing.assert_array_equal(compiled.failed_at, numpy.failed_at)
    np.testing.assert_allclose(compiled.x, numpy.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(compiled.u, numpy.u, rtol=1e-12, atol=1e-12)
    rates = np.abs(np.diff(numpy.u, axis=1)).max()
    assert rates <= 600.0 * 0.01 + 1e-12 and rates == pytest.approx(6.0)   # the limit binds


def test_metrics_are_measured_on_the_noise_free_plant(tmp_path: Path) -> None:
    """The trace's states are the plant's response to the applied inputs (an independent
    integration of them), not the noisy measurement the controller saw."""
    problem = build(load(real_spec(tmp_path)))
    trace = problem.simulate(problem.candidate_values(candidates(problem, 1)))
    plant = problem.scenario_plant(0)
    zero = np.zeros((1, len(plant.disturbance_names)))
    for k in range(100):   # each interval from the trace's state under its held input
        u = trace.u[0, k][None]
        x = solve_ivp(lambda t, z: plant.dynamics(z[None], u, zero, NUMPY)[0], (0, 0.01),
                      trace.x[0, k], rtol=1e-12, atol=1e-14).y[:, -1]
        np.testing.assert_allclose(x, trace.x[0, k + 1], rtol=0, atol=1e-5)   # RK4's error
    assert trace.x[0, 0, 2] == 0.2 and problem.schedule.noise[0, 0].any()


# --- runs: records, resume, the shipped noisy config -------------------------------------------

def noise_records(run: Path) -> list[list[str]]:
    with (run / "noise.csv").open() as handle:
        return list(csv.reader(handle))


def test_the_shipped_noisy_config_tunes_to_meet_every_specification(tmp_path: Path) -> None:
    spec = tuner.load_spec(NOISY)
    assert spec.sensors["theta"].noise == 0.002 and spec.sensors["x"].quantum == 0.0005
    result = tuner.tune(spec, out=tmp_path / "run", check=False, baselines=False, report=False)
    assert result.evaluation.feasible
    rows = noise_records(tmp_path / "run")
    assert rows[0] == ["scenario", "signal", "kind", "t", "value"]
    assert {(r[0], r[1], r[2]) for r in rows[1:]} == {("recover", "theta", "measurement"),
                                                      ("step", "theta", "measurement")}
    drawn = build(spec).schedule.noise
    recorded = np.array([float(r[4]) for r in rows[1:] if r[0] == "step"])
    np.testing.assert_array_equal(recorded, drawn[:, 1, 1])


def test_random_disturbances_are_recorded_as_applied(tmp_path: Path) -> None:
    spec = yaml.safe_load(real_spec(tmp_path).read_text())
    spec["scenarios"][0]["disturbances"] = {"fdp": {"type": "noise", "std": 0.1}}
    path = tmp_path / "dist.yaml"
    path.write_text(yaml.safe_dump(spec))
    problem = build(load(path))
    applied = problem.schedule.disturbances[:, :, 0, 2]
    assert abs(applied.std() / 0.1 - 1) < 0.1 and not problem.schedule.disturbances[:, :, 1].any()
    out = tmp_path / "run"
    gains = ROOT / "configs" / "gains" / "balancing_robot_pid_tuned.yaml"
    assert main(["evaluate", str(path), "--gains", str(gains), "--out", str(out)]) in (0, 1)
    rows = [r for r in noise_records(out)[1:] if r[2] == "disturbance"]
    assert [r[:2] for r in rows[:1]] == [["recover", "fdp"]]
    np.testing.assert_array_equal([float(r[4]) for r in rows], applied.ravel())


def start_tune(spec: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tuner", "tune", str(spec), "--out", str(out),
                             "--skip-check", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_a_killed_noisy_tune_resumes_to_the_uninterrupted_gains(tmp_path: Path) -> None:
    spec = real_spec(tmp_path, optimiser={"name": "cmaes", "budget": 64,
                                          "options": {"popsize": 8}})
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main(["tune", str(spec), "--out", str(whole), "--skip-check", "--quiet"]) in (0, 1)
    proc = start_tune(spec, killed)
    deadline = time.time() + 120
    while True:
        try:
            if json.loads((killed / "checkpoint.json").read_text())["generations"] >= 3:
                break
        except (OSError, ValueError):
            pass
        assert time.time() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert not (killed / "gains.yaml").exists()
    assert main(["tune", "--resume", str(killed), "--quiet"]) in (0, 1)
    assert (killed / "gains.yaml").read_text().split("gains:")[1] == \
        (whole / "gains.yaml").read_text().split("gains:")[1]
    assert (killed / "noise.csv").read_text() == (whole / "noise.csv").read_text()
    best = [json.loads(line)["best_loss"]
            for line in (whole / "history.jsonl").read_text().splitlines()]
    assert [json.loads(line)["best_loss"]
            for line in (killed / "history.jsonl").read_text().splitlines()] == best


# --- bad input -------------------------------------------------------------------------------------

@pytest.mark.parametrize("section, value, message", [
    ("sensors", {"theta": {"delay": 0.015}},
     "sensors.theta.delay: expected a whole multiple of controller.dt (0.01 s)"),
    ("sensors", {"delta": {"noise": 0.1}},
     "sensors.delta: no loop measures this; measured: x, theta"),
    ("sensors", {"theta": {"noise": 0.1, "bandwidth": 80}},
     "sensors.theta.bandwidth: above the Nyquist frequency of controller.dt (50 Hz)"),
    ("sensors", {"theta": {"bandwidth": 5}},
     "sensors.theta.bandwidth: shapes the noise, which is 0"),
    ("sensors", {"theta": {"delay": 20}},
     "sensors.theta.delay: at most 1000 samples of controller.dt (10 s)"),
    ("actuators", {"V": {"rate_limit": 1}}, "actuators.V: unknown input; inputs: VL, VR"),
    ("disturbances", {"fdp": {"type": "noise", "std": 1, "bandwidth": 60}},
     "scenarios[0].disturbances.fdp.bandwidth: above the Nyquist frequency of simulation.dt "
     "(50 Hz)"),
])
def test_bad_sensors_give_one_line_naming_their_path(tmp_path: Path, capsys, section: str,
                                                      value: object, message: str) -> None:
    path = small_spec(tmp_path)
    spec = yaml.safe_load(path.read_text())
    if section == "disturbances":
        spec["scenarios"][0]["disturbances"] = value
    else:
        spec[section] = value
    path.write_text(yaml.safe_dump(spec))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {message}\n"


def test_a_reference_cannot_be_random(tmp_path: Path, capsys) -> None:
    path = small_spec(tmp_path)
    spec = yaml.safe_load(path.read_text())
    spec["scenarios"][1]["references"]["x"] = {"type": "noise", "std": 1}
    path.write_text(yaml.safe_dump(spec))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: scenarios[1].references.x") and err.count("\n") == 1
