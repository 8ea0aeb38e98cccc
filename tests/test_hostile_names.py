"""Names from a spec or a record (scenarios, labels, spec names, descriptions) never steer
a file outside its run folder, never overwrite each other's files, and show in the report
as plain text: no markup, no script, no request.

The loader restricts names too; these tests build the records with hostile names
directly, past it, to test the second wall.
"""

from __future__ import annotations

import csv
import dataclasses
import html.parser
import json
import http.server
import os
import re
import shutil
import subprocess
import threading
import unicodedata
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from support import ThirdOrder, margin_figures
from hypothesis import given, strategies as st

from tuner import plants
from tuner.registry import Entry
from tuner.cli import main
from tuner.report.document import Bullets, Heading, Paragraph, Table, literal, markdown
from tuner.records.filenames import MAX_LENGTH, file_stems
from tuner.report.html import html_page
from tuner.problem.outcome import evaluate_outcome
from tuner.problem.build import build
from tuner.records.folder import new_run_dir
from tuner.report.pages import write_report
from tuner.spec import load
from tuner.commands.tune import write_records

PLANT = Entry(f"{ThirdOrder.__module__}:ThirdOrder")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DEPTH = 12  # folders between the tmp root and the run: a "../" name lands inside the root
SCRIPT = 'x"><script>alert(1)</script><b "'
SCENARIOS = ["../" * 10 + "any/folder/ESCAPED", "/abs/olute/path", "..\\..\\back\\slash",
             "nul\0byte", "a" * 300, "a" * 299 + "b", "Step", "step", SCRIPT, "..", ".", ""]
LABELS = ["tuned", "Tuned", "TUNED!", "../x (y)", "/etc/passwd", "<img src=x onerror=alert(1)>",
          "a|b", "**bold** `code` \\*", "line\nbreak", "\u202etxt.exe", "$\\frac{1}{$ mathtext"]
SIGNAL = "<b>y</b>|$\\frac{$"  # the plant's output y, renamed in the records (no comma: CSV)
ALLOWED_TAGS = {"html", "head", "meta", "title", "style", "body", "main", "nav", "h1", "h2",
                "h3", "p", "ul", "li", "a", "table", "thead", "tbody", "tr", "th", "td",
                "figure", "img", "figcaption", "strong", "em", "code", "span"}


def shown(text: str) -> str:
    """How a name shows in the report: control and format characters, line and paragraph
    separators as spaces."""
    return "".join(" " if unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp") else c
                   for c in text)


@given(st.lists(st.text(), max_size=8))
def test_file_stems_are_safe_bounded_and_distinct(names: list[str]) -> None:
    stems = file_stems(names)
    assert len(set(stems)) == len(stems) == len(names)
    for stem in stems:
        assert re.fullmatch(r"[a-z0-9]+(-[a-z0-9]+)*", stem), stem
        assert len(stem) <= MAX_LENGTH + 1 + len(str(len(names)))


def test_names_equal_but_for_case_or_punctuation_get_their_own_stems() -> None:
    assert file_stems(["Tuned", "tuned", "TUNED!", "step up", "step_up"]) == [
        "tuned", "tuned-2", "tuned-3", "step-up", "step-up-2"]
    long = file_stems(["a" * 300, "a" * 299 + "b"])
    assert long == ["a" * MAX_LENGTH, "a" * MAX_LENGTH + "-2"]
    assert file_stems(["..", ".", "", "/"]) == ["unnamed", "unnamed-2", "unnamed-3", "unnamed-4"]
    assert file_stems(["relay (Åström–Hägglund)"]) == ["relay-astrom-hagglund"]


@pytest.mark.parametrize("name", ["../../../escaped", "/abs/olute", "..", "", "a/../../b"])
def test_a_run_folder_stays_under_its_root(tmp_path: Path, name: str) -> None:
    root = tmp_path / "results"
    run = new_run_dir(root, name)
    assert run.parent == root and run.is_dir()
    assert [p for p in tmp_path.rglob("*")] == [root, run]


