"""Plants of the user's own: linear plants from the spec and plugin plants (--plugin).

Oracles: python-control and scipy.signal step responses of the same systems, the
exactly delayed step response for the Padé delay, and python-control's closed loop
(``control.feedback``) and ``step_info`` for the shipped PID on 1/(s+1)^3.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
import yaml
from scipy import signal

from tuner.plants.contract import check_plant
from tuner.plants.linear import LinearPlant, pade
from tuner import spec as spec_module
from tuner.cli import main
from tuner.maths.ops import NUMPY, casadi_ops
from tuner.problem.outcome import evaluate_outcome
from tuner.records.summary import write_outcome_traces
from tuner.plants.plugins import load_plugins
from tuner.problem.build import build
from tuner.spec import schema
from tuner.spec.plant import read_plant
from tuner.simulation.simulate import advance

pytestmark = pytest.mark.usefixtures("fresh_plugins")

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "linear_third_order_pid.yaml"
TUNED = ROOT / "configs" / "gains" / "linear_third_order_pid_tuned.yaml"
THIRD_ORDER = ([1.0], [1.0, 3.0, 3.0, 1.0])


def open_loop_step(plant: LinearPlant, t: np.ndarray) -> np.ndarray:
    """Outputs ``(N, p)`` of ``plant`` from rest under a unit step on every input (its
    exact step)."""
    x = np.zeros((1, len(plant.state_names)))
    u, d = np.ones((1, len(plant.input_names))), np.zeros((1, len(plant.input_names)))
    out = [plant.outputs(x, u, NUMPY)[0]]
    for h in np.diff(t):
        x = advance(plant, x, u, d, h, NUMPY)
        out.append(plant.outputs(x, u, NUMPY)[0])
    return np.array(out)


def linear_plant(section: dict) -> LinearPlant:
    """The plant a spec's ``plant:`` section describes (read the way the CLI reads it)."""
    return read_plant(schema.validate(schema.PlantModel, section, prefix="plant"))[1]


# --- linear plants --------------------------------------------------------------------

def test_transfer_function_step_matches_python_control() -> None:
    t = np.linspace(0.0, 12.0, 1201)
    numerator, denominator = [0.5, 2.0], [1.0, 3.0, 3.0, 1.0]
    plant = linear_plant({"id": "linear", "transfer_function": {
        "numerator": numerator, "denominator": denominator}, "input_limits": {"u": [-5, 5]}})
    expected = control.step_response(control.tf(numerator, denominator), t).outputs
    np.testing.assert_allclose(open_loop_step(plant, t)[:, 0], expected, atol=1e-8)


def test_state_space_with_feedthrough_matches_scipy_step() -> None:
    a = [[0.0, 1.0], [-4.0, -0.8]]
    b = [[0.0, 1.0], [1.0, 0.0]]
    c = [[1.0, 0.0], [0.5, 1.0]]
    d = [[0.0, 0.2], [0.0, 0.0]]
    plant = linear_plant({"id": "linear", "state_space": {
        "A": a, "B": b, "C": c, "D": d, "states": ["p", "v"], "inputs": ["f", "g"],
        "outputs": ["pos", "mix"]}, "input_limits": {"f": [-1, 1]}})
    assert plant.state_names == ("p", "v") and plant.output_names == ("pos", "mix")
    assert plant.disturbance_names == ("d_f", "d_g")
    t = np.linspace(0.0, 8.0, 801)
    expected = signal.lsim((a, b, c, d), np.ones((t.size, 2)), t)[1]
    np.testing.assert_allclose(open_loop_step(plant, t), expected, atol=1e-7)


def test_transfer_function_and_its_state_space_agree() -> None:
    tf_plant = LinearPlant.from_transfer_function(*THIRD_ORDER)
    a, b, c, d = signal.tf2ss(*THIRD_ORDER)
    ss_plant = linear_plant({"id": "linear", "state_space": {
        "A": a.tolist(), "B": b.tolist(), "C": c.tolist(), "D": d.tolist()}})
    t = np.linspace(0.0, 10.0, 501)
    np.testing.assert_allclose(open_loop_step(ss_plant, t), open_loop_step(tf_plant, t),
                               atol=1e-12)


