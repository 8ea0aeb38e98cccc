"""Frequency-domain margins, peaks, crossover and bandwidth of the sampled loops, against
python-control on the same discrete loop and against a first-order plant worked by hand."""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.optimize
import yaml

import tuner

from tuner import spec as spec_module
from tuner.analysis import frequency
from tuner.analysis.stability import UNSTABLE_TOLERANCE
from tuner.errors import SpecError
from tuner.analysis.linear import (closed_loop_system, frequency_grid, linearise,
                                   loop_transfers, operating_state, pid_transfer,
                                   sampled_plant)
from tuner.problem.build import build
from tuner.spec import read_gains_file

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_third_order_pid.yaml"
CASES = {
    "linear": (LINEAR, {"pid.kp": 2.0, "pid.ki": 0.8, "pid.kd": 1.5}),
    "robot": (ROOT / "configs" / "balancing_robot_pid.yaml",
              ROOT / "configs" / "gains" / "balancing_robot_pid_tuned.yaml"),
    "pendulum": (ROOT / "configs" / "double_pendulum_pdpid.yaml",
                 ROOT / "configs" / "gains" / "double_pendulum_pdpid_tuned.yaml"),
}


def _case(name: str):
    config, gains = CASES[name]
    problem = build(spec_module.load(config))
    values = dict(problem.values)
    if isinstance(gains, Path):
        values.update(read_gains_file(gains, tuple(values)))
    else:
        values.update(gains)
    return problem, values


def _quantities(problem, values) -> dict[str, np.ndarray]:
    responses = frequency.LoopResponses.of(problem, values, frequency.plants_of(problem),
                                           np.zeros(1, dtype=int))
    return {k: v[0] for k, v in frequency.loop_quantities(responses).items()}


def _response(system, omega: np.ndarray) -> np.ndarray:
    return np.asarray(control.ss(system)(np.exp(1j * omega * system.dt))).reshape(-1)


def _dense_peak(system, dt: float) -> float:
    """``max |system|`` over ``frequency_grid``'s range: its largest point, then scipy's
    bounded search between the neighbours."""
    grid = frequency_grid(dt)
    i = int(np.argmax(np.abs(_response(system, grid))))
    low, high = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    found = scipy.optimize.minimize_scalar(
        lambda w: -abs(_response(system, np.array([w]))[0]), bounds=(low, high),
        method="bounded", options={"xatol": 1e-10 * high})
    return max(-found.fun, *np.abs(_response(system, np.array([low, high]))))


def _bandwidth(system, dt: float) -> float:
    """python-control's definition (``bandwidth``: the first 3 dB drop below the zero-frequency
    gain), on the response at ``z = exp(j w dt)``; the zero-frequency gain is taken just off
    ``z = 1``, since a mode there that ``system`` neither excites nor shows (an uncontrolled
    heading) leaves ``dcgain`` NaN."""
    level = abs(_response(system, np.array([frequency.DC / dt]))[0]) * 10 ** (-3 / 20)
    grid = frequency_grid(dt)
    below = np.flatnonzero(np.abs(_response(system, grid)) < level)
    if not below.size:
        return math.inf
    i = below[0]
    if i == 0:
        return float(grid[0])
    return scipy.optimize.brentq(lambda w: abs(_response(system, np.array([w]))[0]) - level,
                                 grid[i - 1], grid[i], xtol=1e-14, rtol=1e-14)


