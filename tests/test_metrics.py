"""Tests of objectives.metrics against independent oracles.

Oracles: python-control's ``step_info``, closed-form second-order and damped
cosine responses, ``scipy.integrate.quad``, and hand-made signals. The metric
table (`METRICS`) is checked against what its metrics do, and a metric added to it
reaches the schema, the reports, the gradient optimisers and ``tuner list``.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import control
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from support import load_error
from tuner.cli import main
from tuner.errors import SpecError
from tuner.objectives import metrics as m
from tuner.objectives import smooth
from tuner.objectives.envelope import Envelope

T_STEP = np.linspace(0.0, 60.0, 6001)
#: The envelope the envelope metric is called with where every metric is (its own
#: oracles are in tests/test_envelope.py).
ENVELOPE = Envelope(upper=((0.0, 1.1), (60.0, 1.1)), lower=((5.0, 0.9), (60.0, 0.9)))


def _keywords(info: m.MetricInfo) -> dict[str, Envelope]:
    """The further keywords ``info`` takes: the envelope, for the envelope metric."""
    return {"envelope": ENVELOPE} if info.envelope else {}

SYSTEMS = {
    "zeta0.2": control.tf([1.0], [1.0, 0.4, 1.0]),
    "zeta0.5": control.tf([4.0], [1.0, 2.0, 4.0]),
    "zeta0.7": control.tf([9.0], [1.0, 4.2, 9.0]),
    "first_order": control.tf([2.0], [1.0, 2.0]),
    "third_order": control.tf([1.0], [1.0, 3.0, 3.0, 1.0]),
    "non_minimum_phase": control.tf([-1.0, 1.0], [1.0, 2.0, 1.0]),
}


def _step(sys: control.TransferFunction) -> np.ndarray:
    """Unit step response of ``sys`` on ``T_STEP``."""
    return control.step_response(sys, T_STEP).outputs


@pytest.fixture(scope="module")
def steps() -> np.ndarray:
    """Step responses of all ``SYSTEMS``, shape (len(SYSTEMS), N)."""
    return np.vstack([_step(sys) for sys in SYSTEMS.values()])


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_matches_step_info(name: str) -> None:
    y = _step(SYSTEMS[name])
    info = control.step_info(y, T_STEP, yfinal=1.0)
    ys, rs = y[None, :], np.ones((1, y.size))
    assert m.rise_time(T_STEP, ys, rs)[0] == pytest.approx(info["RiseTime"], abs=1e-12)
    assert m.settling_time(T_STEP, ys, rs)[0] == pytest.approx(info["SettlingTime"], abs=1e-12)
    assert m.overshoot(T_STEP, ys, rs)[0] == pytest.approx(info["Overshoot"], abs=1e-12)


def test_step_info_cases_are_not_trivial(steps: np.ndarray) -> None:
    """The step_info comparison must exercise overshoot, zero overshoot and distinct times."""
    ones = np.ones_like(steps)
    os_ = m.overshoot(T_STEP, steps, ones)
    assert os_[0] > 50.0 and os_[3] == 0.0 and os_[4] == 0.0
    assert np.all(np.isfinite(m.settling_time(T_STEP, steps, ones)))
    assert len(set(np.round(m.rise_time(T_STEP, steps, ones), 6))) == len(SYSTEMS)


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.5, 0.7, 0.9])
def test_second_order_overshoot_analytic(zeta: float) -> None:
    wn = 2.0
    wd = wn * np.sqrt(1.0 - zeta**2)
    t = np.linspace(0.0, 12.0, 120001)
    y = 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1.0 - zeta**2) * np.sin(wd * t))
    expected = 100.0 * np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2))
    # At the peak dy/dt = 0, so the sampled peak is low by at most max|y''| * dt^2 / 2.
    dt = t[1] - t[0]
    tol = 100.0 * (1.0 + zeta) * wn**2 * dt**2
    assert m.overshoot(t, y[None, :], np.ones((1, t.size)))[0] == pytest.approx(expected, abs=tol)


def test_first_order_rise_time_analytic() -> None:
    t = np.linspace(0.0, 10.0, 10001)
    y = 1.0 - np.exp(-t)
    dt = t[1] - t[0]
    assert abs(m.rise_time(t, y[None, :], np.ones((1, t.size)))[0] - np.log(9.0)) < dt


class TestRegulation:
    """y = 0.2 exp(-t) cos(3t) regulated from 0.2 to 0 (s = -1)."""

    t = np.linspace(0.0, 8.0, 8001)
    y = (0.2 * np.exp(-t) * np.cos(3.0 * t))[None, :]
    r = np.zeros_like(y)

    def test_overshoot_is_undershoot_below_zero(self) -> None:
        direct = 100.0 * np.max(-self.y) / 0.2
        assert m.overshoot(self.t, self.y, self.r)[0] == pytest.approx(direct, rel=1e-12)
        # Analytic minimum: tan(3t) = -1/3 on the first half-period past the zero.
        t_min = (np.pi - np.arctan(1.0 / 3.0)) / 3.0
        analytic = 100.0 * np.exp(-t_min) * 3.0 / np.sqrt(10.0)
        assert m.overshoot(self.t, self.y, self.r)[0] == pytest.approx(analytic, abs=1e-4)

    def test_rise_time_against_crossings(self) -> None:
        # s*(y - y0) >= k*0.2  <=>  exp(-t) cos(3t) <= 1 - k.
        def crossing(k: float) -> float:
            return brentq(lambda x: np.exp(-x) * np.cos(3.0 * x) - (1.0 - k), 0.0, np.pi / 6.0)

        expected = crossing(0.9) - crossing(0.1)
        dt = self.t[1] - self.t[0]
        assert abs(m.rise_time(self.t, self.y, self.r)[0] - expected) < dt

    def test_settling_and_steady_state(self) -> None:
        outside = np.nonzero(np.abs(self.y[0]) >= 0.02 * 0.2)[0]
        assert m.settling_time(self.t, self.y, self.r)[0] == self.t[outside[-1] + 1]
        expected = 100.0 * abs(self.y[0, -1]) / 0.2
        assert m.steady_state_error(self.t, self.y, self.r)[0] == pytest.approx(expected, rel=1e-12)


def test_times_measured_from_window_start(steps: np.ndarray) -> None:
    ones = np.ones_like(steps)
    shifted = T_STEP + 5.0
    for metric in (m.rise_time, m.settling_time):
        np.testing.assert_allclose(metric(shifted, steps, ones), metric(T_STEP, steps, ones), atol=1e-9)
    np.testing.assert_allclose(m.itae(shifted, steps, ones), m.itae(T_STEP, steps, ones), rtol=1e-9)


def test_settling_conventions() -> None:
    t = np.arange(5.0)
    y = np.array(
        [
            [1.0, 1.0, 1.0, 1.0, 1.0],  # never outside
            [0.0, 1.0, 1.0, 1.0, 0.5],  # last sample outside
            [0.0, 0.5, 1.5, 1.01, 1.0],  # last outside at index 2
        ]
    )
    r = np.ones_like(y)
    result = m.settling_time(t, y, r, scale=1.0)
    np.testing.assert_array_equal(result, [0.0, np.inf, 3.0])
    # Boundary: |y - rf| == band*scale counts as outside.
    y_edge = np.array([[0.0, 0.5, 1.0, 1.0, 1.0]])
    assert m.settling_time(t, y_edge, np.ones_like(y_edge), scale=1.0, band=0.5)[0] == 2.0


def test_scale_handling() -> None:
    t = np.linspace(0.0, 1.0, 11)
    y = np.vstack([np.linspace(0.0, 1.2, 11), np.full(11, 1.0)])
    y[1, -1] = 1.1
    r = np.ones_like(y)
    # Row 1 does not move (delta = 0): relative metrics NaN by default, rise NaN always.
    assert np.isnan(m.overshoot(t, y, r)[1]) and np.isnan(m.settling_time(t, y, r)[1])
    assert np.isnan(m.steady_state_error(t, y, r)[1])
    assert np.isnan(m.rise_time(t, y, r, scale=2.0)[1])
    # Explicit scale: float and per-row array.
    np.testing.assert_allclose(m.steady_state_error(t, y, r, scale=0.5), [40.0, 20.0])
    np.testing.assert_allclose(m.steady_state_error(t, y, r, scale=np.array([0.5, 0.25])), [40.0, 40.0])
    np.testing.assert_allclose(m.overshoot(t, y, r, scale=2.0), [10.0, 5.0])
    assert np.all(np.isnan(m.overshoot(t, y, r, scale=np.array([0.0, np.inf]))))
    with pytest.raises(ValueError):
        m.overshoot(t, y, r, scale=-1.0)


def test_rise_time_levels_are_inclusive() -> None:
    t = np.arange(4.0)
    y = np.array([[0.0, 0.1, 0.95, 1.0], [0.0, 0.05, 0.9, 1.0]])
    np.testing.assert_array_equal(m.rise_time(t, y, np.ones_like(y)), [1.0, 0.0])


def test_rise_time_never_reached_is_inf() -> None:
    t = np.linspace(0.0, 1.0, 11)
    y = np.linspace(0.0, 0.5, 11)[None, :]
    assert m.rise_time(t, y, np.ones_like(y))[0] == np.inf


def test_batched_equals_row_by_row(steps: np.ndarray) -> None:
    reg = 0.2 * np.exp(-T_STEP) * np.cos(3.0 * T_STEP)
    y = np.vstack([steps, reg, -2.0 * steps[1]])
    r = np.vstack([np.ones_like(steps), np.zeros(T_STEP.size), np.full(T_STEP.size, -2.0)])
    r[0, :100] = 0.0  # only the final reference matters for delta
    for name, info in m.METRICS.items():
        if info.kind != "response":
            continue
        batched = info.function(T_STEP, y, r, **_keywords(info))
        single = np.concatenate([info.function(T_STEP, y[i : i + 1], r[i : i + 1], **_keywords(info))
                                 for i in range(len(y))])
        assert batched.shape == (len(y),) and batched.dtype == np.float64, name
        np.testing.assert_array_equal(batched, single, err_msg=name)
    # Mirror symmetry: a negative step of 2 has the same relative metrics as a unit step.
    for metric in (m.rise_time, m.settling_time, m.overshoot):
        assert metric(T_STEP, y, r)[-1] == pytest.approx(metric(T_STEP, y, r)[1], rel=1e-12)


@pytest.mark.parametrize("t0", [0.0, 2.0])
def test_integrals_against_quad(t0: float) -> None:
    horizon, n = 10.0, 20001
    t = np.linspace(t0, t0 + horizon, n)
    tau = t - t0
    e = np.exp(-tau)
    y = np.vstack([1.0 - e, e + 1.0])  # errors +e and -e
    r = np.ones_like(y)
    h = horizon / (n - 1)

    # Composite trapezoid error <= horizon * h^2 / 12 * max|f''|.
    def bound(f2max: float) -> float:
        return horizon * h**2 / 12.0 * f2max

    iae_ref = quad(lambda x: np.exp(-x), 0.0, horizon)[0]
    ise_ref = quad(lambda x: np.exp(-2.0 * x), 0.0, horizon)[0]
    itae_ref = quad(lambda x: x * np.exp(-x), 0.0, horizon)[0]
    np.testing.assert_allclose(m.iae(t, y, r), iae_ref, rtol=0, atol=bound(1.0))
    np.testing.assert_allclose(m.ise(t, y, r), ise_ref, rtol=0, atol=bound(4.0))
    np.testing.assert_allclose(m.itae(t, y, r), itae_ref, rtol=0, atol=bound(2.0))
    # The bound is tight enough to reject an integral off by one sample.
    assert abs(m.iae(t, y, r)[0] - (iae_ref - h)) > bound(1.0)
    np.testing.assert_array_equal(m.peak_error(t, y, r), [1.0, 1.0])


def test_effort_and_peak_abs() -> None:
    n = 101
    t = np.linspace(0.0, 1.0, n)
    h = t[1] - t[0]
    u = np.vstack([np.full(n, 2.0), t, -3.0 * t])
    # Trapezoid of t^2 on [0, 1] is exactly 1/3 + h^2/6.
    np.testing.assert_allclose(m.effort(t, u), [4.0, 1 / 3 + h**2 / 6, 9 * (1 / 3 + h**2 / 6)], rtol=1e-12)
    np.testing.assert_array_equal(m.peak_abs(t, u), [2.0, 1.0, 3.0])


def test_saturation_time() -> None:
    t = np.arange(8) * 0.1
    u = np.array(
        [
            [0.0, 1.0, 2.0, 2.0, 2.5, -1.0, -1.5, 0.0],  # 5 samples at/beyond a limit
            [0.0, 2.0 - 1e-12, -1.0 + 1e-12, 2.0 - 1e-6, -1.0 + 1e-6, 0.0, 0.0, 0.0],  # 2 within tol
        ]
    )
    np.testing.assert_allclose(m.saturation_time(t, u, low=-1.0, high=2.0), [0.5, 0.2], rtol=1e-12)
    np.testing.assert_allclose(m.saturation_time(t, u, low=-1.0, high=2.0, dt_hold=0.05), [0.25, 0.1])
    np.testing.assert_array_equal(m.saturation_time(t, u), [0.0, 0.0])
    np.testing.assert_allclose(m.saturation_time(t, u, high=2.0), [0.3, 0.1])
    # Tolerance scales with |bound| above 1: 1000 - 5e-7 is within 1e-9 * 1000.
    big = np.array([[1000.0 - 5e-7, 1000.0 - 5e-6]])
    assert m.saturation_time(np.array([0.0, 1.0]), big, high=1000.0)[0] == 1.0


def _call(info: m.MetricInfo, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Evaluate a registered metric on ``y`` (as output with r = 1, or as input in [0, 1])."""
    if info.kind == "response":
        return info.function(t, y, np.ones_like(y), **_keywords(info))
    return info.function(t, y, low=0.0, high=1.0)