def test_linear_plant_keeps_the_contract_and_runs_on_casadi() -> None:
    import casadi as ca

    plant = LinearPlant.from_transfer_function([1.0, 2.0], THIRD_ORDER[1], input_delay=0.4,
                                               pade_order=3)
    check_plant(plant)
    rng = np.random.default_rng(0)
    x, u, d = rng.normal(size=(4, 6)), rng.normal(size=(4, 1)), rng.normal(size=(4, 1))
    ops = casadi_ops()
    xs, us, ds = ca.SX.sym("x", 6), ca.SX.sym("u", 1), ca.SX.sym("d", 1)
    f = ca.Function("f", [xs, us, ds], [plant.dynamics(xs, us, ds, ops),
                                        plant.outputs(xs, us, ops)])
    for row in range(4):
        rate, y = f(x[row], u[row], d[row])
        np.testing.assert_allclose(np.array(rate).ravel(),
                                   plant.dynamics(x, u, d, NUMPY)[row], rtol=1e-14)
        np.testing.assert_allclose(np.array(y).ravel(), plant.outputs(x, u, NUMPY)[row],
                                   rtol=1e-14)


def test_pade_polynomials_match_python_control() -> None:
    for order in range(1, 7):
        numerator, denominator = pade(order)
        num, den = control.pade(1.0, order)
        np.testing.assert_allclose(numerator, np.array(num) / den[0], rtol=1e-12)
        np.testing.assert_allclose(denominator, np.array(den) / den[0], rtol=1e-12)
        w = np.linspace(0.01, 20.0, 400)
        gain = np.abs(np.polyval(numerator, 1j * w) / np.polyval(denominator, 1j * w))
        np.testing.assert_allclose(gain, 1.0, rtol=1e-10)  # all-pass


@pytest.mark.parametrize("order, documented", [(1, 1.7e-2), (2, 3.0e-3), (3, 7.6e-4),
                                               (4, 3.1e-4), (6, 8.7e-5)])
def test_delayed_step_is_the_shifted_step_to_the_documented_accuracy(
        order: int, documented: float) -> None:
    """1/(s+1)^3 with a 1 s input delay: the step response of G shifted by 1 s."""
    delay = 1.0
    plant = LinearPlant.from_transfer_function(*THIRD_ORDER, input_delay=delay,
                                               pade_order=order)
    t = np.linspace(0.0, 12.0, 2401)
    undelayed = control.step_response(control.tf(*THIRD_ORDER), t).outputs
    exact = np.interp(t - delay, t, undelayed, left=0.0)
    error = np.abs(open_loop_step(plant, t)[:, 0] - exact).max()
    assert documented / 1.3 < error < documented * 1.05


def test_delay_may_differ_per_row() -> None:
    plant = LinearPlant.from_transfer_function(*THIRD_ORDER, input_delay=0.5, pade_order=2)
    rng = np.random.default_rng(1)
    x, u, d = rng.normal(size=(2, 5)), rng.normal(size=(2, 1)), np.zeros((2, 1))
    rows = dataclasses.replace(plant, input_delay=np.array([0.5, 2.0]))
    alone = dataclasses.replace(plant, input_delay=2.0)
    np.testing.assert_allclose(rows.dynamics(x, u, d, NUMPY),
                               [plant.dynamics(x, u, d, NUMPY)[0],
                                alone.dynamics(x, u, d, NUMPY)[1]], rtol=1e-15)


# --- the shipped example against python-control ----------------------------------------

def _shipped_outcome(dt: float):
    text = CONFIG.read_text().replace("dt: 0.01", f"dt: {dt}")
    problem = build(spec_module.load_text(text, source=CONFIG))
    gains = yaml.safe_load(TUNED.read_text())["gains"]
    return gains, evaluate_outcome(problem, {**problem.values, **gains}, "tuned")


def _continuous_loop(gains: dict[str, float], derivative_filter: float):
    """Reference -> y and load disturbance -> y of the same PID (derivative on y) and G."""
    s = control.tf("s")
    plant = control.tf(*THIRD_ORDER)
    pi = gains["pid.kp"] + gains["pid.ki"] / s
    derivative = gains["pid.kd"] * s / (derivative_filter * s + 1)
    load = control.feedback(plant, pi + derivative)
    return control.minreal(load * pi, verbose=False), load