@pytest.mark.parametrize("name", sorted(CASES))
def test_agrees_with_python_control(name):
    problem, values = _case(name)
    lin = linearise(problem, operating_state(problem))
    dt = problem.controller.dt
    ours = _quantities(problem, values)
    closed = closed_loop_system(problem, values, lin)
    assert np.abs(closed.poles()).max() < 1 + UNSTABLE_TOLERANCE
    forward = sampled_plant(problem, values, lin)
    reference = control.append(*[control.ss(control.tf(*loop.reference_transfer(values), dt))
                                 for loop in problem.controller.loops])
    controllers = control.append(*[pid_transfer(loop, values)
                                   for loop in problem.controller.loops])
    from_reference = control.feedback(forward, controllers, sign=-1) * reference
    for j, (c, g) in enumerate(loop_transfers(problem, values, lin)):
        transfer = control.ss(c) * g
        gm, pm, _, _, wgc, _ = control.stability_margins(frequency_data_of(transfer))
        np.testing.assert_allclose(ours["gain_margin"][j], abs(20 * np.log10(gm)), rtol=1e-6)
        np.testing.assert_allclose(ours["phase_margin"][j], pm, rtol=1e-6)
        np.testing.assert_allclose(ours["crossover"][j], wgc, rtol=1e-6)
        s = control.feedback(control.ss([], [], [], 1.0, dt), transfer, sign=-1)
        t = control.feedback(transfer, 1, sign=-1)
        np.testing.assert_allclose(ours["sensitivity_peak"][j], _dense_peak(s, dt), rtol=1e-6)
        np.testing.assert_allclose(ours["complementary_peak"][j], _dense_peak(t, dt),
                                   rtol=1e-6)
        np.testing.assert_allclose(ours["disk_margin"][j],
                                   1 / _dense_peak(s - 0.5, dt), rtol=1e-6)
        dc = abs(_response(from_reference[j, j], np.array([frequency.DC / dt]))[0])
        if dc < frequency.DC_FLOOR:     # the loop does not follow a constant reference
            assert np.isnan(ours["bandwidth"][j])
        else:
            np.testing.assert_allclose(ours["bandwidth"][j],
                                       _bandwidth(from_reference[j, j], dt), rtol=1e-6)


def frequency_data_of(transfer):
    from tuner.analysis.linear import frequency_data

    return frequency_data(transfer)


def test_unstable_loop_is_undefined():
    problem, values = _case("linear")
    values["pid.kp"] = 20.0   # beyond the ultimate gain 8
    ours = _quantities(problem, values)
    assert all(np.isnan(v).all() for v in ours.values())


def test_radii_are_python_controls_poles():
    for name in CASES:
        problem, values = _case(name)
        lin = linearise(problem, operating_state(problem))
        responses = frequency.LoopResponses.of(problem, values, frequency.plants_of(problem),
                                               np.zeros(1, dtype=int))
        poles = closed_loop_system(problem, values, lin).poles()
        np.testing.assert_allclose(responses.radii()[0], np.abs(poles).max(), rtol=1e-9)


def test_first_order_plant_with_a_p_controller():
    """``G(s) = a / (s + a)`` sampled with a zero-order hold is ``b / (z - p)``, ``p =
    exp(-a dt)``, ``b = 1 - p``; with ``C = kp`` every quantity has a closed form."""
    a, kp, dt = 2.0, 3.0, 0.05
    text = LINEAR.read_text().replace("denominator: [1, 3, 3, 1]", f"denominator: [1, {a}]") \
        .replace("numerator: [1]", f"numerator: [{a}]").replace("controller:\n  dt: 0.01",
                                                                f"controller:\n  dt: {dt}") \
        .replace("simulation:\n  dt: 0.01", f"simulation:\n  dt: {dt}")
    problem = build(spec_module.load_text(text, LINEAR))
    values = {**problem.values, "pid.kp": kp, "pid.ki": 0.0, "pid.kd": 0.0}
    ours = _quantities(problem, values)
    p = math.exp(-a * dt)
    b = 1 - p
    q = p - kp * b
    theta = math.acos((1 + p * p - (kp * b) ** 2) / (2 * p))   # |L| = 1
    expected_pm = 180 - math.degrees(np.angle(np.exp(1j * theta) - p))
    level = 10 ** (-3 / 10)
    bandwidth = math.acos((1 + q * q - (1 - q) ** 2 / level) / (2 * q)) / dt
    ends = np.cos(frequency_grid(dt)[[0, -1]] * dt)

    def peak(zero: float, pole: float) -> float:   # max |z - zero| / |z - pole| on the grid
        return float(np.sqrt((1 + zero ** 2 - 2 * zero * ends)
                             / (1 + pole ** 2 - 2 * pole * ends)).max())

    np.testing.assert_allclose(ours["phase_margin"][0], expected_pm, rtol=1e-9)
    np.testing.assert_allclose(ours["crossover"][0], theta / dt, rtol=1e-9)
    assert ours["gain_margin"][0] == np.inf   # the grid stops short of z = -1
    np.testing.assert_allclose(ours["bandwidth"][0], bandwidth, rtol=1e-7)
    np.testing.assert_allclose(ours["sensitivity_peak"][0], peak(p, q), rtol=1e-9)
    nearest = np.sqrt(1 + q * q - 2 * q * ends).min()           # T = kp b / (z - q)
    np.testing.assert_allclose(ours["complementary_peak"][0], kp * b / nearest, rtol=1e-9)
    np.testing.assert_allclose(ours["disk_margin"][0], 1 / (0.5 * peak(p + kp * b, q)),
                               rtol=1e-9)