def hostile_run(root: Path, scenarios: list[str], labels: list[str],
                description: str) -> tuple[Path, list]:
    """A run at ``root/d0/.../run`` whose scenarios and controllers bear these names, each
    controller with its own gain (so each trace file tells whose it is)."""
    folder = root.joinpath(*(f"d{i}" for i in range(DEPTH)))
    folder.mkdir(parents=True)
    spec = {"plant": {"id": "third-order"}, "simulation": {"dt": 0.05},
            "controller": {"dt": 0.05, "loops": [{"name": "out", "measure": "y", "kp": 1.0,
                                                  "ki": 0.2, "kd": 0.0}],
                           "mixing": {"u": {"out": 1}}},
            "scenarios": [{"name": f"s{i}", "duration": 2,
                           "references": {"y": {"type": "step", "at": 0, "value": 1.0}},
                           "specs": {"y": {"overshoot": 50}}} for i in range(len(scenarios))]}
    (folder / "spec.yaml").write_text(yaml.safe_dump(spec))
    clean = load(folder / "spec.yaml")
    spec_named = dataclasses.replace(
        clean, name=SCRIPT, description=description,
        scenarios=tuple(dataclasses.replace(sc, name=n)
                        for sc, n in zip(clean.scenarios, scenarios)))
    problem = build(spec_named)
    outcomes = [evaluate_outcome(problem, {**problem.values, "out.kp": 0.5 + 0.1 * i}, label)
                for i, label in enumerate(labels)]
    run = folder / "run"
    write_records(spec_named, problem, run, outcomes, [SCRIPT], None, "")
    rename_signal(run, "y", SIGNAL)
    write_report([run], run)
    return run, outcomes


def rename_signal(run: Path, old: str, new: str) -> None:
    """Rename a signal in a run's records: summary.json, metrics.csv, the traces' headers."""
    summary = json.loads((run / "summary.json").read_text())
    for sc in summary["scenarios"]:
        for channel in sc["signals"]:
            channel["signal"] = new if channel["signal"] == old else channel["signal"]
    (run / "summary.json").write_text(json.dumps(summary))
    rows = list(csv.reader((run / "metrics.csv").open()))
    with (run / "metrics.csv").open("w", newline="") as handle:
        csv.writer(handle).writerows([*row[:2], new if row[2] == old else row[2], *row[3:]]
                                     for row in rows)
    for trace in (run / "traces").iterdir():
        header, rest = trace.read_text().split("\n", 1)
        trace.write_text(",".join(new if n == old else n for n in header.split(",")) + "\n"
                         + rest)


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Path, list]]:
    root = tmp_path_factory.mktemp("root")
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(plants.PLANTS, "third-order", PLANT)
        run, outcomes = hostile_run(root, SCENARIOS, LABELS, f"{SCRIPT}\n# heading\n- item")
    yield root, run, outcomes


def test_every_file_lands_in_the_run_folder_and_none_is_overwritten(hostile) -> None:
    root, run, outcomes = hostile
    written = [Path(folder, name) for folder, _, names in os.walk(root) for name in names]
    outside = [p for p in written if run not in p.parents and p.name != "spec.yaml"]
    assert outside == []
    assert len([p for p in written if p.parent == run.parent]) == 1  # the spec beside it
    traces = sorted((run / "traces").iterdir())
    figures = sorted((run / "figures").iterdir())
    frequency = sorted((run / "frequency").iterdir())
    assert len(traces) == len(LABELS) * len(SCENARIOS)
    assert len(frequency) == len(LABELS)  # each controller's loop responses
    # a response figure per scenario, a Bode and a Nyquist figure per loop
    assert len(figures) == len(SCENARIOS) + len(margin_figures(run))
    for path in traces + figures + frequency:
        assert re.fullmatch(r"[a-z0-9_-]+\.(csv|png)", path.name) and len(path.name) < 100
    # each trace file holds its own controller's input, so none overwrote another
    summary = json.loads((run / "summary.json").read_text())
    for outcome, entry in zip(outcomes, summary["controllers"]):
        k = outcome.trace.u.shape[0] // len(SCENARIOS)
        for s, name in enumerate(SCENARIOS):
            file = run / entry["traces"][name]
            column = file.read_text().split("\n", 1)[0].split(",").index("u")
            data = np.loadtxt(file, delimiter=",", skiprows=1, ndmin=2)
            u = outcome.trace.u[s * k, :data.shape[0], 0]
            np.testing.assert_allclose(data[:, column], u, rtol=1e-8, atol=1e-12)