def test_tuned_pid_matches_python_controls_closed_loop() -> None:
    """Tuner's sampled loop (10 ms, ZOH) against the continuous loop: the difference is
    first order in the sample time (it halves at 5 ms)."""
    spec = yaml.safe_load(CONFIG.read_text())
    tf = spec["controller"]["loops"][0]["derivative_filter"]
    errors = []
    for dt in (0.01, 0.005):
        gains, outcome = _shipped_outcome(dt)
        reference, load = _continuous_loop(gains, tf)
        t = outcome.trace.t
        step = control.step_response(reference, t[t <= 15.0]).outputs
        pushed = control.forced_response(load, t[t <= 20.0], 0.5 * (t[t <= 20.0] >= 1.0)).outputs
        errors.append((np.abs(outcome.trace.outputs[0, :step.size, 0] - step).max(),
                       np.abs(outcome.trace.outputs[1, :pushed.size, 0] - pushed).max()))
    (step_coarse, load_coarse), (step_fine, load_fine) = errors
    assert step_coarse < 6e-3 and load_coarse < 5e-4
    assert step_fine < step_coarse / 1.8 and load_fine < load_coarse / 1.8


def test_tuned_pid_meets_its_spec_with_python_controls_step_info() -> None:
    gains, outcome = _shipped_outcome(0.01)
    assert outcome.feasible
    info = control.step_info(_continuous_loop(gains, 0.05)[0], T=np.linspace(0, 15, 15001),
                             SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9))
    metrics = outcome.assessment.metrics
    dt = 0.01
    assert metrics[("step", "y", "rise_time")][0] == pytest.approx(info["RiseTime"], abs=2 * dt)
    assert metrics[("step", "y", "settling_time")][0] == pytest.approx(info["SettlingTime"],
                                                                       abs=3 * dt)
    assert metrics[("step", "y", "overshoot")][0] == pytest.approx(info["Overshoot"], abs=0.25)
    spec = yaml.safe_load(CONFIG.read_text())["scenarios"][0]["specs"]["y"]
    assert info["Overshoot"] <= spec["overshoot"] and info["RiseTime"] <= spec["rise_time"]
    assert info["SettlingTime"] <= spec["settling_time"]


def _lp_min_time(limit: float, band: float, intervals: int = 100) -> float:
    """Shortest horizon in which 1/(s+1)^3 comes to rest with y inside 1 +- band, inputs
    piecewise constant on ``intervals`` and within +-limit: a linear program on the exact
    zero-order-hold discretisation (scipy), bisected to 5 ms."""
    from scipy.optimize import linprog

    a, b, c, d = signal.tf2ss(*THIRD_ORDER)
    rest = -np.linalg.solve(a, b)  # the equilibrium state per unit of resting input (y = u)

    def reachable(horizon: float) -> bool:
        ad, bd, *_ = signal.cont2discrete((a, b, c, d), horizon / intervals)
        reach = np.hstack([np.linalg.matrix_power(ad, intervals - 1 - k) @ bd
                           for k in range(intervals)])
        result = linprog(np.zeros(intervals + 1), A_eq=np.hstack([reach, -rest]),
                         b_eq=np.zeros(3), bounds=[(-limit, limit)] * intervals
                         + [(1 - band, 1 + band)], method="highs")
        return result.status == 0

    low, high = 0.0, 7.0
    while high - low > 0.005:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if reachable(middle) else (middle, high)
    return high


def test_the_check_bounds_a_linear_plants_output() -> None:
    """The feasibility check asks for y in its band (an output, not a state): its minimum
    time to rest matches a linear program's, and an unreachable output is infeasible."""
    from tuner.analysis import feasibility
    from tuner.commands.verdict import recovery_problem

    problem = build(spec_module.load(CONFIG))
    step = recovery_problem(problem, 0)
    assert step.targets == {"y": (1.0, 0.02)}
    assert feasibility.min_time(step) == pytest.approx(_lp_min_time(5.0, 0.02), abs=0.05)
    weak = step.replace(input_low=np.array([-0.5]), input_high=np.array([0.5]))
    assert not feasibility.solve(weak).feasible  # resting at y = 1 needs u = 1


# --- plants from the user's own plugin ---------------------------------------------------