# --- the spec's frequency section -----------------------------------------------------------

MARGINS = ROOT / "configs" / "linear_third_order_margins.yaml"
ROBOT = ROOT / "configs" / "balancing_robot_pid.yaml"


def _with_frequency(section: str, config: Path = LINEAR):
    text = config.read_text().replace("objective:\n", section + "objective:\n", 1)
    return spec_module.load_text(text, config)


@pytest.mark.parametrize("section, path, message", [
    ("frequency:\n  nope: {phase_margin: {min: 45}}\n", "frequency.nope", "unknown loop"),
    ("frequency:\n  pid: {phase_margin: {min: 50, max: 40}}\n",
     "frequency.pid.phase_margin.min", "above max"),
    ("frequency:\n  pid: {sensitivity_peak: {max: -1.6}}\n",
     "frequency.pid.sensitivity_peak.max", "expected a positive number"),
    ("frequency:\n  pid: {phase_margin: {}}\n", "frequency.pid.phase_margin",
     "expected min, max or both"),
    ("frequency:\n  pid: {}\n", "frequency.pid", "at least one bound"),
    ("frequency:\n  pid: {margin: {min: 1}}\n", "frequency.pid.margin",
     "did you mean 'gain_margin'"),
    ("frequency:\n  pid: {crossover: {min: 1, low: 2}}\n", "frequency.pid.crossover.low",
     "unknown key"),
    ("sensors: {y: {delay: 0.02}}\nfrequency:\n  pid: {phase_margin: {min: 45}}\n",
     "frequency.pid", "delay"),
])
def test_bad_frequency_sections_name_their_path(section, path, message):
    with pytest.raises(SpecError) as caught:
        _with_frequency(section)
    line = str(caught.value)
    assert line.startswith(f"{path}: ") and message in line and "\n" not in line, line


def test_a_fuzzy_loop_refuses_frequency_bounds():
    config = ROOT / "configs" / "balancing_robot_flc.yaml"
    with pytest.raises(SpecError) as caught:
        _with_frequency("frequency:\n  position: {phase_margin: {min: 30}}\n", config)
    assert str(caught.value).startswith("frequency.position: needs every loop a PID")


def test_bad_section_exits_2_with_one_line(tmp_path, capsys):
    from tuner.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text(LINEAR.read_text().replace(
        "objective:\n", "frequency:\n  pid: {gain_margin: {min: -6}}\n" "objective:\n", 1)
        .replace("gains/", str(ROOT / "configs" / "gains") + "/"))
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: frequency.pid.gain_margin.min: "), err


# --- the loss, the evaluation and the robust objective ------------------------------------

def _term(problem):
    from tuner.problem.problem import FrequencyConstraints

    return next(t for t in problem.objective.screens if isinstance(t, FrequencyConstraints))


def test_the_loss_counts_each_side_as_a_constraint():
    problem = build(spec_module.load(MARGINS))
    term = _term(problem)
    assert [(b.quantity, side, limit) for b, side, limit in term.sides()] == [
        ("gain_margin", "min", 6.0), ("phase_margin", "min", 45.0),
        ("sensitivity_peak", "max", 1.6)]
    base = {**problem.values, "pid.ki": 0.8}
    gains = {"meets": {"pid.kp": 2.0, "pid.kd": 1.5},       # Ms 1.31, PM 70, GM 26 dB
             "ms": {"pid.kp": 4.9257, "pid.kd": 3.5731, "pid.ki": 0.9493},
             "unstable": {"pid.kp": 20.0, "pid.kd": 0.0}}
    batch = {n: np.array([{**base, **g}[n] for g in gains.values()]) for n in base}
    values = term.values(problem, batch)
    single = _quantities(problem, {**base, **gains["ms"]})
    np.testing.assert_array_equal(values[1], [single["gain_margin"][0],
                                              single["phase_margin"][0],
                                              single["sensitivity_peak"][0]])
    assert np.isnan(values[2]).all()
    violation = term.violation(values, margin=0.0)
    assert violation[0] == 0.0
    np.testing.assert_allclose(violation[1], (single["sensitivity_peak"][0] - 1.6) / 1.6)
    assert violation[2] == 3 * 10.0          # undefined: every side at the cap
    # the search's margin tightens min sides up and max sides down
    tight = term.violation(np.array([[6.1, 46.0, 1.58]]), margin=0.03)
    np.testing.assert_allclose(tight, [(6.18 - 6.1) / 6 + (46.35 - 46) / 45
                                       + (1.58 - 1.552) / 1.6])
    losses = np.array([5.0, 5.0, 2e7])
    from tuner.problem.problem import INFEASIBLE

    out = term(problem, batch, losses)
    assert out[0] == 5.0
    np.testing.assert_allclose(out[1], INFEASIBLE + 1e6 * term.violation(values[1:2],
                                                                           problem.margin)[0])
    assert out[2] == 2e7 + 1e6 * 30.0