def test_the_records_of_hostile_names_read_back_into_a_report(hostile, tmp_path) -> None:
    _, run, _ = hostile
    assert main(["report", str(run), "--out", str(tmp_path / "again")]) == 0
    assert main(["compare", str(run), str(run), "--out", str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "again" / "report.md").read_text() == (run / "report.md").read_text()


class Page(html.parser.HTMLParser):
    """An HTML page's tags (with their attributes) and its text."""

    def __init__(self, page: str) -> None:
        super().__init__()
        self.tags: list[tuple[str, list[tuple[str, str | None]]]] = []
        self.text: list[str] = []
        self.feed(page)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, attrs))

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def assert_inert(page: str, names: list[str]) -> None:
    """Only the report's own tags and attributes, and every name shown as text."""
    parsed = Page(page)
    assert {tag for tag, _ in parsed.tags} <= ALLOWED_TAGS
    attributes = {name for _, attrs in parsed.tags for name, _ in attrs}
    assert attributes <= {"lang", "charset", "http-equiv", "content", "id", "href", "class",
                          "alt", "src"}
    for tag, attrs in parsed.tags:
        for name, value in attrs:
            if name in ("href", "src"):
                assert value.startswith(("#", "data:image/png;base64,")), (tag, value)
    text = "".join(parsed.text)
    for name in names:
        assert shown(name) in text, name


def test_the_page_escapes_hostile_names_in_text_and_attributes(hostile) -> None:
    _, run, _ = hostile
    page = (run / "report.html").read_text()
    assert_inert(page, [n for n in SCENARIOS if n] + LABELS + [SIGNAL])
    assert "<script" not in page and 'id="x"' not in page
    ids = re.findall(r' id="([^"]*)"', page)
    assert len(ids) == len(set(ids)) and all(re.fullmatch(r"[a-z0-9_-]+", i) for i in ids)
    assert re.search(r"<meta http-equiv=\"Content-Security-Policy\" content=\"default-src "
                     r"&#x27;none&#x27;; img-src data:; style-src &#x27;unsafe-inline&#x27;\">",
                     page)


def test_html_and_markdown_set_marks_only_where_the_report_does() -> None:
    names = [SCRIPT, "**bold**", "`tick` ``two``", "a|b|c", "[link](http://x.org) ![i](y)",
             "<b>&amp;</b>", "# heading", "- item", "1. first", "_under_ score", "\\", "x\ny"]
    blocks = [Heading(1, literal(names[0])), Paragraph("**Mark.** " + literal(names[6])),
              Paragraph(literal(names[7])), Paragraph(literal(names[8]))]
    blocks += [Heading(2, f"Scenario `{literal(n)}`") for n in names]
    blocks += [Bullets(tuple(f"**{literal(n)}**: {literal(n)}" for n in names)),
               Table(("Name", *map(literal, names)), ((literal(names[3]), *map(literal, names)),))]
    page = html_page(blocks, {})
    assert_inert(page, names)
    # the contents list repeats each heading's code span
    assert page.count("<strong>") == 1 + len(names) and page.count("<code>") == 2 * len(names)
    assert page.count("<h2") == len(names)
    text = markdown(blocks)
    lines = text.splitlines()
    # the table keeps its columns: one unescaped | more than cells, on each of its rows
    for row in [line for line in lines if line.startswith("| ")]:
        assert len(re.findall(r"(?<!\\)\|", row)) == len(names) + 2
    # outside code spans (literal in Markdown), nothing left that Markdown reads as a
    # link, an image, raw HTML or an entity
    prose = re.sub(r"(?<![`\\])(`+)(?!`)(.*?)(?<!`)\1(?!`)", "", text)
    assert prose.count("## Scenario \n") == len(names)  # each code span closes on its line
    assert not re.search(r"(?<!\\)\]\(|(?<!\\)<[A-Za-z/!?]|(?<!\\)&[A-Za-z#]", prose)
    # the only headings and list items are the blocks'
    assert sum(line.startswith("#") for line in lines) == 1 + len(names)
    assert sum(line.startswith("- ") for line in lines) == len(names)
    assert "\\- item" in text and "1\\. first" in text and "\\_under\\_ score" in text
    assert "## Scenario ``` `tick` ``two`` ```\n" in text  # a fence longer than any inside