def test_non_finite_rows_do_not_raise(steps: np.ndarray) -> None:
    y = np.vstack([steps[:2], steps[:2], np.full(T_STEP.size, np.inf)])
    y[2, 3000:] = np.nan
    y[3, :] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name, info in m.METRICS.items():
            out = _call(info, T_STEP, y)
            assert out.shape == (len(y),), name
            np.testing.assert_array_equal(out[:2], _call(info, T_STEP, y[:2]), err_msg=name)
            if name not in ("rise_time", "saturation_time"):
                assert not np.any(np.isfinite(out[2:])), name
    rise = m.rise_time(T_STEP, y, np.ones_like(y))
    assert np.isfinite(rise[2]) and np.all(np.isnan(rise[3:]))


def test_registry() -> None:
    response = {
        "rise_time", "settling_time", "overshoot", "peak_error", "steady_state_error", "iae", "ise", "itae",
        "envelope"
    }
    inputs = {"effort", "peak_abs", "saturation_time"}
    assert set(m.METRICS) == response | inputs
    for name, info in m.METRICS.items():
        assert info.name == name and info.function is getattr(m, name)
        assert info.kind == ("response" if name in response else "input")
        assert info.unit and info.description and "\n" not in info.description
    assert len({info.label for info in m.METRICS.values()}) == len(m.METRICS)
    # every report shows the metrics of Nasir et al.'s Tables III/IV, in this order
    assert m.reported() == ("rise_time", "settling_time", "overshoot", "peak_error",
                            "steady_state_error", "iae", "itae", "effort", "peak_abs",
                            "saturation_time")
    with pytest.raises(AttributeError):
        m.METRICS["iae"].unit = "x"  # type: ignore[misc]


