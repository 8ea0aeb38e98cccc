"""The compiled simulation reproduces the NumPy one: states, inputs and failure times."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import operator
import platform
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from tuner.simulation import compiled
from tuner import spec as spec_module
from tuner.cli import main
from tuner.simulation.compiled import compile_loop, compiler_available
from tuner.controllers.fuzzy import inference as fuzzy
from tuner.objectives.smooth import Smoothing
from tuner.optimisers.gradient import Polisher
from tuner.maths.ops import NUMPY
from tuner.problem.build import build
from tuner.simulation.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "balancing_robot_pid.yaml"
DPP_CONFIG = ROOT / "configs" / "double_pendulum_pdpid.yaml"
DPP_GAINS = ROOT / "configs" / "gains" / "double_pendulum_pdpid_tuned.yaml"
SMOOTH_FLC = ROOT / "configs" / "balancing_robot_flc_smooth.yaml"
NAMES = ("position.kp", "position.ki", "position.kd", "tilt.kp", "tilt.ki", "tilt.kd",
         "mix.VL.position", "mix.VL.tilt", "mix.VR.position", "mix.VR.tilt")
PAPER = spec_module.read_gains_file(ROOT / "configs" / "gains" / "nasir2011_paper.yaml", NAMES)
TUNED = spec_module.read_gains_file(ROOT / "configs" / "gains" / "balancing_robot_pid_tuned.yaml",
                                    NAMES)

pytestmark = pytest.mark.skipif(not compiler_available(), reason="no C compiler")


def build_spec(config: Path, duration: float | None = None):
    """The Problem of ``config``, its scenarios ``duration`` long (s) if given."""
    document = yaml.safe_load(config.read_text())
    if duration is not None:
        for scenario in document["scenarios"]:
            scenario["duration"] = duration
    return build(spec_module.load_text(yaml.safe_dump(document, sort_keys=False), config))


def _batch(problem, rows_of: list[dict[str, float]]) -> tuple:
    """Rows scenario-major like Problem.simulate, for the given candidates."""
    k, s = len(rows_of), problem.n_scenarios
    rows = np.repeat(np.arange(s), k)
    params = {n: np.tile([{**problem.values, **c}[n] for c in rows_of], s)
              for n in problem.values}
    x0 = np.array([[sc.x0.get(n, 0.0) for n in problem.plant.state_names]
                   for sc in problem.scenarios])[rows]
    return params, x0, dataclasses.replace(problem.schedule, rows=rows), rows


@pytest.mark.parametrize("candidates", [[TUNED, PAPER, {}], [TUNED, PAPER, {}, PAPER, TUNED]],
                         ids=["6 rows, one per call", "10 rows, a block of 8 and one of 2"])
def test_compiled_matches_numpy_including_rows_that_fall(candidates: list) -> None:
    problem = build(spec_module.load(CONFIG))
    params, x0, schedule, rows = _batch(problem, candidates)
    plant = problem._plant_rows(rows)
    expected = simulate(plant, problem.controller, params, x0, problem.measured, schedule)
    got = compile_loop(problem).simulate(plant, problem.controller, params, x0,
                                         problem.measured, schedule)
    # the paper's gains fall in both scenarios
    assert np.isfinite(expected.failed_at).sum() == 2 * candidates.count(PAPER)
    np.testing.assert_array_equal(got.failed_at, expected.failed_at)
    np.testing.assert_allclose(got.x, expected.x, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(got.u, expected.u, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(got.r, expected.r)


def _c_library_exp(x: np.ndarray) -> np.ndarray:
    """The C library's ``exp`` elementwise, as the generated C calls it."""
    return np.frompyfunc(math.exp, 1, 1)(x).astype(float)


def _left_to_right_total(a: np.ndarray) -> np.ndarray:
    """``(R, n)`` summed over its items one after the other, as CasADi's ``mtimes`` does."""
    return functools.reduce(operator.add, [a[:, i:i + 1] for i in range(a.shape[1])])