PENDULUM = '''
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np


@dataclass(frozen=True)
class Pendulum:
    """A damped pendulum driven by a torque: m l^2 theta'' = -m g l sin(theta) - c theta' + tau."""

    m: float = 1.0
    l: float = 0.5
    c: float = 0.2
    g: float = 9.81

    state_names: ClassVar[tuple[str, ...]] = ("theta", "omega")
    input_names: ClassVar[tuple[str, ...]] = ("tau",)
    disturbance_names: ClassVar[tuple[str, ...]] = ("push",)
    state_limits: ClassVar[dict] = {"theta": (-3.0, 3.0)}

    def dynamics(self, x: Any, u: Any, d: Any, ops: Any) -> Any:
        theta, omega = ops.unpack(x)
        (tau,), (push,) = ops.unpack(u), ops.unpack(d)
        inertia = self.m * self.l**2
        accel = (tau + push - self.m * self.g * self.l * ops.sin(theta) - self.c * omega) / inertia
        return ops.pack([omega, accel])

    def failed(self, x: np.ndarray) -> np.ndarray:
        theta = x[..., 0]
        return ~np.all(np.isfinite(x), axis=-1) | (np.abs(theta) >= 3.0)
'''


def plugin_file(folder: Path, name: str, source: str = PENDULUM,
                declares: str = "{'pendulum': Pendulum}") -> Path:
    """A ``--plugin`` file ``name.py`` holding ``source`` and its ``TUNER_PLANTS``."""
    path = folder / f"{name}.py"
    path.write_text(f"{source}\n\nTUNER_PLANTS = {declares}\n")
    return path


def user_spec(folder: Path, plant_id: str = "pendulum", **plant: object) -> Path:
    """A spec tuning a PID on the plugin plant ``plant_id``."""
    spec = {
        "name": "user_pendulum", "seed": 2,
        "plant": {"id": plant_id, "input_limits": {"tau": [-20, 20]}, **plant},
        "simulation": {"dt": 0.01},
        "controller": {"dt": 0.01, "loops": [{
            "name": "angle", "measure": "theta", "kp": {"bounds": [5, 60]},
            "ki": {"bounds": [0, 40]}, "kd": {"bounds": [0.5, 6]},
            "derivative_filter": 0.02}], "mixing": {"tau": {"angle": 1}}},
        "scenarios": [{"name": "step", "duration": 4,
                       "references": {"theta": {"type": "step", "at": 0, "value": 0.5}},
                       "params": {"m": 1.2},
                       "specs": {"theta": {"overshoot": 20, "settling_time": 3.5}}}],
        "objective": {"cost": [{"metric": "itae", "signal": "theta"}]},
        "optimiser": {"name": "cmaes", "budget": 96, "options": {"popsize": 16}},
    }
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