def test_relative_metrics_are_the_scale_free_ones(steps: np.ndarray) -> None:
    # a relative metric is a fraction of the move: scaling y and r by 4 (exact in binary)
    # leaves it unchanged to the bit, while every other response metric scales with the
    # signal (iae by 4, ise by 16, ...)
    y, r = steps, np.ones_like(steps)
    for name, info in m.METRICS.items():
        if info.kind != "response":
            assert not info.relative, name
            continue
        same = np.array_equal(info.function(T_STEP, 4 * y, 4 * r, **_keywords(info)),
                              info.function(T_STEP, y, r, **_keywords(info)))
        assert same == info.relative, name
    assert {n for n, i in m.METRICS.items() if i.relative} == {
        "rise_time", "settling_time", "overshoot", "steady_state_error"}


def _smooth(info: m.MetricInfo, t: np.ndarray, y: np.ndarray, u: np.ndarray,
            v: np.ndarray, sharp: smooth.Smoothing) -> float:
    """The smooth value of ``info`` on one trace (``y`` against r = 1, or ``u`` commanded
    as ``v`` within [-1, 1])."""
    import casadi as ca

    if info.kind == "response":
        value = smooth.response_value(info, t, ca.DM(y).T, ca.DM(np.ones_like(y)).T, None, sharp)
    else:
        value = smooth.input_value(info, t, ca.DM(u).T, ca.DM(v).T, (-1.0, 1.0), t[1] - t[0],
                                   sharp)
    return float(ca.evalf(value))