@given(st.text())
def test_any_text_set_literally_shows_as_it_is(text: str) -> None:
    blocks = [Heading(1, "title"), Paragraph(literal(text)), Table(("h",), ((literal(text),),))]
    parsed = Page(html_page(blocks, {}))
    assert {tag for tag, _ in parsed.tags} <= ALLOWED_TAGS - {"strong", "em", "code", "a"}
    assert shown(text).strip() in "".join(parsed.text)
    lines = markdown(blocks).split("\n")
    assert len(lines) == 8 and lines[0] == "# title"  # no line added or broken
    assert len(re.findall(r"(?<!\\)\|", lines[6])) == 2  # the cell stays one cell
    if shown(text).strip():
        assert lines[2] and not re.match(r"[-+>#\[*_`]|\d+[.)](\s|$)|\s", lines[2]), lines[2]


class Requests(http.server.BaseHTTPRequestHandler):
    """Answers every GET with 404 and records its path."""

    seen: list[str] = []

    def do_GET(self) -> None:  # noqa: N802 (the standard library's name)
        Requests.seen.append(self.path)
        self.send_error(404)

    def log_message(self, *args: object) -> None:
        pass


def chromium_dom(page: Path, profile: Path) -> str:
    """The DOM of ``page`` after Chromium loaded it and ran it for 5 s of virtual time."""
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--virtual-time-budget=5000", "--dump-dom"]
    return subprocess.run(flags + [page.as_uri()], capture_output=True, text=True,
                          timeout=120).stdout


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install "
                                             "chromium)")
def test_chromium_runs_no_script_and_requests_nothing(tmp_path: Path) -> None:
    """Names that would fetch from a local server (image, style, script, frame, refresh)
    if they were markup: the server sees no request from the report, while a page with
    the same names pasted in raw makes it see some (so the method can see a fetch)."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Requests)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    url = f"http://127.0.0.1:{server.server_address[1]}"
    payloads = [f'"><img src="{url}/img">', f"<script src='{url}/js'></script>",
                f'<link rel="stylesheet" href="{url}/css">', f"<iframe src={url}/frame>",
                f'<meta http-equiv="refresh" content="0;url={url}/refresh">',
                f"<style>@import '{url}/import';</style>", f"![x]({url}/md)"]
    try:
        with pytest.MonkeyPatch.context() as patch:
            patch.setitem(plants.PLANTS, "third-order", PLANT)
            run, _ = hostile_run(tmp_path / "root", payloads[:3], payloads[3:] + [SCRIPT],
                                 " ".join(payloads))
        dom = chromium_dom(run / "report.html", tmp_path / "profile")
        assert "Verdict" in dom  # it rendered
        parsed = Page(dom)
        assert "script" not in {tag for tag, _ in parsed.tags}
        assert {tag for tag, _ in parsed.tags} <= ALLOWED_TAGS
        assert url in "".join(parsed.text)  # the names are there, as text
        assert Requests.seen == []
        raw = tmp_path / "raw.html"
        raw.write_text("<!DOCTYPE html><html><body>" + "".join(payloads) + "</body></html>")
        chromium_dom(raw, tmp_path / "profile-raw")
        assert {"/img", "/js", "/css", "/frame"} <= set(Requests.seen)
    finally:
        server.shutdown()
