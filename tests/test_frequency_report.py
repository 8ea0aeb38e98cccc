"""Each controller's loop margins and frequency responses: recorded by evaluate and tune,
read back, and set side by side in the report and in ``tuner compare``."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from types import SimpleNamespace

import control
import numpy as np
import pytest

import tuner
from support import ROOT, margin_figures
from test_baseline_report import linear_spec
from test_figures import data_points, texts_outside
from tuner.analysis.linear import linearise, loop_margins, loop_transfers, operating_state
from tuner.cli import main
from tuner.problem.build import build
from tuner.records.run_summary import RunSummary
from tuner.records.runs import compare_runs, read_run
from tuner.records.summary import write_frequency
from tuner.report import plots
from tuner.report.pages import format_value
from tuner.spec import load, read_gains_file

LINEAR = ROOT / "configs" / "linear_third_order_pid.yaml"
LINEAR_GAINS = ROOT / "configs" / "gains" / "linear_third_order_zn.yaml"
FLC = ROOT / "configs" / "balancing_robot_flc.yaml"
DT = 0.01
#: A P controller's gain on the first-order lag 1/(s + 1).
GAIN = 2.0


def first_order() -> dict:
    """A P loop on the lag y = u / (s + 1), sampled every 10 ms, tracking a unit step."""
    return {
        "name": "first_order_p", "seed": 1,
        "plant": {"id": "linear", "input_limits": {"u": [-100, 100]},
                  "transfer_function": {"numerator": [1], "denominator": [1, 1],
                                        "input": "u", "output": "y"}},
        "simulation": {"dt": DT},
        "controller": {"dt": DT, "loops": [{"name": "p", "measure": "y",
                                            "kp": {"bounds": [-5, 5]}}]},
        "scenarios": [{"name": "step", "duration": 2,
                       "references": {"y": {"type": "step", "at": 0, "value": 1.0}},
                       "specs": {"y": {"overshoot": 5}}}],
        "objective": {"cost": [{"metric": "itae", "signal": "y"}]}}


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Evaluations of the P loop at gains GAIN (stable) and -GAIN (the closed-loop pole at
    s = +1), of the third-order PID at Ziegler-Nichols' gains, and their comparison."""
    folder = tmp_path_factory.mktemp("frequency")
    out = {}
    for name, gain in (("stable", GAIN), ("unstable", -GAIN)):
        out[name] = folder / name
        tuner.evaluate(first_order(), {"p.kp": gain}, label=f"P {gain:g}", out=out[name])
    out["linear"] = folder / "linear"
    tuner.evaluate(LINEAR, LINEAR_GAINS, out=out["linear"])
    out["compare"] = folder / "compare"
    assert main(["compare", str(out["stable"]), str(out["unstable"]), "--out",
                 str(out["compare"])]) == 0
    return out


def summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def test_recorded_margins_are_python_controls(runs) -> None:
    spec = load(LINEAR)
    problem = build(spec)
    values = {**problem.values, **read_gains_file(LINEAR_GAINS, tuple(problem.values))}
    lin = linearise(problem, operating_state(problem))
    (want,) = loop_margins(problem, values, lin)
    (got,) = read_run(runs["linear"]).summary.controllers[0].frequency.loops
    assert got.loop == want.loop == "pid" and got.signal == "y"
    # the distance in dB to the phase crossover, either way (the frequency bounds' margin)
    assert got.gain_margin_db == pytest.approx(abs(20 * math.log10(want.gain_margin)),
                                               rel=1e-9)
    for mine, theirs in ((got.phase_margin_deg, want.phase_margin),
                         (got.gain_crossover, want.gain_crossover),
                         (got.phase_crossover, want.phase_crossover)):
        assert mine == pytest.approx(theirs, rel=1e-9)
    # python-control takes the disk margin's peak on its grid, tuner refines it off the grid
    # (tests/test_frequency.py checks it against a dense evaluation to 1e-6)
    assert got.disk_margin == pytest.approx(want.disk_margin, rel=1e-4)
    assert got.disk_margin <= want.disk_margin
    assert got.open_loop_unstable == want.open_loop_unstable
    # the recorded L is python-control's own evaluation of C G; S and T follow from it
    ((c, g),) = loop_transfers(problem, values, lin)
    (record,) = compare_runs([runs["linear"]]).controllers[0].frequency.values()
    z = np.exp(1j * record["w"] * problem.controller.dt)
    expected = np.asarray((control.ss(c) * g)(z)).reshape(-1)
    # (at 1e-4 rad/s |L| is 2.5e4 and its real part a cancellation: 1e-8 of |L|)
    np.testing.assert_allclose(record["L_re"] + 1j * record["L_im"], expected, rtol=1e-8)
    np.testing.assert_allclose(record["S_mag"], np.abs(1 / (1 + expected)), rtol=1e-9)
    np.testing.assert_allclose(record["T_mag"], np.abs(expected / (1 + expected)), rtol=1e-9)
    # at its gain crossover |L| = 1, and its phase is -180 + the phase margin
    at = np.interp(np.log(got.gain_crossover), np.log(record["w"]), expected)
    assert abs(at) == pytest.approx(1.0, abs=2e-3)