def test_each_smooth_value_tracks_its_own_exact_metric(steps: np.ndarray) -> None:
    # sharp surrogates agree with the exact metric they are filed under, and with no other
    sharp = smooth.Smoothing(temperature=1e-5, abs_smoothing=1e-6, width=1e-3)
    y = steps[0]
    v = 1.5 * np.sin(T_STEP)
    u = np.clip(v, -1.0, 1.0)
    exact = {name: float(info.function(T_STEP, y[None], np.ones((1, y.size)),
                                       **_keywords(info))[0])
             if info.kind == "response" else
             float(info.function(T_STEP, u[None], low=-1.0, high=1.0)[0])
             for name, info in m.METRICS.items()}
    for name, info in m.METRICS.items():
        if info.smooth is None:
            assert name in ("rise_time", "settling_time", "envelope")
            assert info.smooth_constraint is not None, name
            continue
        got = _smooth(info, T_STEP, y, u, v, sharp)
        kin = [other for other, i in m.METRICS.items() if i.kind == info.kind]
        assert len({exact[other] for other in kin}) == len(kin)
        nearest = min(kin, key=lambda other: abs(exact[other] - got))
        assert nearest == name and got == pytest.approx(exact[name], rel=1e-2, abs=0.02), name
    assert m.with_smooth_value() == tuple(n for n in m.METRICS
                                          if n not in ("rise_time", "settling_time", "envelope"))