def test_compiled_matches_numpy_on_smooth_fuzzy_loops_rounded_alike(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Every formula of the Gaussian Sugeno loops is the same on both backends.

    Only two roundings differ by themselves: NumPy's own ``exp`` (AVX-512: one ulp
    from the C library's on about 5 % of arguments) and its BLAS sums over the 25
    rules (another order than CasADi's left-to-right ``mtimes``). With the NumPy run
    rounded as the C code rounds, all 18 rows agree, the one that falls and the
    chattering ones (at the 20 V limits most of the time) included, which otherwise
    amplify those 1e-16 differences to several tenths within the 10 s.
    """
    # without the position clamp the batch holds a row that falls and rows that chatter
    clamp = "      output_limits: [-3, 3]\n"
    assert clamp in SMOOTH_FLC.read_text()
    problem = build(spec_module.load_text(SMOOTH_FLC.read_text().replace(clamp, ""),
                                          SMOOTH_FLC))
    z = problem.space.start() + 0.1 * np.random.default_rng(0).standard_normal(
        (9, problem.space.dim))
    values = problem.candidate_values(np.clip(z, 0.0, 1.0))
    candidates = [{n: float(v[k]) for n, v in values.items()} for k in range(9)]
    params, x0, schedule, rows = _batch(problem, candidates)
    plant = problem._plant_rows(rows)
    got = compile_loop(problem).simulate(plant, problem.controller, params, x0,
                                         problem.measured, schedule)
    rounded_alike = dataclasses.replace(NUMPY, exp=_c_library_exp)
    monkeypatch.setattr(fuzzy, "_total", _left_to_right_total)
    expected = simulate(plant, problem.controller, params, x0, problem.measured, schedule,
                        rounded_alike)
    assert np.isfinite(expected.failed_at).sum() == 1
    np.testing.assert_array_equal(got.failed_at, expected.failed_at)
    np.testing.assert_allclose(got.x, expected.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.u, expected.u, rtol=1e-12, atol=1e-12)
    # the batch holds rows that amplify round-off: one ulp of a gain moves them visibly
    nudged = dict(params, **{"tilt.ge": np.nextafter(params["tilt.ge"], np.inf)})
    moved = simulate(plant, problem.controller, nudged, x0, problem.measured, schedule,
                     rounded_alike)
    assert np.abs(moved.x - expected.x).max() > 1e-3


def test_plant_parameters_vary_per_row_and_threads_do_not_change_results() -> None:
    problem = build(spec_module.load(CONFIG))
    params, x0, schedule, rows = _batch(problem, [TUNED] * 4)
    masses = np.tile([0.9, 1.13, 1.3, 1.5], problem.n_scenarios)
    plant = dataclasses.replace(problem.plant, Mp=masses)
    expected = simulate(plant, problem.controller, params, x0, problem.measured, schedule)
    one, two = (compile_loop(problem, threads=t).simulate(
        plant, problem.controller, params, x0, problem.measured, schedule) for t in (1, 2))
    np.testing.assert_array_equal(one.x, two.x)
    np.testing.assert_allclose(one.x, expected.x, rtol=1e-13, atol=1e-13)
    assert len({round(float(v), 6) for v in one.x[:4, -1, 0]}) == 4  # the masses matter


def test_an_end_stop_given_per_row_fails_the_row_on_both_backends() -> None:
    # the payload's end stop Q_max is a state limit that is also a parameter: with it at
    # 0.3 m the lift (0.2 -> 0.35 m) hits it, at the nominal 0.4 m it does not
    problem = build(spec_module.load(DPP_CONFIG))
    gains = spec_module.read_gains_file(DPP_GAINS, tuple(problem.values))
    params, x0, schedule, rows = _batch(problem, [gains, gains])
    q_max = np.tile([0.4, 0.3], problem.n_scenarios)
    plant = dataclasses.replace(problem._plant_rows(rows), Q_max=q_max)
    expected = simulate(plant, problem.controller, params, x0, problem.measured, schedule)
    got = compile_loop(problem).simulate(plant, problem.controller, params, x0,
                                         problem.measured, schedule)
    lift = [sc.name for sc in problem.scenarios].index("lift")
    fell = np.isfinite(expected.failed_at)
    assert fell[2 * lift + 1] and not fell[2 * lift] and not fell[0::2].any()
    np.testing.assert_array_equal(got.failed_at, expected.failed_at)
    np.testing.assert_allclose(got.x, expected.x, rtol=1e-12, atol=1e-12)


def _spec_with(tmp_path: Path, config: Path, backend: str) -> Path:
    document = yaml.safe_load(config.read_text())
    document["simulation"]["backend"] = backend
    for key in ("baseline", "compare"):
        document.pop(key, None)
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def test_backend_choice_and_its_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    fuzzy = _spec_with(tmp_path, ROOT / "configs" / "balancing_robot_flc.yaml", "compiled")
    assert main(["validate", str(fuzzy)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: simulation.backend: 'compiled' needs every loop on the CasADi "
                   "backend; fuzzy loops with tuned rule consequents, bisector or "
                   "mean-of-maximum are not"]
    problem = build(spec_module.load(_spec_with(tmp_path, CONFIG, "numpy")))
    assert problem.simulator is simulate
    problem = build(spec_module.load(_spec_with(tmp_path, CONFIG, "auto")))
    assert problem.simulator is not simulate
    bad = _spec_with(tmp_path, CONFIG, "fortran")
    assert main(["validate", str(bad)]) == 2
    assert "simulation.backend: unknown value 'fortran'" in capsys.readouterr().err


# a compiler that refuses OpenMP, as Apple's clang does, and otherwise is the system's
NO_OPENMP = """#!/bin/sh
echo "$*" >> "$0.log"
for a in "$@"; do
  if [ "$a" = -fopenmp ]; then echo "clang: error: unsupported option '-fopenmp'" >&2; exit 1; fi
done
exec {cc} "$@"
"""
# a compiler that refuses everything but --version, with an error line of 85 characters
ERROR_LINE = "cc1: error: this compiler builds nothing at all, whatever it is given to build today"
BROKEN = f"""#!/bin/sh
if [ "$1" = --version ]; then echo "broken cc 1.0"; exit 0; fi
echo "cc1: note: the next line is the error" >&2
echo "{ERROR_LINE}" >&2
exit 1
"""
BROKEN_ERROR = ERROR_LINE[:77] + "..."  # cut at 80 characters


def _fake_compiler(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, script: str) -> Path:
    """``$CC`` names ``script``; the cache is a fresh folder; no warning was given yet."""
    path = tmp_path / "fake-cc"
    path.write_text(script.format(cc=shutil.which("cc")))
    path.chmod(0o755)
    monkeypatch.setenv("CC", str(path))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(compiled, "_warned", set())
    return path


def _cached(tmp_path: Path) -> list[str]:
    return sorted(p.name for p in (tmp_path / "cache" / "tuner").iterdir())


def test_generated_code_lies_beside_its_library_under_a_key_of_cpu_compiler_and_flags(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    problem = build_spec(CONFIG)
    loop = compile_loop(problem)
    names = _cached(tmp_path)
    assert [n.rsplit(".", 1)[1] for n in names] == ["c", "so"] * 2  # LANES 1 and 8, paired
    assert len({n.rsplit(".", 1)[0] for n in names}) == 2
    for name in names[::2]:
        text = (tmp_path / "cache" / "tuner" / name).read_text()
        assert "static void sample_lanes(" in text and "void rollout(int rows" in text
    assert loop.threads == compiled.default_threads()

    source = "double one(void) { return 1.0; }\n"
    keys = set()
    for cpu, version_line in [("CPU A", "cc 1"), ("CPU B", "cc 1"), ("CPU A", "cc 2")]:
        monkeypatch.setattr(compiled, "cpu_model", lambda cpu=cpu: cpu)
        monkeypatch.setattr(compiled, "compiler_version", lambda _, v=version_line: v)
        for optimisation in ("-O1", "-O3"):
            monkeypatch.setenv("XDG_CACHE_HOME",
                               str(tmp_path / f"{cpu} {version_line} {optimisation}"))
            library = compiled.build(source, "one", optimisation)
            assert library.source.read_text() == source
            assert library.source.with_suffix(".so") == library.path
            keys.add(library.path.name)
    assert len(keys) == 6  # another CPU, compiler or flags never shares a library


def test_the_cpu_model_is_cpuinfos_model_name() -> None:
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
                 if line.startswith("model name")]
        assert compiled.cpu_model() == (names[0] if names else platform.processor())
    else:
        assert compiled.cpu_model() == platform.processor()
    version = subprocess.run(["cc", "--version"], capture_output=True, text=True).stdout
    assert compiled.compiler_version("cc") == version.splitlines()[0].strip()


def test_a_compiler_without_openmp_gets_a_serial_build_with_the_same_results(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    fake = _fake_compiler(tmp_path, monkeypatch, NO_OPENMP)
    problem = build_spec(CONFIG)
    params, x0, schedule, rows = _batch(problem, [TUNED, PAPER, {}, PAPER, TUNED])
    plant = problem._plant_rows(rows)
    expected = simulate(plant, problem.controller, params, x0, problem.measured, schedule)
    loop = compile_loop(problem, threads=2)
    assert loop.threads == 1
    got = loop.simulate(plant, problem.controller, params, x0, problem.measured, schedule)
    np.testing.assert_array_equal(got.failed_at, expected.failed_at)
    np.testing.assert_allclose(got.x, expected.x, rtol=1e-13, atol=1e-13)
    builds = [line.split() for line in fake.with_name("fake-cc.log").read_text().splitlines()
              if "--version" not in line]
    assert [("-fopenmp" in b) for b in builds] == [True, False] * 2  # LANES 1, then 8
    assert capsys.readouterr().err == ""


def test_a_refused_build_falls_back_to_numpy_with_one_warning_unless_compiled_is_asked(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    _fake_compiler(tmp_path, monkeypatch, BROKEN)
    gains = ROOT / "configs" / "gains" / "balancing_robot_pid_tuned.yaml"
    auto = _spec_with(tmp_path, CONFIG, "auto")
    assert main(["evaluate", str(auto), "--gains", str(gains), "--out", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().err.splitlines() == [
        f"warning: compiled backend unavailable ({BROKEN_ERROR}); simulating on numpy"]
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["backend"] == "numpy"
    assert main(["evaluate", str(auto), "--gains", str(gains), "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""  # once per process
    # the code the compiler refused can be read
    assert any(n.startswith("loop_") and n.endswith(".c") for n in _cached(tmp_path))

    explicit = _spec_with(tmp_path, CONFIG, "compiled")
    assert main(["evaluate", str(explicit), "--gains", str(gains),
                 "--out", str(tmp_path / "c")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: simulation.backend: the C compiler failed: {BROKEN_ERROR}"]


def _polish(jit: bool) -> tuple[np.ndarray, int, str]:
    problem = build_spec(CONFIG, duration=1.0)
    polisher = Polisher(problem, Smoothing(), jit=jit, max_iter=3)
    return polisher.solve(problem.space.encode({n: TUNED[n] for n in problem.space.names}),
                          10_000)


@pytest.mark.slow
def test_the_nlp_compiles_through_the_same_build_and_falls_back_alike(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    interpreted = _polish(jit=False)
    jitted = _polish(jit=True)
    np.testing.assert_allclose(jitted[0], interpreted[0], rtol=1e-12, atol=1e-12)
    assert jitted[1:] == interpreted[1:]
    names = _cached(tmp_path)
    assert [n.rsplit(".", 1)[1] for n in names if n.startswith("nlp_")] == ["c", "so"]
    _fake_compiler(tmp_path, monkeypatch, BROKEN)
    refused = _polish(jit=True)
    np.testing.assert_array_equal(refused[0], interpreted[0])
    assert capsys.readouterr().err.splitlines() == [
        f"warning: compiled backend unavailable ({BROKEN_ERROR}); "
        "ipopt evaluates the NLP uncompiled"]


# --- plants with outputs, plugin plants, constant fields -------------------------------

LINEAR = ROOT / "configs" / "linear_third_order_pid.yaml"
LINEAR_GAINS = ROOT / "configs" / "gains" / "linear_third_order_pid_tuned.yaml"

#: A plugin plant with outputs (one with feedthrough), a state limit, a per-row float, a
#: float in constant_fields that NumPy builds a matrix from, and a structural int.
SERVO = '''
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tuner.plants.contract import outside_limits


@dataclass(frozen=True)
class Servo:
    """A mass on a spring with a friction series: m p'' = f + load - k p - c p' - sum v^(2i+1)/i."""

    mass: float = 1.0       # kg
    stiffness: float = 4.0  # N/m, builds a NumPy matrix
    terms: int = 3          # friction series terms
    feedthrough: float = 0.05  # m/N, of the measured position

    state_names: ClassVar[tuple[str, ...]] = ("p", "v")
    input_names: ClassVar[tuple[str, ...]] = ("f",)
    disturbance_names: ClassVar[tuple[str, ...]] = ("load",)
    output_names: ClassVar[tuple[str, ...]] = ("pos", "speed")
    state_limits: ClassVar[dict] = {"p": (-1.5, 1.5)}
    constant_fields: ClassVar[tuple[str, ...]] = ("stiffness",)

    def dynamics(self, x: Any, u: Any, d: Any, ops: Any) -> Any:
        p, v = ops.unpack(x)
        (f,), (load,) = ops.unpack(u), ops.unpack(d)
        stiffness = np.asarray(self.stiffness, dtype=float)  # (K,) per row on NumPy
        matrix = np.stack([-stiffness, np.full_like(stiffness, -0.4)], axis=-1)[..., None, :]
        (spring,) = ops.unpack(ops.matvec(matrix, x))
        friction = sum(v ** (2 * i + 1) / (i + 1) for i in range(self.terms))
        return ops.pack([v, (f + load + spring - 0.1 * friction) / self.mass])

    def outputs(self, x: Any, u: Any, ops: Any) -> Any:
        p, v = ops.unpack(x)
        (f,) = ops.unpack(u)
        return ops.pack([p + self.feedthrough * f, v])

    failed = outside_limits


TUNER_PLANTS = {"servo": Servo}
'''


def servo_problem(tmp_path: Path, source: str = SERVO):
    """A PD position loop on the Servo plugin ``source`` (a step to 1.2 m and a load step),
    compiled."""
    from tuner.plants.plugins import load_plugins

    plugin = tmp_path / "servo_plugin.py"
    plugin.write_text(source)
    load_plugins([str(plugin)])
    spec = {
        "name": "servo", "plant": {"id": "servo", "input_limits": {"f": [-30, 30]}},
        "simulation": {"dt": 0.005, "backend": "compiled"},
        "controller": {"dt": 0.01, "loops": [{"name": "pos", "measure": "pos",
                                              "kp": {"bounds": [1, 80]},
                                              "kd": {"bounds": [0, 10]},
                                              "derivative_filter": 0.02}],
                       "mixing": {"f": {"pos": 1}}},
        "scenarios": [
            {"name": "step", "duration": 3,
             "references": {"pos": {"type": "step", "at": 0, "value": 1.2}},
             "specs": {"pos": {"overshoot": 20}}},
            {"name": "load", "duration": 3, "params": {"mass": 1.4},
             "disturbances": {"load": {"type": "step", "at": 0.5, "value": -5.0}},
             "specs": {"pos": {"scale": 1.0, "peak_error": 0.5}}}],
        "objective": {"cost": [{"metric": "itae", "signal": "pos"}]},
    }
    path = tmp_path / "servo.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return build(spec_module.load(path))


def _both_backends(problem, candidates, plant=None):
    params, x0, schedule, rows = _batch(problem, candidates)
    plant = problem._plant_rows(rows) if plant is None else plant(problem._plant_rows(rows))
    expected = simulate(plant, problem.controller, params, x0, problem.measured, schedule)
    got = problem.simulator(plant, problem.controller, params, x0, problem.measured, schedule)
    return expected, got


def test_compiled_matches_numpy_on_the_linear_plants_outputs() -> None:
    problem = build(spec_module.load(LINEAR))
    assert problem.backend == "compiled"
    tuned = spec_module.read_gains_file(LINEAR_GAINS, tuple(problem.values))
    rng = np.random.default_rng(3)
    candidates = [{n: v * (1 + 0.4 * rng.standard_normal()) for n, v in tuned.items()}
                  for _ in range(9)]  # a block of 8 rows and one of 1, per scenario
    expected, got = _both_backends(problem, candidates)
    assert got.y is not None and got.y.shape == expected.y.shape == (18, 2001, 1)
    np.testing.assert_array_equal(got.failed_at, expected.failed_at)
    for name in ("x", "u", "y"):
        np.testing.assert_allclose(getattr(got, name), getattr(expected, name),
                                   rtol=1e-12, atol=1e-12)


def test_a_plugin_plant_with_outputs_compiles_and_freezes_its_outputs_as_numpy_does(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    problem = servo_problem(tmp_path)
    assert problem.backend == "compiled"
    loop = problem.simulator.__self__
    assert loop.plant_fields == ("mass", "feedthrough")
    assert loop.constants == {"stiffness": 4.0, "terms": 3}
    candidates = [{"pos.kp": kp, "pos.kd": kd}
                  for kp, kd in [(20, 4), (80, 0), (60, 0.2), (10, 2), (80, 0.1)]]
    expected, got = _both_backends(problem, candidates)
    fell = np.isfinite(expected.failed_at)
    assert 0 < fell.sum() < fell.size  # the weakly damped loops overshoot past 1.5 m
    np.testing.assert_array_equal(got.failed_at, expected.failed_at)
    for name in ("x", "u", "y"):
        np.testing.assert_allclose(getattr(got, name), getattr(expected, name),
                                   rtol=1e-12, atol=1e-12)
    # after a failure at sample k: the outputs of the frozen state under the frozen input
    row = int(np.argmax(fell))
    k = int(round(expected.failed_at[row] / problem.controller.dt)) - 1
    frozen = got.x[row, k, 0] + 0.05 * got.u[row, k, 0]
    assert got.y[row, k + 1, 0] == got.y[row, -1, 0] == pytest.approx(frozen, abs=1e-15)
    assert got.y[row, k, 0] != got.y[row, k + 1, 0]  # y_k is measured under u_{k-1}
    assert capsys.readouterr().err == ""


def test_a_constant_field_that_differs_runs_on_numpy_and_says_why(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    problem = servo_problem(tmp_path)
    candidates = [{"pos.kp": 20.0, "pos.kd": 4.0}] * 2
    stiffer = (lambda plant: dataclasses.replace(plant, stiffness=np.array([4.0, 6.0] * 2)))
    expected, got = _both_backends(problem, candidates, stiffer)
    np.testing.assert_array_equal(got.x, expected.x)  # it is the NumPy simulation
    assert capsys.readouterr().err.strip() == (
        "warning: compiled backend unavailable (plant field 'stiffness' differs from the "
        "compiled value and is a constant of the code); simulating on numpy")
    # per-row values of a float field stay compiled
    heavier = (lambda plant: dataclasses.replace(plant, mass=np.array([1.0, 2.0] * 2)))
    expected, got = _both_backends(problem, candidates, heavier)
    np.testing.assert_allclose(got.y, expected.y, rtol=1e-12, atol=1e-12)
    assert capsys.readouterr().err == ""


def test_a_spec_varying_a_constant_field_is_refused_compiled_and_runs_numpy_on_auto(
        tmp_path: Path) -> None:
    from tuner.errors import SpecError

    field = "stiffness"  # scenarios override float fields only

    problem = servo_problem(tmp_path)
    path = tmp_path / "servo.yaml"
    document = yaml.safe_load(path.read_text())
    document["scenarios"][1]["params"][field] = 5
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    with pytest.raises(SpecError) as refused:
        build(spec_module.load(path))
    assert str(refused.value) == (
        f"simulation.backend: 'compiled' cannot run this plant: plant field {field!r} is a "
        "constant of the C code (no float, or in constant_fields), and the spec varies it")
    document["simulation"]["backend"] = "auto"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    assert build(spec_module.load(path)).backend == "numpy"
    assert problem.backend == "compiled"


@pytest.mark.filterwarnings("ignore::FutureWarning")  # CasADi's, on np.any of a symbol
def test_a_plant_that_fails_on_symbolic_fields_says_so_and_compiles_with_them_constant(
        tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    from support import forget_plugins
    from tuner.errors import SpecError

    checked = SERVO.replace('''    def dynamics(''', '''    def __post_init__(self) -> None:
        if np.any(self.mass <= 0):
            raise ValueError("mass: expected a positive mass")

    def dynamics(''')
    (tmp_path / "checked").mkdir()
    problem = servo_problem(tmp_path / "checked", source=checked)
    with pytest.raises(SpecError) as refused:
        problem.simulator
    assert str(refused.value).startswith(
        "simulation.backend: Servo fails with its float fields as CasADi symbols (")
    assert str(refused.value).endswith("constant_fields lists the fields to build into the code")
    constant = checked.replace('("stiffness",)', '("stiffness", "mass")')
    forget_plugins(monkeypatch)
    (tmp_path / "constant").mkdir()
    with pytest.raises(SpecError) as refused:  # its load scenario sets another mass
        servo_problem(tmp_path / "constant", source=constant)
    assert "plant field 'mass' is a constant of the C code" in str(refused.value)
    path = tmp_path / "constant" / "servo.yaml"
    document = yaml.safe_load(path.read_text())
    del document["scenarios"][1]["params"]
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    problem = build(spec_module.load(path))
    assert problem.backend == "compiled"
    assert problem.simulator.__self__.plant_fields == ("feedthrough",)
    assert capsys.readouterr().err == ""