def test_the_evaluation_has_a_row_per_side():
    from tuner.problem.outcome import evaluate_outcome

    problem = build(spec_module.load(MARGINS))
    values = {**problem.values, "pid.kp": 4.9257, "pid.ki": 0.9493, "pid.kd": 3.5731}
    evaluation = evaluate_outcome(problem, values, "tuned").evaluation()
    rows = [c for c in evaluation.constraints if c.scenario == "frequency"]
    assert [(c.signal, c.metric, c.passed) for c in rows] == [
        ("pid", "gain_margin.min", True), ("pid", "phase_margin.min", True),
        ("pid", "sensitivity_peak.max", False)]
    single = _quantities(problem, values)
    assert rows[1].margin == pytest.approx(single["phase_margin"][0] - 45)
    assert rows[2].margin == pytest.approx(1.6 - single["sensitivity_peak"][0])
    assert not evaluation.feasible


def test_robust_takes_the_worst_over_the_variants():
    import dataclasses

    config = ROOT / "configs" / "balancing_robot_pid_robust.yaml"
    problem = build(_with_frequency("frequency:\n  tilt: {phase_margin: {min: 10}, "
                                    "sensitivity_peak: {max: 5}}\n", config))
    term = _term(problem)
    assert term.robust
    values = dict(problem.values)
    values.update(read_gains_file(CASES["robot"][1], tuple(values)))
    per_plant = term.on_plants(problem, values)
    masses = problem.variants["Mp"]
    assert per_plant.shape == (masses.size, 1, 2)
    for i, mass in enumerate(masses):
        alone = frequency.plants_of(problem, [dataclasses.replace(problem.plant, Mp=mass)])
        q = frequency.loop_quantities(frequency.LoopResponses.of(
            problem, values, alone, np.zeros(1, dtype=int)))
        np.testing.assert_allclose(per_plant[i, 0], [q["phase_margin"][0, 1],
                                                     q["sensitivity_peak"][0, 1]], rtol=1e-12)
    assert np.ptp(per_plant[:, 0, 0]) > 0.1     # the mass moves the margin
    worst = term.values(problem, values)[0]
    np.testing.assert_allclose(worst, [per_plant[:, 0, 0].min(), per_plant[:, 0, 1].max()])


# --- the gradient optimisers' smooth form ---------------------------------------------------

