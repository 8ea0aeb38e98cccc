"""The compiled simulation reproduces the NumPy one: states, inputs and failure times."""

from __future__ import annotations

import dataclasses
import functools
import math
import operator
from pathlib import Path

import numpy as np
import pytest
import yaml

from tuner import spec as spec_module
from tuner.cli import main
from tuner.compiled import compile_loop, compiler_available
from tuner.controllers import fuzzy
from tuner.ops import NUMPY
from tuner.problem import build
from tuner.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "balancing_robot_pid.yaml"
DPP_CONFIG = ROOT / "configs" / "double_pendulum_pdpid.yaml"
DPP_GAINS = ROOT / "configs" / "gains" / "double_pendulum_pdpid_tuned.yaml"
SMOOTH_FLC = ROOT / "configs" / "balancing_robot_flc_smooth.yaml"
NAMES = ("position.kp", "position.ki", "position.kd", "tilt.kp", "tilt.ki", "tilt.kd",
         "mix.VL.position", "mix.VL.tilt", "mix.VR.position", "mix.VR.tilt")
PAPER = spec_module.read_gains_file(ROOT / "configs" / "gains" / "nasir2013_paper.yaml", NAMES)
TUNED = spec_module.read_gains_file(ROOT / "configs" / "gains" / "balancing_robot_pid_tuned.yaml",
                                    NAMES)

pytestmark = pytest.mark.skipif(not compiler_available(), reason="no C compiler")


def _batch(problem, rows_of: list[dict[str, float]]) -> tuple:
    """Rows scenario-major like Problem.simulate, for the given candidates."""
    k, s = len(rows_of), problem.n_scenarios
    rows = np.repeat(np.arange(s), k)
    params = {n: np.tile([{**problem.values, **c}[n] for c in rows_of], s)
              for n in problem.values}
    x0 = np.array([[sc.x0.get(n, 0.0) for n in problem.plant.state_names]
                   for sc in problem.spec.scenarios])[rows]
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
    lift = [sc.name for sc in problem.spec.scenarios].index("lift")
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