# ------------------------------------------------------ adding a metric (docs/design.md)


def itse(t: np.ndarray, y: np.ndarray, r: np.ndarray, *, scale: Any = None,
         band: float = 0.02) -> np.ndarray:
    """Integral of the time-weighted squared error, (units of y)^2 * s^2, per row."""
    return np.trapezoid((t - t[0]) * (np.asarray(r) - np.asarray(y)) ** 2, t, axis=1)


def smooth_itse(w: smooth.Response, smoothing: smooth.Smoothing) -> Any:
    """ITSE on CasADi: already smooth, the same trapezoid."""
    import casadi as ca

    f = ca.DM(w.tau).T * (w.r - w.y) ** 2
    return float(w.tau[1] - w.tau[0]) * (ca.sum2(f) - 0.5 * (f[0] + f[f.numel() - 1]))


ITSE = m.MetricInfo(itse, "signal^2*s^2", "response", "trapezoidal integral of (t - t0)*e^2",
                    "ITSE", reported=True, smooth=smooth_itse)


@contextmanager
def registered(info: m.MetricInfo) -> Iterator[None]:
    """``info`` in `METRICS`, and the spec schema rebuilt from the table, inside the block."""
    from tuner.spec import schema

    try:
        with pytest.MonkeyPatch.context() as patch:
            patch.setitem(m.METRICS, info.name, info)
            importlib.reload(schema)
            yield
    finally:
        importlib.reload(schema)


