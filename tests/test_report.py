"""Reports from run records: report.md, a self-contained report.html, compare, progress."""

from __future__ import annotations

import base64
import csv
import io
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import support
from tuner.cli import main
from tuner.progress import Progress

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
FLC = ROOT / "configs" / "nasir2011_flc.yaml"
FLC_GAINS = ROOT / "configs" / "gains" / "nasir2011_flc_baseline.yaml"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
TABLE_II = [["NB", "NM", "NS", "NS", "PS", "PM", "PB"],  # rows de NB..PB, columns e NB..PB
            [None, "NM", "NS", "NS", "PS", "PM", None],
            [None, None, "NS", "NS", "PS", None, None],
            ["NB", "NM", "NS", "ZE", "PS", "PM", "PB"],
            [None, None, "NS", "PS", "PS", None, None],
            [None, "NM", "NS", "PS", "PS", None, None],
            ["NB", "NM", "NS", "PS", "PS", None, "PM"]]
LABELS = ["NB", "NM", "NS", "ZE", "PS", "PM", "PB"]


def small_spec(folder: Path, seed: int = 1) -> Path:
    """The main config shortened: 3 s scenarios, 32 simulations."""
    return support.small_spec(folder, f"spec{seed}.yaml", seed=seed,
                              optimiser={"name": "cmaes", "budget": 32,
                                         "options": {"popsize": 16}})


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two short tuning runs of the same spec with different seeds."""
    folder = tmp_path_factory.mktemp("runs")
    out = []
    for seed in (1, 2):
        run = folder / f"run{seed}"
        main(["tune", str(small_spec(folder, seed)), "--out", str(run), "--skip-check",
              "--quiet"])
        out.append(run)
    return out[0], out[1]


def images(page: str) -> list[Image.Image]:
    """Every image of an HTML page, decoded from its base64 data URI."""
    sources = re.findall(r'<img [^>]*src="([^"]*)"', page)
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    return [Image.open(io.BytesIO(base64.b64decode(s.split(",", 1)[1]))) for s in sources]


def test_tune_writes_a_self_contained_report_with_its_figures(runs) -> None:
    run, _ = runs
    page = (run / "report.html").read_text()
    pictures = images(page)
    # two scenarios and the convergence plot (and the loops' margins, with a stable
    # controller), each a real picture with ink on it
    assert len(pictures) == 3 + len(support.margin_figures(run))
    for picture in pictures:
        assert picture.format == "PNG" and min(picture.size) > 200
        assert np.asarray(picture.convert("L")).std() > 10
    assert not re.search(r'(src|href)="(?!data:|#)', page)  # no external resource
    assert "http://" not in page and "https://" not in page
    names = sorted(p.name for p in (run / "figures").iterdir())
    assert names == sorted(["convergence.png", "responses_recover.png", "responses_step.png"]
                           + support.margin_figures(run))
    markdown = (run / "report.md").read_text()
    for name in names:
        assert f"(figures/{name})" in markdown


def test_report_tables_hold_the_recorded_metrics(runs) -> None:
    run, _ = runs
    summary = json.loads((run / "summary.json").read_text())
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    tuned = summary["controllers"][-1]
    recorded = {(r["scenario"], r["signal"], r["metric"]): float(r["value"])
                for r in rows if r["controller"] == "tuned"}
    for scenario, signals in tuned["metrics"].items():
        for signal, metrics in signals.items():
            for metric, value in metrics.items():
                exact = recorded[(scenario, signal, metric)]
                assert (value is None and not math.isfinite(exact)) or value == exact
    page = (run / "report.html").read_text()
    rise = tuned["metrics"]["step"]["x"]["rise_time"]
    assert f"{rise:.4g}" in page
    constraint = tuned["constraints"][0]
    margin = constraint["bound"] - constraint["value"]
    assert f"({margin:+.3g})" in (run / "report.md").read_text()


def test_report_reads_only_the_records(runs, tmp_path: Path, monkeypatch) -> None:
    run, _ = runs
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    for name in ("report.md", "report.html", "input.yaml"):
        (copy / name).unlink()
    shutil.rmtree(copy / "figures")

    def no_simulation(*args, **kwargs):
        raise AssertionError("the report simulated")

    monkeypatch.setattr("tuner.problem.problem.Problem.simulate", no_simulation)
    assert main(["report", str(copy)]) == 0
    again = (copy / "report.md").read_text()
    assert again == (run / "report.md").read_text()
    assert len(images((copy / "report.html").read_text())) == 3 + len(
        support.margin_figures(run))


def test_tables_write_no_signed_zero() -> None:
    from tuner.report.pages import format_value

    assert [format_value(v) for v in (-0.0, 0.0, -1e-20, 2.5, math.inf)] == [
        "0", "0", "-1e-20", "2.5", "∞"]


def test_compare_sets_runs_side_by_side(runs, tmp_path: Path) -> None:
    first, second = runs
    out = tmp_path / "cmp"
    assert main(["compare", str(first), str(second), "--out", str(out)]) == 0
    markdown = (out / "report.md").read_text()
    # the shared baseline once, the two tuned controllers told apart by their runs
    assert (f"| Specification | Bound | paper (Ziegler-Nichols) | tuned ({first.name}) | "
            f"tuned ({second.name}) |") in markdown
    page = (out / "report.html").read_text()
    assert len(images(page)) == 3 + len(support.margin_figures(first, second))
    assert markdown.count("- Run id:") == 2
    # runs of one spec are told apart by their folders in the contents, too
    contents = re.findall(r"<li><a href=\"#[^\"]*\">(.*?)</a></li>", page)
    assert len(contents) == len(set(contents))
    assert f"Linear stability of the tuned controller ({second.name})" in contents


def relabel(run: Path, copy: Path, old: str, new: str, nudge: float = 0.0) -> Path:
    """A copy of a run whose controller ``old`` is recorded as ``new``, its first
    parameter scaled by ``1 + nudge``."""
    shutil.copytree(run, copy)
    summary = json.loads((copy / "summary.json").read_text())
    entry = next(c for c in summary["controllers"] if c["label"] == old)
    entry["label"] = new
    first = next(iter(entry["parameters"]))
    entry["parameters"][first] *= 1 + nudge
    (copy / "summary.json").write_text(json.dumps(summary))
    rows = list(csv.reader((copy / "metrics.csv").open()))
    with (copy / "metrics.csv").open("w", newline="") as handle:
        csv.writer(handle).writerows([new if row[0] == old else row[0], *row[1:]]
                                     for row in rows)
    return copy


@pytest.mark.parametrize("nudge, columns", [(0.0, 2), (1e-14, 2), (1e-9, 3)])
def test_a_controller_is_one_column_whatever_its_labels(runs, tmp_path: Path, nudge: float,
                                                         columns: int) -> None:
    first, _ = runs
    other = relabel(first, tmp_path / "other", "tuned", "tuned PID", nudge)
    out = tmp_path / "cmp"
    assert main(["compare", str(first), str(other), "--out", str(out)]) == 0
    markdown = (out / "report.md").read_text()
    header = next(line for line in markdown.splitlines() if line.startswith("| Specification"))
    labels = [cell.strip() for cell in header.strip("|").split("|")][2:]
    assert len(labels) == columns
    # the shared baseline once; the tuned one once with both labels, unless it differs
    assert labels[:1] == ["paper (Ziegler-Nichols)"]
    assert labels[1:] == (["tuned = tuned PID"] if columns == 2 else ["tuned", "tuned PID"])
    page = (out / "report.html").read_text()
    assert re.findall(r"<tr>(<th>Specification</th>.*?)</tr>", page)[0].count("<th>") == 2 + columns


def test_the_same_gains_on_another_loop_structure_are_another_controller(
        runs, tmp_path: Path) -> None:
    first, _ = runs
    other = relabel(first, tmp_path / "other", "tuned", "tuned PID", 0.0)
    summary = json.loads((other / "summary.json").read_text())
    entry = next(c for c in summary["controllers"] if c["label"] == "tuned PID")
    loop = next(iter(entry["loops"].values()))
    assert loop["type"] == "pid" and loop["derivative_filter"] > 0
    loop["derivative_filter"] *= 2          # the same gains, a slower derivative filter
    (other / "summary.json").write_text(json.dumps(summary))
    out = tmp_path / "cmp"
    assert main(["compare", str(first), str(other), "--out", str(out)]) == 0
    header = next(line for line in (out / "report.md").read_text().splitlines()
                  if line.startswith("| Specification"))
    assert [c.strip() for c in header.strip("|").split("|")][2:] == [
        "paper (Ziegler-Nichols)", "tuned", "tuned PID"]


def test_compare_rejects_other_scenarios_and_non_runs(runs, tmp_path: Path, capsys) -> None:
    first, _ = runs
    other = tmp_path / "other"
    shutil.copytree(first, other)
    summary = json.loads((other / "summary.json").read_text())
    summary["scenarios"] = summary["scenarios"][:1]
    (other / "summary.json").write_text(json.dumps(summary))
    capsys.readouterr()
    assert main(["compare", str(first), str(other), "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"error: {other}: expected the same scenarios as {first}, in order: recover, step")
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_fuzzy_records_hold_the_papers_sets_and_table_ii(tmp_path: Path) -> None:
    out = tmp_path / "flc"
    main(["evaluate", str(FLC), "--gains", str(FLC_GAINS), "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    fuzzy = summary["controllers"][0]["fuzzy"]
    assert sorted(fuzzy) == ["position", "tilt", "yaw"]
    centres = np.linspace(-1, 1, 7)  # evenly spaced sets, shoulders at the ends
    for loop in fuzzy.values():
        for var in ("e", "de", "out"):
            v = loop["variables"][var]
            a, b, c = (np.array(row) for row in v["parameters"])
            assert v["shape"] == "triangle" and v["labels"] == LABELS
            np.testing.assert_allclose(b, centres, atol=1e-12)
            np.testing.assert_allclose(a[1:], centres[:-1], atol=1e-12)
            np.testing.assert_allclose(c[:-1], centres[1:], atol=1e-12)
            assert v["open_left"] == [True] + [False] * 6
            assert v["open_right"] == [False] * 6 + [True]
        # rules[i][j] is set i of e, j of de: the transpose of the table as printed
        table = [[LABELS[k] if k >= 0 else None for k in row] for row in loop["rules"]]
        assert [list(col) for col in zip(*table)] == TABLE_II
    assert summary["search_start"] is None  # evaluated, not searched
    names = sorted(p.name for p in (out / "figures").iterdir())
    assert names == ["responses_recover.png", "responses_step.png"] + sorted(
        f"{kind}_{loop}.png" for kind in ("rules", "sets") for loop in fuzzy)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_headless_chromium_shows_every_plot(runs, tmp_path: Path) -> None:
    run, _ = runs
    page = (run / "report.html").read_text()
    # a copy that writes, once loaded, how each image decoded into the page
    probe = ("<script>window.addEventListener('load', () => { document.body.dataset.images ="
             " [...document.images].map(i => i.complete && i.naturalWidth > 0 &&"
             " i.getBoundingClientRect().height > 0 ? 'ok' : 'broken').join(','); });"
             "</script>")
    probed = tmp_path / "probed.html"
    # the page's policy forbids scripts: the probed copy drops it
    unguarded, policies = re.subn(r'<meta http-equiv="Content-Security-Policy"[^>]*>', "", page)
    assert policies == 1
    probed.write_text(unguarded.replace("</body>", probe + "</body>"))
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
             "--virtual-time-budget=5000"]
    dom = subprocess.run(flags + ["--dump-dom", probed.as_uri()], capture_output=True,
                         text=True, timeout=120).stdout
    assert re.search(r'data-images="([^"]*)"', dom).group(1) == "ok,ok,ok"
    shot = tmp_path / "shot.png"
    subprocess.run(flags + ["--window-size=1200,1600", f"--screenshot={shot}",
                            (run / "report.html").as_uri()], capture_output=True, timeout=120)
    pixels = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    coloured = np.abs(pixels - pixels.mean(axis=2, keepdims=True)).max(axis=2) > 60
    assert coloured.mean() > 0.001  # plot lines in colour, not a blank or grey page


@pytest.mark.slow
@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_every_shipped_config_produces_a_report(config: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    status = main(["tune", str(config), "--budget", "8", "--skip-check", "--force",
                   "--quiet", "--out", str(out)])
    assert status in (0, 1)
    page = (out / "report.html").read_text()
    pictures = images(page)
    summary = json.loads((out / "summary.json").read_text())
    fuzzy = {loop for c in summary["controllers"] for loop in c["fuzzy"]}
    searched = (out / "history.jsonl").is_file()  # a whole generation ran
    # the double pendulum's seven scenarios of nine signals make a long report: a
    # summary figure per scenario too
    long = "<details>" in page
    assert long == config.stem.startswith("double_pendulum")
    # a figure per scenario, the convergence, and the sets and rules of each fuzzy loop
    assert len(pictures) == ((1 + long) * len(summary["scenarios"]) + searched + 2 * len(fuzzy)
                             + len(support.margin_figures(out)))
    assert all(np.asarray(p.convert("L")).std() > 10 for p in pictures)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_draws_one_line_on_a_terminal_only() -> None:
    screen = _Terminal()
    progress = Progress(100, stream=screen)
    progress.update(50, 1.5e7, False)
    progress.update(100, 12.5, True)
    progress.close()
    first, second = screen.getvalue().split("\r")[1:]
    assert "50/100 simulations" in first and "infeasible" in first
    assert second.startswith("  [" + "#" * 24 + "] 100/100") and second.endswith("\n")
    assert "best loss 12.5  feasible" in second and len(second) == len(first) + 1
    for quiet, stream in ((True, _Terminal()), (False, io.StringIO())):
        silent = Progress(100, quiet=quiet, stream=stream)
        silent.update(10, 1.0, True)
        silent.close()
        assert stream.getvalue() == ""


def test_tune_is_silent_on_stderr_when_it_is_not_a_terminal(tmp_path: Path) -> None:
    spec = small_spec(tmp_path)
    result = subprocess.run([sys.executable, "-m", "tuner", "tune", str(spec), "--out",
                             str(tmp_path / "run"), "--skip-check", "--budget", "16"],
                            capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode in (0, 1)
    assert result.stderr == ""
    assert "\r" not in result.stdout


def test_the_robustness_report_sets_names_and_labels_literally() -> None:
    from types import SimpleNamespace

    from tuner.commands.robust import RobustResult, _blocks
    from tuner.objectives.specs import Assessment, Constraint
    from tuner.report.document import markdown
    from tuner.report.html import html_page

    name, label, parameter = "**spec**", "`tuned` *x*", "m_*p*"
    constraint = Constraint(scenario="s*1*", signal="y", metric="overshoot", bound=5.0)
    assessment = SimpleNamespace(feasible=np.array([True, False]), fell=np.array([False, True]),
                                 passed=np.array([[True], [False]]),
                                 values=np.array([[1.0], [9.0]]), constraints=[constraint])
    assessment.relative_margins = lambda: Assessment.relative_margins(assessment)
    spec = SimpleNamespace(name=name, seed=3, uncertainty=SimpleNamespace(parameters={
        parameter: SimpleNamespace(kind="uniform", a=0.5, b=1.5)}))
    blocks = [b for b in _blocks(spec, [RobustResult(label, assessment)],
                                 {parameter: np.array([0.7, 1.2])}) if not hasattr(b, "draw")]
    page = html_page(blocks, {})
    for text in (name, label, parameter, "s*1*.y.overshoot"):
        assert text in page  # as it is: no mark opened or closed
    assert "<strong>" not in page and "<em>" not in page
    text = markdown(blocks)
    assert "# \\*\\*spec\\*\\*: robustness" in text and "\\`tuned\\` \\*x\\*" in text