@pytest.mark.parametrize("name", ["linear", "robot"])
def test_the_nlp_holds_the_disks_that_imply_the_bounds(name):
    """The NLP's constraints on its grid equal the NumPy responses there: ``1/Ms^2 -
    |1 + L|^2``, ``|L|^2 - Mt^2 |1 + L|^2`` and the disk of the gain and phase margins,
    ``alpha^2 |1 - L|^2 / 4 - |1 + L|^2`` with ``alpha = 2 (G - 1) / (G + 1)`` and ``2
    tan(phi / 2)``, each over ``1 + |L|^2``; on the robot ``L`` is the tilt loop's with
    the position loop closed."""
    import casadi as ca

    from tuner.optimisers.gradient import FREQUENCY_POINTS, frequency_constraints

    config, loop_name, index = (LINEAR, "pid", 0) if name == "linear" else (ROBOT, "tilt", 1)
    section = (f"frequency:\n  {loop_name}: {{gain_margin: {{min: 6}}, phase_margin: {{min: 45}}, "
               "sensitivity_peak: {max: 1.6}, complementary_peak: {max: 1.3}}\n")
    problem = build(_with_frequency(section, config))
    _, values = _case(name)
    found = frequency_constraints(problem, values)
    g = np.array([float(ca.evalf(expr)) for expr, _ in found])
    labels = [label for _, label in found]
    grid = frequency_grid(problem.controller.dt, FREQUENCY_POINTS)
    responses = frequency.LoopResponses.of(problem, values, problem.frequency_plant,
                                           np.zeros(1, dtype=int))
    loop = responses.responses(grid[None, :], grid)["L"][0, :, index]
    near, far = np.abs(1 + loop) ** 2, np.abs(1 - loop) ** 2
    margin = problem.margin
    gain = 10 ** (6 * (1 + margin) / 20)
    expected = {
        "gain_margin.min": (2 * (gain - 1) / (gain + 1)) ** 2 * far / 4 - near,
        "phase_margin.min": (2 * np.tan(np.radians(45 * (1 + margin)) / 2)) ** 2 * far / 4
        - near,
        "sensitivity_peak.max": 1 / (1.6 * (1 - margin)) ** 2 - near,
        "complementary_peak.max": np.abs(loop) ** 2 - (1.3 * (1 - margin)) ** 2 * near}
    for quantity, want in expected.items():
        got = [g[i] for i, label in enumerate(labels)
               if label.startswith(f"frequency.{loop_name}.{quantity}@")]
        np.testing.assert_allclose(got, want / (1 + np.abs(loop) ** 2), rtol=1e-9,
                                   atol=1e-12)


def test_the_nlp_refuses_a_bound_without_a_smooth_form():
    from tuner.optimisers.gradient import check_smooth

    problem = build(_with_frequency("frequency:\n  pid: {crossover: {min: 1}}\n"))
    with pytest.raises(SpecError, match=r"^frequency\.pid\.crossover\.min: has no smooth"):
        check_smooth(problem)


# --- the shipped config -------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("optimiser", ["cmaes", "hybrid"])
def test_the_margins_config_tunes_and_meets_every_bound(optimiser, tmp_path):
    """CMA-ES (the spec's, 1000 simulations) and the hybrid meet every constraint of
    configs/linear_third_order_margins.yaml; python-control confirms the margins."""
    import dataclasses

    import tuner
    from tuner.analysis.linear import loop_margins

    spec = tuner.load_spec(MARGINS)
    if optimiser != "cmaes":
        spec = dataclasses.replace(spec, optimiser=dataclasses.replace(spec.optimiser,
                                                                       name=optimiser,
                                                                       options={}))
    result = tuner.tune(spec, out=tmp_path / "run", check=False, baselines=False,
                        report=False, quiet=True)
    assert result.evaluation.feasible
    assert sum(c.scenario == "frequency" for c in result.evaluation.constraints) == 3
    problem = build(spec)
    values = {**problem.values, **result.gains}
    (found,) = loop_margins(problem, values, linearise(problem, operating_state(problem)))
    assert found.phase_margin >= 45 and 20 * np.log10(found.gain_margin) >= 6
    lin = linearise(problem, operating_state(problem))
    ((c, g),) = loop_transfers(problem, values, lin)
    s = control.feedback(control.ss([], [], [], 1.0, problem.controller.dt), control.ss(c) * g,
                         sign=-1)
    assert _dense_peak(s, problem.controller.dt) <= 1.6


def test_tuner_robust_reports_the_worst_values_over_the_samples(tmp_path):
    import dataclasses

    from tuner.commands.robust import controllers_of, run_robust

    config = ROOT / "configs" / "balancing_robot_pid_robust.yaml"
    spec_file = tmp_path / "robust.yaml"
    spec_file.write_text(config.read_text().replace(
        "objective:\n", "frequency:\n  tilt: {phase_margin: {min: 14}, "
        "sensitivity_peak: {max: 4.2}}\nobjective:\n", 1).replace(
        "gains/", str(ROOT / "configs" / "gains") + "/"))
    spec, problem, controllers, _ = controllers_of(spec_file, CASES["robot"][1])
    results, out = run_robust(spec, problem, controllers[-1:], 6, tmp_path / "out")
    (result,) = results
    rows = result.frequency_rows()
    assert [row[:2] for row in rows] == [("frequency.tilt.phase_margin.min", "≥ 14"),
                                        ("frequency.tilt.sensitivity_peak.max", "≤ 4.2")]
    from tuner.model.uncertainty import EVALUATION

    drawn = spec.uncertainty.sample(6, spec.seed, EVALUATION)
    values = controllers[-1][1]
    each = []
    for mass in drawn["Mp"]:
        alone = frequency.plants_of(problem, [dataclasses.replace(problem.plant, Mp=mass)])
        q = frequency.loop_quantities(frequency.LoopResponses.of(
            problem, values, alone, np.zeros(1, dtype=int)))
        each.append((q["phase_margin"][0, 1], q["sensitivity_peak"][0, 1]))
    each = np.array(each)
    assert rows[0][3] == pytest.approx(each[:, 0].min(), rel=1e-12)
    assert rows[1][3] == pytest.approx(each[:, 1].max(), rel=1e-12)
    assert rows[0][2] == pytest.approx(np.mean(each[:, 0] >= 14))
    assert rows[1][2] == pytest.approx(np.mean(each[:, 1] <= 4.2))
    met = np.all([each[:, 0] >= 14, each[:, 1] <= 4.2], axis=0)
    np.testing.assert_array_equal(result.feasible, result.assessment.feasible & met)
    assert "frequency.tilt.phase_margin.min" in (out / "robust.md").read_text()