def test_a_metric_added_to_the_table_reaches_every_reader(
        third_order: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import casadi as ca
    import yaml

    from tuner import spec as spec_module
    from tuner.objectives.smooth import Smoothing
    from tuner.optimisers.gradient import check_smooth, smooth_problem
    from tuner.problem.build import build

    path = third_order(
        kp={"bounds": [0.2, 2.0], "initial": 1.0}, ki=0.5,
        scenarios=[{"name": "step", "duration": 10,
                    "references": {"y": {"type": "step", "at": 0, "value": 1.0}},
                    "specs": {"y": {"itse": 2.0}}}],
        objective={"cost": [{"metric": "itse", "signal": "y"}]})
    spec = yaml.safe_load(path.read_text())
    assert load_error(tmp_path, spec).startswith("scenarios[0].specs.y.itse: unknown key")
    with registered(ITSE):
        # the schema takes it as a bound and as a cost term
        problem = build(spec_module.load(path))
        assert [(c.signal, c.metric, c.bound) for c in problem.constraints] == [("y", "itse", 2.0)]
        from tuner.spec import json_schema
        assert "itse" in json.dumps(json_schema())
        # the gradient optimisers take its smooth form: the smooth cost is the exact one
        check_smooth(problem)
        sm = smooth_problem(problem, Smoothing())
        z = problem.space.start()
        cost, g = (float(v) for v in ca.Function("f", [sm.z], [sm.cost, sm.constraints])(z))
        trace = problem.simulate(problem.candidate_values(z[None]))
        ch = problem.channels()[("step", "y")]
        exact = itse(trace.t[ch.window], trace.outputs[:, ch.window, ch.column],
                     trace.r[:, ch.window, ch.reference])
        assessed = problem.assess(trace)
        assert assessed.cost[0] == pytest.approx(exact[0], rel=1e-12)
        assert cost == pytest.approx(assessed.cost[0], rel=1e-9)
        assert g == pytest.approx((cost - 2.0) / 2.0, rel=1e-9)
    # without a smooth value, a gradient optimiser refuses it as a cost term, and without
    # a smooth constraint either, as a bound
    with registered(dataclasses.replace(ITSE, smooth=None)):
        with pytest.raises(SpecError, match="itse has no smooth form"):
            check_smooth(build(spec_module.load(path)))
        bounded = third_order(kp={"bounds": [0.2, 2.0], "initial": 1.0}, ki=0.5,
                              scenarios=spec["scenarios"],
                              objective={"cost": [{"metric": "iae", "signal": "y"}]})
        with pytest.raises(SpecError) as error:
            check_smooth(build(spec_module.load(bounded)))
        assert str(error.value).startswith("scenarios[0].specs.y.itse: itse has no smooth form")
    # a spec that does not name it: every report still shows it, labelled from the table
    plain = third_order(kp={"bounds": [0.2, 2.0], "initial": 1.0}, ki=0.5,
                        objective={"cost": [{"metric": "iae", "signal": "y"}]})
    with registered(ITSE):
        run = tmp_path / "run"
        main(["tune", str(plain), "--optimiser", "cmaes", "--budget", "4", "--out", str(run),
              "--skip-check", "--quiet"])
        rows = [line.split("|")[1:-1] for line in (run / "report.md").read_text().splitlines()
                if line.startswith("| ITSE |")]
        assert len(rows) == 1 and rows[0][1].strip() == ""  # no bound
        assert float(rows[0][2]) > 0
        # tuner list lists it
        capsys.readouterr()
        main(["list"])
        assert "itse" in capsys.readouterr().out