@pytest.mark.slow
def test_a_plugin_plant_tunes_and_checks_through_the_cli(tmp_path: Path) -> None:
    plugin = plugin_file(tmp_path, "userplants")
    spec = user_spec(tmp_path, params={"c": 0.3})
    result = subprocess.run([sys.executable, "-m", "tuner", "tune", str(spec), "--out",
                             str(tmp_path / "run"), "--plugin", str(plugin), "--verbose"],
                            capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "feasibility: 1/1 scenarios can be met" in result.stdout
    assert "step: feasible: the spec's start point meets" in result.stdout  # with --verbose
    check = subprocess.run([sys.executable, "-m", "tuner", "check", str(spec), "--plugin",
                            str(plugin)], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert check.returncode == 0, check.stdout + check.stderr
    assert "minimum time to rest inside the targets: " in check.stdout  # CasADi side
    assert "not determined" not in check.stdout
    summary = yaml.safe_load((tmp_path / "run" / "spec.yaml").read_text())
    assert summary["plant"]["id"] == "pendulum"
    assert summary["plant"]["params"] == {"c": 0.3}
    trace = (tmp_path / "run" / "traces" / "tuned_step.csv").read_text().splitlines()
    assert trace[0] == "t,theta,omega,tau,theta_ref"
    linearised = subprocess.run([sys.executable, "-m", "tuner", "linearise", str(tmp_path / "run"),
                                 "--plugin", str(plugin)], capture_output=True, text=True,
                                cwd=ROOT, timeout=300)
    assert linearised.returncode == 0, linearised.stderr


GOOD_CLASS = PENDULUM.split("@dataclass(frozen=True)")[1]
BROKEN = {
    "missing attribute": (
        GOOD_CLASS.replace('    disturbance_names: ClassVar[tuple[str, ...]] = ("push",)\n', ""),
        "has no attribute disturbance_names"),
    "wrong dynamics shape": (
        GOOD_CLASS.replace("return ops.pack([omega, accel])", "return ops.pack([accel])"),
        "dynamics returned shape (3, 1) on a batch of 3 zero states; expected an array of "
        "shape (3, 2)"),
    "non-finite derivative": (
        GOOD_CLASS.replace("/ inertia", "/ (inertia * 0.0 * ops.cos(theta))"),
        "dynamics returned non-finite values at the zero state"),
    "numpy indexing inside dynamics": (
        GOOD_CLASS.replace("theta, omega = ops.unpack(x)", "theta, omega = x[..., 0], x[..., 1]"),
        "dynamics fails on CasADi symbols (write it with ops.*, not numpy): "
        "NotImplementedError"),
    **{f"numpy {name} on symbols": (
        GOOD_CLASS.replace("ops.sin(theta)", call),
        f"dynamics calls numpy ({name}) on CasADi symbols; write ops.{name}")
       for name, call in [("tanh", "np.tanh(theta)"), ("sin", "np.sin(theta)"),
                          ("exp", "np.exp(theta)"), ("clip", "np.clip(theta, -1, 1)")]},
    "math.sin on a batch": (
        GOOD_CLASS.replace("ops.sin(theta)", "math.sin(theta)"),
        "dynamics calls math.sin on a NumPy batch, which takes one number; write ops.sin"),
    "math.sin on symbols only": (
        GOOD_CLASS.replace("ops.sin(theta)", "(ops.sin(theta) if ops.name == 'numpy' "
                                             "else math.sin(theta))"),
        "dynamics calls math.sin on CasADi symbols, which takes one number; write ops.sin"),
    "failed not a bool array": (
        GOOD_CLASS.replace("return ~np.all(np.isfinite(x), axis=-1) | (np.abs(theta) >= 3.0)",
                           "return np.abs(theta)"),
        "failed returned float64 array of shape (3,); expected a bool array"),
    "repeated names": (
        GOOD_CLASS.replace('("push",)', '("tau",)'),
        "names must be unique across states, inputs, disturbances and outputs; repeated: tau"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_plugin_plant_breaking_the_contract_exits_2_naming_what_is_wrong(
        tmp_path: Path, capsys: pytest.CaptureFixture, case: str) -> None:
    body, expected = BROKEN[case]
    header = "import math\n" + PENDULUM.split("@dataclass(frozen=True)")[0]
    plant_id = case.replace(" ", "-").replace("(", "").replace(")", "")
    plugin = plugin_file(tmp_path, "broken", header + "@dataclass(frozen=True)" + body,
                         f"{{{plant_id!r}: Pendulum}}")
    path_before = list(sys.path)
    status = main(["validate", str(user_spec(tmp_path, plant_id)), "--plugin", str(plugin)])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert err.startswith(f"error: plant.id: {plant_id}: ") and expected in err, err
    assert len(err.splitlines()) == 1
    assert sys.path == path_before


@pytest.mark.parametrize("declares, expected", [
    ("{'pendulum': type('Pendulum', (), {})}", "TUNER_PLANTS['pendulum']: Pendulum is not a "
                                               "dataclass"),
    ("{'pendulum': dataclass}", "TUNER_PLANTS['pendulum']: expected a plant class, got function"),
    ("{}", "declares no plants: expected a module-level TUNER_PLANTS mapping"),
    ("[Pendulum]", "declares no plants"),
    ("{'../x': Pendulum}", "TUNER_PLANTS: expected ids of at most 64 letters, digits and "
                           "'_.-', got '../x'"),
    ("{'linear': Pendulum}", "TUNER_PLANTS['linear']: a shipped plant has this id"),
])
def test_a_bad_plugin_declaration_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture,
                                          declares: str, expected: str) -> None:
    plugin = plugin_file(tmp_path, "declaring", declares=declares)
    status = main(["validate", str(user_spec(tmp_path)), "--plugin", str(plugin)])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"error: --plugin {plugin}: {expected}"), err


@pytest.mark.parametrize("target, expected", [
    ("no_such_module_here", "no module named 'no_such_module_here'"),
    ("missing_file.py", "no such .py file"),
    ("not a module", "expected a .py file or a module name (package.module)"),
])
def test_a_plugin_that_is_not_there_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture,
                                            target: str, expected: str) -> None:
    status = main(["validate", str(user_spec(tmp_path)), "--plugin", target])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err == f"error: --plugin {target}: {expected}", err


def test_an_import_error_in_a_plugin_exits_2(tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "raising_pendulum.py").write_text("import numpy\nraise RuntimeError('boom')\n")
    plugin = tmp_path / "raising_pendulum.py"
    status = main(["validate", str(user_spec(tmp_path)), "--plugin", str(plugin)])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert err == f"error: --plugin {plugin}: importing raised RuntimeError: boom"


def test_user_parameters_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    plugin = plugin_file(tmp_path, "param_pendulum")
    status = main(["validate", str(user_spec(tmp_path, params={"mass": 2.0})),
                   "--plugin", str(plugin)])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert err.startswith("error: plant.params.mass: unknown parameter of pendulum; "
                          "known: m, l, c, g")


# --- linear plants: bad input -----------------------------------------------------------

@pytest.mark.parametrize("plant, expected", [
    ({"id": "linear", "transfer_function": {"numerator": [1, 0, 0, 0, 0],
                                            "denominator": [1, 3, 3, 1]}},
     "plant.transfer_function: numerator: the transfer function must be proper"),
    ({"id": "linear", "state_space": {"A": [[0, 1], [0, 0]], "B": [[0], [1], [2]],
                                      "C": [1, 0]}},
     "plant.state_space: B: expected 2 x 1 (rows x inputs), got 3 x 1"),
    ({"id": "linear", "state_space": {"A": [[-1]], "B": [[1]], "C": [[1]], "states": ["u"]}},
     "plant.state_space: names must be unique across states, inputs, outputs and "
     "disturbances; repeated: u"),
    ({"id": "linear", "transfer_function": {"numerator": [1], "denominator": [1, 1]},
      "pade_order": 2}, "plant.pade_order: only a plant with an input_delay has a Padé order"),
    ({"id": "linear", "transfer_function": {"numerator": [1], "denominator": [1, 1]},
      "state_space": {"A": [[-1]], "B": [[1]], "C": [[1]]}},
     "plant: a linear plant needs one of 'state_space', 'transfer_function' or 'zpk', not 2"),
    ({"id": "linear", "module": "x:Y", "transfer_function": {"numerator": [1],
                                                             "denominator": [1, 1]}},
     "plant.module: unknown key"),
])
def test_bad_linear_plants_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture,
                                  plant: dict, expected: str) -> None:
    document = yaml.safe_load(CONFIG.read_text())
    document["plant"] = plant
    document.pop("baseline")
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(document))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {expected}") and len(err.splitlines()) == 1, err