def test_the_spec_keys_are_the_computed_quantities():
    from tuner.spec import schema

    assert list(schema.FrequencyLoopModel.model_fields) == list(frequency.QUANTITIES)


def test_the_report_lists_each_side_with_its_value(tmp_path):
    import tuner

    result = tuner.tune(MARGINS, budget=24, seed=1, out=tmp_path / "run", check=False,
                        baselines=False, quiet=True)
    text = (tmp_path / "run" / "report.md").read_text()
    rows = {c.metric: c for c in result.evaluation.constraints if c.scenario == "frequency"}
    for metric, sign in (("gain_margin.min", "≥ 6"), ("phase_margin.min", "≥ 45"),
                         ("sensitivity_peak.max", "≤ 1.6")):
        line = next(l for l in text.splitlines() if f"frequency.pid.{metric} " in l)
        assert sign in line
        value = rows[metric].value
        assert ("undefined" in line) if np.isnan(value) else (f"{value:.4g}" in line)


def test_peak_frequencies_are_where_python_control_finds_the_peaks():
    """The frequencies of |S|, |T| and |S - 1/2|'s largest values on the grid: the robot's
    tuned loops, against python-control's response of the same loops on that grid."""
    problem, values = _case("robot")
    responses = frequency.LoopResponses.of(problem, values, frequency.plants_of(problem),
                                           np.zeros(1, dtype=int))
    found = frequency.peak_frequencies(responses, points=2000)[0]
    lin = linearise(problem, operating_state(problem))
    grid = frequency_grid(problem.controller.dt, 2000)
    for j, (c, g) in enumerate(loop_transfers(problem, values, lin)):
        loop = _response(control.ss(c) * g, grid)
        s = 1 / (1 + loop)
        for k, curve in enumerate((s, loop * s, s - 0.5)):
            assert found[j, k] == grid[np.argmax(np.abs(curve))]


@pytest.mark.slow
def test_the_nlp_refines_its_grid_where_an_exact_bound_is_missed(monkeypatch, tmp_path):
    """On a grid of 6 frequencies IPOPT ends with Ms above a tight bound (the peak falls
    between the points); with the peaks of its end point added to the grid it meets it."""
    from tuner.optimisers import gradient

    document = yaml.safe_load((ROOT / "configs" / "linear_third_order_margins.yaml").read_text())
    document["frequency"]["pid"]["sensitivity_peak"] = {"max": 1.3}
    document.pop("baseline")
    (tmp_path / "tight.yaml").write_text(yaml.safe_dump(document))
    spec = spec_module.load(tmp_path / "tight.yaml")
    monkeypatch.setattr(gradient, "FREQUENCY_POINTS", 6)

    def ms(refinements: int, run: str) -> tuple[float, str]:
        monkeypatch.setattr(gradient, "REFINEMENTS", refinements)
        result = tuner.tune(spec, budget=3000, seed=1, optimiser="ipopt", out=tmp_path / run,
                            check=False, baselines=False, report=False)
        (found,) = [c for c in result.evaluation.constraints
                    if c.metric == "sensitivity_peak.max"]
        return found.value, result.message

    coarse, _ = ms(0, "coarse")
    refined, message = ms(2, "refined")
    assert coarse > 1.3
    assert refined <= 1.3 and "frequency grid refined" in message
