"""Response envelopes: the metric against analytic excesses and a ``numpy.interp`` oracle,
the loss's scale, the gradient optimisers' per-sample constraints, the spec's refusals,
the records' round trip, the figure's shaded region, and the shipped config met."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib.collections import PolyCollection

from support import load_error
import tuner
from tuner.cli import main
from tuner.errors import SpecError
from tuner.objectives.envelope import Envelope
from tuner.objectives.metrics import METRICS
from tuner.records.run_summary import SignalLayout
from tuner.records.runs import compare_runs
from tuner.report import plots

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "linear_third_order_envelope.yaml"
UPPER = ((0.0, 1.1), (7.0, 1.1), (7.0, 1.02), (15.0, 1.02))
LOWER = ((2.5, 0.9), (7.0, 0.9), (7.0, 0.98), (15.0, 0.98))


def excess(t: np.ndarray, y: np.ndarray, envelope: Envelope) -> np.ndarray:
    """The envelope metric, as a channel calls it."""
    return METRICS["envelope"].function(t, y, np.zeros_like(y), envelope=envelope)


def interp_side(points: tuple[tuple[float, float], ...], tau: np.ndarray,
                absent: float) -> np.ndarray:
    """A side of distinct times by ``numpy.interp``, ``absent`` outside its times."""
    times, values = np.array(points).T
    return np.interp(tau, times, values, left=absent, right=absent)


# --- the metric -------------------------------------------------------------------------

def test_a_first_order_step_against_a_line_has_the_analytic_excess() -> None:
    # y = 1 - exp(-tau) against upper = tau / 2: y - upper peaks where exp(-tau) = 1/2,
    # at 1/2 - ln(2)/2; against lower = 0.9 from tau = 3: 0.9 - y peaks at tau = 3
    tau = np.linspace(0.0, 5.0, 50001)
    y = (1.0 - np.exp(-tau))[None, :]
    line = Envelope(upper=((0.0, 0.0), (5.0, 2.5)))
    got = excess(tau + 2.0, y, line)  # times count from the window's first sample
    assert got == pytest.approx([0.5 - 0.5 * math.log(2.0)], abs=1e-9)
    late = Envelope(lower=((3.0, 0.9), (5.0, 0.9)))
    assert excess(tau, y, late) == pytest.approx([math.exp(-3.0) - 0.1], abs=1e-12)
    both = Envelope(upper=((0.0, 0.0), (5.0, 2.5)), lower=((3.0, 0.9), (5.0, 0.9)))
    assert excess(tau, y, both) == pytest.approx([0.5 - 0.5 * math.log(2.0)], abs=1e-9)


def test_the_metric_is_numpys_interpolation_of_each_side() -> None:
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 301)
    for _ in range(20):
        upper = tuple(zip(np.sort(rng.uniform(0, 8, 5)) + np.arange(5) * 1e-3,
                          rng.uniform(1.0, 2.0, 5)))
        lower = tuple(zip(np.sort(rng.uniform(2, 12, 4)) + np.arange(4) * 1e-3,
                          rng.uniform(-1.0, 0.0, 4)))
        y = rng.normal(0.5, 1.0, (6, t.size))
        want = np.max(np.maximum(y - interp_side(upper, t, np.inf),
                                 interp_side(lower, t, -np.inf) - y), axis=1)
        np.testing.assert_allclose(excess(t, y, Envelope(upper, lower)), want, rtol=1e-12)


def test_a_repeated_time_is_a_step_where_the_tighter_value_applies() -> None:
    e = Envelope(UPPER, LOWER)
    upper, lower = e.limits(np.array([0.0, 2.49, 2.5, 6.99, 7.0, 7.01, 15.0, 15.01]))
    np.testing.assert_array_equal(upper, [1.1, 1.1, 1.1, 1.1, 1.02, 1.02, 1.02, np.inf])
    np.testing.assert_array_equal(lower, [-np.inf, -np.inf, 0.9, 0.9, 0.98, 0.98, 0.98,
                                          -np.inf])
    ends_on_a_step = Envelope(upper=((0.0, 1.0), (5.0, 1.0), (5.0, 0.8)))
    np.testing.assert_array_equal(ends_on_a_step.limits(np.array([4.9, 5.0, 5.1]))[0],
                                  [1.0, 0.8, np.inf])


def test_no_bounded_sample_gives_minus_infinity_and_a_nan_sample_nan() -> None:
    t = np.linspace(0.0, 1.0, 11)
    y = np.vstack([np.zeros(11), np.r_[np.zeros(10), np.nan]])
    assert excess(t, y, Envelope(upper=((2.0, 1.0), (3.0, 1.0))))[0] == -np.inf
    got = excess(t, y, Envelope(upper=((0.0, 1.0), (1.0, 1.0))))
    assert got[0] == -1.0 and np.isnan(got[1])


@pytest.mark.parametrize("upper, lower, message", [
    ((), (), "expected 'upper', 'lower' or both"),
    (((0.0, 1.0),), (), "upper: expected at least two [time, value] points"),
    (((0.0, 1.0), (2.0, 1.0), (1.0, 1.0)), (), "upper[2]: time 1 s comes before 2 s"),
    (((1.0, 1.0), (1.0, 2.0)), (), "upper: the last time must come after the first"),
    ((), ((0.0, 1.0), (1.0, math.inf)), "lower: expected finite numbers"),
    (((0.0, 1.0), (2.0, 0.0)), ((0.0, 0.5), (4.0, 0.5)), "lower is above upper at 2 s"),
])
def test_a_bad_envelope_is_refused(upper, lower, message) -> None:
    with pytest.raises(ValueError) as error:
        Envelope(upper, lower)
    assert str(error.value) == message


# --- the spec, the loss and the gradient optimisers -------------------------------------

def spec_dict() -> dict:
    return yaml.safe_load(CONFIG.read_text())


def y_specs(spec: dict) -> dict:
    return spec["scenarios"][0]["specs"]["y"]


def test_the_loss_divides_the_excess_by_the_envelope_s_size(tmp_path: Path) -> None:
    problem = tuner.build_problem(tuner.load_spec(CONFIG))
    envelope = next(c for c in problem.constraints if c.metric == "envelope")
    assert envelope.bound == 0.0 and envelope.scale == pytest.approx(1.1 - 0.9)
    values = {**{name: np.full(2, v) for name, v in problem.values.items()},
              "pid.kp": np.array([0.5, 5.0]), "pid.ki": np.array([0.1, 0.8]),
              "pid.kd": np.array([0.0, 3.7])}
    trace = problem.simulate(values)
    a = problem.assess(trace)
    channel = problem.channels()[("step", "y")]
    t = trace.t[channel.window]
    y = trace.outputs[:2, channel.window, channel.column]
    want = np.max(np.maximum(y - interp_side(UPPER[:2], t, np.inf),
                             np.maximum(y - interp_side(UPPER[2:], t, np.inf),
                                        interp_side(LOWER[:2], t, -np.inf) - y)), axis=1)
    want = np.maximum(want, np.max(interp_side(LOWER[2:], t, -np.inf) - y, axis=1))
    column = problem.constraints.index(envelope)
    np.testing.assert_allclose(a.values[:, column], want, rtol=1e-12)
    assert want[0] > 0 >= want[1]  # the slow loop fails, the tuned one meets it
    assert a.violation[0] >= min(want[0] / 0.2, 10.0) - 1e-12
    np.testing.assert_allclose(a.relative_margins()[:, column], -want / 0.2)

    spec = spec_dict()
    y_specs(spec)["scale"] = 0.5
    path = tmp_path / "scaled.yaml"
    path.write_text(yaml.safe_dump(spec))
    scaled = tuner.build_problem(tuner.load_spec(path))
    assert next(c for c in scaled.constraints if c.metric == "envelope").scale == 0.5


def test_the_gradient_optimisers_constrain_every_bounded_sample() -> None:
    pytest.importorskip("casadi")
    from tuner.objectives.smooth import Smoothing
    from tuner.optimisers.gradient import Polisher

    problem = tuner.build_problem(tuner.load_spec(CONFIG))
    polisher = Polisher(problem, Smoothing())
    channel = problem.channels()[("step", "y")]
    tau = problem.schedule.t[channel.window]
    upper, lower = channel.envelope.limits(tau)
    bounded = int(np.isfinite(upper).sum() + np.isfinite(lower).sum())
    labels = polisher.smooth.labels
    assert labels.count("step.y.envelope") == bounded
    column = [i for i, label in enumerate(labels) if label == "step.y.envelope"]
    for z in (np.full(3, 0.2), np.array([0.5, 0.16, 0.37])):
        _, g = polisher.evaluate(z)
        a = problem.assess(problem.simulate(problem.candidate_values(z[None, :])))
        exact = a.values[0, [c.metric for c in problem.constraints].index("envelope")]
        assert g[column].max() == pytest.approx(exact / 0.2, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("change, path, message", [
    (lambda y: y["envelope"]["upper"].__setitem__(1, [-1, 1.1]),
     "scenarios[0].specs.y.envelope", "upper[1]: time -1 s comes before 0 s"),
    (lambda y: y["envelope"].__setitem__("lower", [[0, 1.5], [15, 1.5]]),
     "scenarios[0].specs.y.envelope", "lower is above upper"),
    (lambda y: y["envelope"].__setitem__("upper", [[0, 1.1]]),
     "scenarios[0].specs.y.envelope.upper", "at least 2"),
    (lambda y: y["envelope"].__setitem__("upper", [[0, 1.1, 2], [1, 1]]),
     "scenarios[0].specs.y.envelope.upper[0]", "at most 2"),
    (lambda y: y["envelope"]["upper"].__setitem__(0, [0, float("nan")]),
     "scenarios[0].specs.y.envelope.upper[0][1]", "finite"),
    (lambda y: y.__setitem__("envelope", {}),
     "scenarios[0].specs.y.envelope", "expected 'upper', 'lower' or both"),
    (lambda y: y.__setitem__("envelope", None),
     "scenarios[0].specs.y.envelope", "expected a table"),
    (lambda y: y["envelope"].__setitem__("middle", [[0, 1], [1, 1]]),
     "scenarios[0].specs.y.envelope.middle", "unknown key"),
])
def test_a_bad_envelope_in_a_spec_names_its_path(tmp_path: Path, change, path,
                                                  message) -> None:
    spec = spec_dict()
    change(y_specs(spec))
    error = load_error(tmp_path, spec)
    assert "\n" not in error and error.startswith(path + ":") and message in error, error


def test_an_envelope_is_neither_an_input_s_spec_nor_a_cost(tmp_path: Path) -> None:
    spec = spec_dict()
    spec["scenarios"][0]["specs"]["u"]["envelope"] = {"upper": [[0, 1], [1, 1]]}
    error = load_error(tmp_path, spec)
    assert error.startswith("scenarios[0].specs.u.envelope: metric 'envelope' does not apply "
                            "to an input"), error
    spec = spec_dict()
    spec["objective"]["cost"].append({"metric": "envelope", "signal": "y"})
    error = load_error(tmp_path, spec)
    assert error.startswith("objective.cost[2].metric: unknown value 'envelope'"), error


def test_the_command_line_refuses_a_bad_envelope_in_one_line(tmp_path: Path, capsys) -> None:
    spec = spec_dict()
    y_specs(spec)["envelope"]["lower"] = [[0, 2], [15, 2]]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "scenarios[0].specs.y.envelope" in err, err


# --- the shipped config, its records and its figure -------------------------------------

@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> object:
    out = tmp_path_factory.mktemp("envelope") / "run"
    return tuner.tune(CONFIG, out=out, check=False, baselines=False, quiet=True)


def test_the_shipped_config_tunes_and_meets_its_envelope(run) -> None:
    e = run.evaluation
    assert e.feasible
    (met,) = [c for c in e.constraints if c.metric == "envelope"]
    assert met.passed and met.value <= 0 and met.relative_margin == pytest.approx(
        -met.value / 0.2)
    report = (run.run_dir / "report.md").read_text()
    assert "| step.y.envelope | ≤ 0 |" in report and "| Envelope excess | ≤ 0 |" in report


def test_summary_json_keeps_the_envelope(run) -> None:
    layout = SignalLayout("y", "response", None, {"envelope": 0.0}, window_start=1.0,
                          band=0.02, envelope=Envelope(UPPER, (), 0.3))
    assert SignalLayout.from_json(json.loads(json.dumps(layout.to_json()))) == layout
    (signal,) = [s for s in compare_runs([run.run_dir]).scenarios[0].signals
                 if s.signal == "y"]
    assert signal.envelope == Envelope.for_signal(UPPER, LOWER, None)
    assert signal.bounds == {"envelope": 0.0}


def test_a_recorded_envelope_that_is_no_envelope_is_refused(run, tmp_path: Path) -> None:
    import shutil

    copy_dir = tmp_path / "run"
    shutil.copytree(run.run_dir, copy_dir)
    summary = json.loads((copy_dir / "summary.json").read_text())
    (y,) = [s for s in summary["scenarios"][0]["signals"] if s["signal"] == "y"]
    torn = copy.deepcopy(summary)
    y["envelope"]["lower"] = [[0, 2], [15, 2]]
    (copy_dir / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(SpecError) as error:
        compare_runs([copy_dir])
    assert "envelope: expected an envelope" in str(error.value)
    (y,) = [s for s in torn["scenarios"][0]["signals"] if s["signal"] == "y"]
    del y["envelope"]  # a record written before envelopes were kept
    (copy_dir / "summary.json").write_text(json.dumps(torn))
    assert compare_runs([copy_dir]).scenarios[0].signals[0].envelope is None


def test_the_figure_shades_the_region_the_envelope_allows(run) -> None:
    figure = plots.responses(compare_runs([run.run_dir]), 0)
    ax = next(ax for ax in figure.axes if ax.get_ylabel().startswith("y"))
    (region,) = [c for c in ax.collections
                 if isinstance(c, PolyCollection) and c.get_label() == "envelope"]
    bottom, top = ax.get_ylim()
    xy = np.concatenate([p.vertices for p in region.get_paths()])
    assert xy[:, 0].min() == pytest.approx(0.0) and xy[:, 0].max() == pytest.approx(15.0)
    early = xy[xy[:, 0] < 2.49]  # only the upper side: down to the axes' edge
    assert early[:, 1].min() == pytest.approx(bottom) and early[:, 1].max() == pytest.approx(1.1)
    late = xy[xy[:, 0] > 7.01]
    assert late[:, 1].min() == pytest.approx(0.98) and late[:, 1].max() == pytest.approx(1.02)
    sides = [np.asarray(line.get_xydata()) for line in ax.get_lines()]
    for points in (UPPER, LOWER):
        assert any(s.shape == (len(points), 2) and np.allclose(s, points) for s in sides)
    assert "envelope" in [t.get_text() for t in figure.legends[0].get_texts()]