def test_a_step_too_long_for_rk4_is_stepped_exactly() -> None:
    """A 10 ms delay of order 3 has poles near -464 1/s, beyond RK4's reach at 10 ms
    (|h lambda| = 4.6 > 2.8): the exact step decays as scipy's ZOH discretisation does."""
    plant = LinearPlant.from_transfer_function(*THIRD_ORDER, input_delay=0.01, pade_order=3)
    f, g, _, c, d = plant._matrices
    assert np.abs(0.01 * np.linalg.eigvals(f)).max() > 4.0
    ad, bd, *_ = signal.cont2discrete((f, g, c, d), 0.01, "zoh")
    x, u, d0 = np.ones((1, 6)), np.ones((1, 1)), np.zeros((1, 1))
    z, want = x, x[0]
    for _ in range(300):
        z = advance(plant, z, u, d0, 0.01, NUMPY)
        want = ad @ want + bd[:, 0]
    np.testing.assert_allclose(z[0], want, rtol=1e-12, atol=1e-14)
    assert np.abs(np.linalg.eigvals(ad)).max() < 1.0


def test_a_scenario_may_override_the_delay_but_not_make_one(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture) -> None:
    document = yaml.safe_load(CONFIG.read_text())
    document.pop("baseline")
    document["scenarios"][1]["params"] = {"input_delay": 0.2}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(document))
    assert main(["validate", str(path)]) == 2
    assert ("scenarios[1].params: cannot make the plant: input_delay: a delay needs "
            "pade_order >= 1") in capsys.readouterr().err
    document["plant"].update(input_delay=0.1, pade_order=3)  # a whole-sample delay is a buffer
    path.write_text(yaml.safe_dump(document))
    problem = build(spec_module.load(path))
    assert problem.plant.pade_order == 3
    np.testing.assert_allclose(problem._plant_rows(np.array([0, 1])).input_delay, [0.1, 0.2])