def test_a_p_loop_on_a_first_order_lag_has_its_analytic_margins(runs) -> None:
    # ZOH-sampled: G(z) = (1 - a) / (z - a), a = exp(-dt); L = k G, R = T = L / (1 + L)
    a = math.exp(-DT)
    crossing = math.acos((1 + a ** 2 - GAIN ** 2 * (1 - a) ** 2) / (2 * a))  # |L| = 1
    phase_margin = 180 - math.degrees(np.angle(np.exp(1j * crossing) - a))
    p = a - GAIN * (1 - a)   # the closed loop's pole
    # |R| down 3 dB (python-control's bandwidth: a factor 10^(-3/20)) from its DC gain
    bandwidth = math.acos((1 + p ** 2 - 10 ** 0.3 * (1 - p) ** 2) / (2 * p)) / DT
    omega = np.logspace(-4, np.log10(0.999 * np.pi / DT), 5000)
    z = np.exp(1j * omega * DT)
    peak_s = np.max(np.abs((z - a) / (z - p)))
    (m,) = summary(runs["stable"])["controllers"][0]["frequency"]["loops"]
    assert m["gain_crossover"] == pytest.approx(crossing / DT, rel=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(phase_margin, rel=1e-6)
    assert m["bandwidth"] == pytest.approx(bandwidth, rel=1e-6)
    assert m["peak_sensitivity"] == pytest.approx(peak_s, rel=1e-9)
    assert m["peak_complementary"] == pytest.approx(GAIN / (1 + GAIN), rel=1e-6)
    # the phase of a sampled lag under P reaches -180 only at the Nyquist frequency
    assert m["gain_margin_db"] is None and m["phase_crossover"] is None
    markdown = (runs["stable"] / "report.md").read_text()
    assert f"| p | Phase margin (°) | {format_value(m['phase_margin_deg'])} |" in markdown
    assert "| p | Gain margin (dB) | ∞ |" in markdown
    assert "| p | at the phase crossover (rad/s) | none |" in markdown
    assert (f"| p | Bandwidth, reference to measurement (rad/s) | "
            f"{format_value(m['bandwidth'])} |") in markdown


def test_an_unstable_closed_loop_has_undefined_margins(runs) -> None:
    record = summary(runs["unstable"])["controllers"][0]["frequency"]
    assert record == {"loops": [], "file": None, "reason": "undefined (closed loop unstable)"}
    assert not (runs["unstable"] / "frequency").exists()
    markdown = (runs["unstable"] / "report.md").read_text()
    table = [line for line in markdown.splitlines() if line.startswith("| p |")]
    assert len(table) == 9
    assert all(line.endswith("| undefined (closed loop unstable) |") for line in table)
    assert margin_figures(runs["unstable"]) == []
    assert not any((runs["unstable"] / "figures").glob("bode_*"))


def test_the_margins_read_back_as_written(runs) -> None:
    written = summary(runs["linear"])
    read = RunSummary.from_json(written)
    assert read.to_json() == written
    assert read == read_run(runs["linear"]).summary
    frequency = read.controllers[0].frequency
    assert frequency.file == "frequency/linear-third-order-zn.csv"
    assert frequency.reason is None and len(frequency.loops) == 1


@pytest.mark.parametrize("change, message", [
    (lambda s: s["controllers"][0]["frequency"].update(file="../outside.csv"),
     "controllers[0].frequency.file: ../outside.csv is not inside the run folder"),
    (lambda s: s["controllers"][0]["frequency"].update(reason="why"),
     "controllers[0].frequency: expected a file of responses, or a reason (not both)"),
    (lambda s: s["controllers"][0]["frequency"]["loops"][0].update(bandwidth="wide"),
     "controllers[0].frequency.loops[0].bandwidth: expected a finite number"),
])
def test_a_malformed_margins_record_is_one_line_naming_it(runs, tmp_path: Path, capsys,
                                                          change, message) -> None:
    run = tmp_path / "run"
    shutil.copytree(runs["linear"], run)
    data = summary(run)
    change(data)
    (run / "summary.json").write_text(json.dumps(data))
    assert main(["report", str(run)]) == 2
    assert capsys.readouterr().err.strip() == f"error: {run / 'summary.json'}: {message}"


def test_a_torn_frequency_file_is_one_line_naming_it(runs, tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    shutil.copytree(runs["linear"], run)
    file = run / "frequency" / "linear-third-order-zn.csv"
    file.write_text("\n".join(file.read_text().splitlines()[:2]) + "\npid,1e-3,0.5\n")
    assert main(["report", str(run)]) == 2
    assert capsys.readouterr().err.strip() == (f"error: {file}: line 3: expected a loop and "
                                               "6 numbers")


def test_compare_lists_both_controllers_margins(runs) -> None:
    markdown = (runs["compare"] / "report.md").read_text()
    assert "| Loop | Quantity | P 2 | P -2 |" in markdown
    (m,) = summary(runs["stable"])["controllers"][0]["frequency"]["loops"]
    for label, key in (("Phase margin (°)", "phase_margin_deg"), ("Disk margin α", "disk_margin"),
                       ("Ms = max \\|S\\|", "peak_sensitivity")):
        assert (f"| p | {label} | {format_value(m[key])} | undefined (closed loop unstable) |"
                in markdown)


def test_the_report_draws_each_loops_bode_and_nyquist_figures(runs) -> None:
    assert margin_figures(runs["stable"], runs["unstable"]) == ["bode_p.png", "nyquist_p.png"]
    for run in (runs["stable"], runs["compare"]):
        markdown = (run / "report.md").read_text()
        for name in ("bode_p.png", "nyquist_p.png"):
            assert (run / "figures" / name).stat().st_size > 10_000
            assert f"(figures/{name})" in markdown
    comparison = compare_runs([runs["linear"], runs["linear"]])
    for draw in (plots.bode, plots.nyquist):
        figure = draw(comparison, "pid")
        renderer = figure.canvas.get_renderer()
        figure.draw(renderer)
        points = data_points(figure)
        (legend,) = figure.legends
        box = legend.get_window_extent(renderer)
        assert len(points) > 0 and not any(box.contains(*p) for p in points)
        assert texts_outside(figure, renderer) == []


def test_a_fuzzy_loop_has_no_margins(tmp_path: Path) -> None:
    problem = build(load(FLC))
    outcome = SimpleNamespace(problem=problem, values=problem.values)
    record = write_frequency(outcome, tmp_path / "frequency", "flc", tmp_path)
    assert record.reason == "not available: fuzzy loop" and record.loops == ()
    assert record.file is None and not (tmp_path / "frequency").exists()


def test_compare_sets_the_baselines_the_papers_and_the_tuned_margins_side_by_side(
        runs, tmp_path: Path) -> None:
    spec = linear_spec(tmp_path)
    tuned = tmp_path / "tuned"
    assert main(["tune", str(spec), "--out", str(tuned), "--skip-check", "--quiet"]) in (0, 1)
    out = tmp_path / "compare"
    assert main(["compare", str(tuned), str(runs["linear"]), "--out", str(out)]) == 0
    markdown = (out / "report.md").read_text()
    recorded = summary(tuned)["controllers"]
    # the designed baselines, the paper's Ziegler-Nichols gains (evaluated twice: one
    # column), then the tuned controller
    labels = [c["label"] for c in recorded]
    assert labels == ["ZN (ultimate gain)", "convex (Ms 1.4, Mt 1.4)", "Ziegler-Nichols",
                      "tuned"]
    header = "| Loop | Quantity | ZN (ultimate gain) | convex (Ms 1.4, Mt 1.4) | " \
             "Ziegler-Nichols = linear_third_order_zn | tuned |"
    assert header in markdown
    row = next(line for line in markdown.splitlines()
               if line.startswith("| pid | Phase margin (°) |"))
    cells = [cell.strip() for cell in row.strip("|").split("|")][2:]
    for cell, c in zip(cells, recorded, strict=True):
        loops = c["frequency"]["loops"]
        assert cell == (format_value(loops[0]["phase_margin_deg"]) if loops
                        else c["frequency"]["reason"])


def test_the_specs_peak_bounds_are_drawn_beside_the_curves(tmp_path: Path) -> None:
    """|S|'s bound as a line at 20 log10(Ms) dB, and the circle of radius 1/Ms around -1."""
    from tuner.report import plots

    result = tuner.evaluate(ROOT / "configs" / "linear_third_order_margins.yaml",
                            {"pid.kp": 1.0, "pid.ki": 0.4, "pid.kd": 1.0}, out=tmp_path / "r")
    comparison = compare_runs([result.run_dir])
    assert plots._frequency_bound(comparison, "pid", "sensitivity_peak.max") == 1.6
    assert plots._frequency_bound(comparison, "pid", "complementary_peak.max") is None
    bode = plots.bode(comparison, "pid")
    peaks = bode.axes[2]
    assert any(np.allclose(line.get_ydata(), 20 * math.log10(1.6)) for line in peaks.lines)
    nyquist = plots.nyquist(comparison, "pid").axes[0]
    circle = -1.0 + np.exp(1j * np.linspace(0.0, 2 * np.pi, 361)) / 1.6
    assert any(len(line.get_xdata()) == circle.size and line.get_color() == "black"
               and np.allclose(line.get_xdata(), circle.real) for line in nyquist.lines)