def test_the_documented_example_plugin_tunes_its_tank(tmp_path: Path) -> None:
    """docs/plugins.md's example file, given as --plugin, validates a spec on its plant."""
    doc = (ROOT / "docs" / "plugins.md").read_text()
    plugin = tmp_path / "tank.py"
    plugin.write_text(doc.split("```python\n")[1].split("```")[0])
    spec = yaml.safe_load(user_spec(tmp_path, "tank").read_text())
    spec["plant"]["input_limits"] = {"q": [0, 1]}
    spec["controller"]["loops"][0]["measure"] = "h"
    spec["controller"]["mixing"] = {"q": {"angle": 1}}
    spec["scenarios"][0].update(params={"area": 2.0}, references={
        "h": {"type": "step", "at": 0, "value": 1.0}}, specs={"h": {"overshoot": 10}})
    spec["objective"]["cost"] = [{"metric": "itae", "signal": "h"}]
    path = tmp_path / "tank.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["validate", str(path), "--plugin", str(plugin)]) == 0


def test_a_user_plant_with_outputs_is_measured_by_them(tmp_path: Path) -> None:
    """A pendulum whose loop measures the bob's horizontal position l sin(theta)."""
    with_outputs = PENDULUM + '''

@dataclass(frozen=True)
class PendulumBob(Pendulum):
    output_names: ClassVar[tuple[str, ...]] = ("bob",)

    def outputs(self, x: Any, u: Any, ops: Any) -> Any:
        theta, _ = ops.unpack(x)
        return ops.pack([self.l * ops.sin(theta)])
'''
    load_plugins([str(plugin_file(tmp_path, "bob_pendulum", with_outputs,
                                  "{'pendulum-bob': PendulumBob}"))])
    spec = yaml.safe_load(user_spec(tmp_path, "pendulum-bob").read_text())
    spec["controller"]["loops"][0].update(measure="bob", kp=40.0, ki=20.0, kd=4.0)
    spec["scenarios"][0].update(references={"bob": {"type": "step", "at": 0, "value": 0.2}},
                                specs={"bob": {"overshoot": 20}})
    spec["objective"]["cost"] = [{"metric": "itae", "signal": "bob"}]
    path = tmp_path / "bob.yaml"
    path.write_text(yaml.safe_dump(spec))
    problem = build(spec_module.load(path))
    outcome = evaluate_outcome(problem, problem.values, "fixed")
    theta, bob = outcome.trace.x[0, :, 0], outcome.trace.outputs[0, :, 0]
    np.testing.assert_allclose(bob, 0.5 * np.sin(theta), rtol=1e-14)
    assert abs(bob[-1] - 0.2) < 0.01  # the loop closed on the output, not on theta
    paths = write_outcome_traces(outcome, tmp_path, "fixed")
    assert paths[0].read_text().splitlines()[0] == "t,theta,omega,tau,bob,bob_ref"


@pytest.mark.slow
def test_shipped_linear_config_tunes_to_its_shipped_gains(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "tuner", "tune", str(CONFIG), "--out",
                             str(tmp_path), "--quiet"], capture_output=True, text=True,
                            cwd=ROOT, timeout=900)
    assert result.returncode == 0, result.stdout + result.stderr  # meets its spec
    tuned = yaml.safe_load((tmp_path / "gains.yaml").read_text())["gains"]
    # bit for bit within one numerical environment; another NumPy/BLAS/libm build moves
    # the last digits of the same search (1e-15 relative, measured)
    assert tuned == pytest.approx(yaml.safe_load(TUNED.read_text())["gains"], rel=1e-9)
