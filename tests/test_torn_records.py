"""A run folder is untrusted input to ``tuner report`` and ``tuner compare``: torn or
garbage records give one line naming the file and exit 2, never a traceback; a torn last
line of ``history.jsonl`` (the journal is append-only) is left out, and the report says so."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from support import ThirdOrder
from hypothesis import HealthCheck, given, settings, strategies as st

from tuner import plants
from tuner.registry import Entry
from tuner.cli import main

PLANT = Entry(f"{ThirdOrder.__module__}:ThirdOrder")
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
#: What the report reads; the rest of a run folder (gains, checkpoint, the report) it does not.
READ = ("summary.json", "spec.yaml", "history.jsonl", "metrics.csv")
REPLACEMENTS = (None, True, -1, 0, 1e299, -1e299, 1e308, "x", "../../outside", [], {}, [1],
                {"a": 1})


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A small real tuning run: one PID loop on 1/(s+1)^3, two scenarios, a history."""
    folder = tmp_path_factory.mktemp("base")
    spec = {"plant": {"id": "third-order"}, "simulation": {"dt": 0.05},
            "controller": {"dt": 0.05, "mixing": {"u": {"out": 1}},
                           "loops": [{"name": "out", "measure": "y", "ki": 0.2, "kd": 0.0,
                                      "kp": {"bounds": [0.1, 5.0]}}]},
            "scenarios": [{"name": name, "duration": 3,
                           "references": {"y": {"type": "step", "at": 0, "value": 1.0}},
                           "specs": {"y": {"overshoot": 20}, "u": {"saturation_time": 1}}}
                          for name in ("step", "again")],
            "objective": {"cost": [{"metric": "itae", "signal": "y", "weight": 1.0}]},
            "optimiser": {"name": "cmaes", "budget": 24, "options": {"popsize": 8}}}
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(plants.PLANTS, "third-order", PLANT)
        assert main(["tune", str(path), "--out", str(folder / "run"), "--skip-check",
                     "--quiet"]) in (0, 1)
    yield folder / "run"


@pytest.fixture(scope="module")
def fuzzy_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short tuning run of the fuzzy config (every fuzzy record), checked by ``tuner
    robust`` on 2 sampled plants (robust.json)."""
    folder = tmp_path_factory.mktemp("fuzzy")
    spec = yaml.safe_load((CONFIGS / "balancing_robot_flc.yaml").read_text())
    for scenario in spec["scenarios"]:
        scenario["duration"] = 1
    spec["optimiser"] = {"name": "cmaes", "budget": 8, "options": {"popsize": 4}}
    for key in ("compare", "baselines"):
        spec.pop(key, None)
    for key in ("spec", "gains"):
        spec["baseline"][key] = str(CONFIGS / spec["baseline"][key])
    spec["uncertainty"] = yaml.safe_load(
        (CONFIGS / "balancing_robot_pid_robust.yaml").read_text())["uncertainty"]
    path = folder / "flc.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    out = folder / "run"
    assert main(["tune", str(path), "--out", str(out), "--skip-check", "--quiet"]) in (0, 1)
    assert main(["robust", str(out), "--samples", "2"]) in (0, 1)
    return out


def read_files(run: Path) -> list[str]:
    """The records of ``run`` that the report reads."""
    robust = ["robust.json"] if (run / "robust.json").is_file() else []
    frequency = sorted(f"frequency/{p.name}" for p in (run / "frequency").glob("*.csv"))
    return [*READ, *robust, *sorted(f"traces/{p.name}" for p in (run / "traces").iterdir()),
            *frequency]


def report(run: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """``tuner report RUN``'s exit status and stderr, from a run without its report."""
    for name in ("report.md", "report.html"):
        (run / name).unlink(missing_ok=True)
    capsys.readouterr()
    status = main(["report", str(run)])
    return status, capsys.readouterr().err


def assert_one_line(err: str, run: Path, names: tuple[str, ...]) -> None:
    """One line ``error: <a file of the run, one of names>: message``, short."""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("error: "), err
    assert any(f"{run / name}:" in err for name in names), err
    assert len(err) <= len(f"error: {run}/") + 200, err


def json_paths(value: object, prefix: tuple = ()) -> Iterator[tuple]:
    """Every place inside a JSON document, as the keys and indices that reach it."""
    if prefix:
        yield prefix
    items = value.items() if isinstance(value, dict) else (
        enumerate(value) if isinstance(value, list) else ())
    for key, inner in items:
        yield from json_paths(inner, (*prefix, key))


def mutated(text: str, data: st.DataObject, name: str) -> str | None:
    """``text`` torn, with garbage, or (JSON, CSV) with a value of another shape; None:
    the file is deleted."""
    kind = data.draw(st.sampled_from(["truncate", "garbage", "delete", "value"]), "kind")
    if kind == "delete":
        return None
    if kind == "truncate":
        return text[:data.draw(st.integers(0, max(len(text) - 1, 0)), "cut")]
    if kind == "garbage":
        at = data.draw(st.integers(0, len(text)), "at")
        junk = data.draw(st.text(max_size=12), "junk")
        return text[:at] + junk + text[at + data.draw(st.integers(0, 12), "span"):]
    if name.endswith(".json"):
        document = json.loads(text)
        path = data.draw(st.sampled_from(list(json_paths(document))), "path")
        *inside, last = path
        parent = document
        for key in inside:
            parent = parent[key]
        if data.draw(st.booleans(), "drop") and isinstance(parent, dict):
            del parent[last]
        else:
            parent[last] = data.draw(st.sampled_from(REPLACEMENTS), "value")
        return json.dumps(document)
    lines = text.splitlines()
    row = data.draw(st.integers(0, len(lines) - 1), "row")
    cells = lines[row].split(",")
    cells[data.draw(st.integers(0, len(cells) - 1), "cell")] = data.draw(
        st.sampled_from(["abc", "", "1e999", "1.7e308", "-1e299", '"', "1;2", "x,y"]),
        "cell value")
    lines[row] = ",".join(cells)
    return "\n".join(lines) + "\n"


def check_a_mutation(run: Path, capsys: pytest.CaptureFixture[str],
                     data: st.DataObject) -> None:
    """Mutate one record of a copy of ``run``: its report is written, or the error is one
    line naming that record (or, for summary.json, a record it names)."""
    folder = Path(tempfile.mkdtemp())
    try:
        copy = folder / "run"
        shutil.copytree(run, copy)
        name = data.draw(st.sampled_from(read_files(run)), "file")
        text = mutated((copy / name).read_text(), data, name)
        if text is None:
            (copy / name).unlink()
        else:
            (copy / name).write_text(text)
        status, err = report(copy, capsys)
        if status == 0:
            assert err == "" and (copy / "report.html").is_file()
        else:
            assert status == 2
            # a changed summary.json may point elsewhere: a trace file then is the one named
            names = (name,) + (tuple(read_files(run)) if name == "summary.json" else ())
            assert_one_line(err, copy, names)
    finally:
        shutil.rmtree(folder)


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_records_give_a_report_or_one_line_naming_the_file(
        run: Path, capsys: pytest.CaptureFixture[str], data: st.DataObject) -> None:
    check_a_mutation(run, capsys, data)


@pytest.mark.slow
@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_fuzzy_and_robust_records_too(
        fuzzy_run: Path, capsys: pytest.CaptureFixture[str], data: st.DataObject) -> None:
    check_a_mutation(fuzzy_run, capsys, data)


@pytest.mark.parametrize("cut", [1, 10, -2])
def test_a_torn_last_history_line_is_left_out_and_said(run: Path, tmp_path: Path, capsys,
                                                       cut: int) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    lines = (copy / "history.jsonl").read_text().splitlines()
    (copy / "history.jsonl").write_text("\n".join(lines[:-1] + [lines[-1][:cut]]))
    status, err = report(copy, capsys)
    assert (status, err) == (0, "")
    markdown = (copy / "report.md").read_text()
    assert "history.jsonl` was torn" in markdown
    assert "](figures/convergence.png)" in markdown  # the lines before it still draw


def test_a_torn_line_before_the_last_is_an_error(run: Path, tmp_path: Path, capsys) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    lines = (copy / "history.jsonl").read_text().splitlines()
    lines[0] = lines[0][:5]
    (copy / "history.jsonl").write_text("\n".join(lines) + "\n")
    status, err = report(copy, capsys)
    assert status == 2 and err == f"error: {copy / 'history.jsonl'}: line 1: not a JSON object\n"


@pytest.mark.parametrize("file, change, message", [
    ("summary.json", lambda s: s[: len(s) // 2], "not valid JSON (line"),
    ("summary.json", lambda s: json.dumps({**json.loads(s), "scenarios": "x"}),
     "scenarios: expected a list"),
    ("summary.json", lambda s: json.dumps({**json.loads(s), "controllers": []}),
     "controllers: expected a non-empty list"),
    ("summary.json", lambda s: s.replace('"traces/tuned_step.csv"', '"../../../etc/passwd"'),
     "controllers[0].traces: ../../../etc/passwd is not inside the run folder"),
    ("spec.yaml", lambda s: "description: [", "not valid YAML"),
    ("spec.yaml", lambda s: "- a list\n", "expected an object"),
    ("metrics.csv", lambda s: s.replace("\n", "\nx,y\n", 1), "line 2: expected 5 fields"),
    ("traces/tuned_step.csv", lambda s: s.replace("0", "zero"), "expected rows of numbers"),
    ("traces/tuned_step.csv", lambda s: s.split("\n", 1)[0] + "\n", "at least one row"),
])
def test_a_malformed_record_is_named_with_what_is_wrong(run: Path, tmp_path: Path, capsys,
                                                        file: str, change, message) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    (copy / file).write_text(change((copy / file).read_text()))
    status, err = report(copy, capsys)
    assert status == 2 and err.startswith(f"error: {copy / file}: ") and message in err, err


def test_a_missing_record_is_named(run: Path, tmp_path: Path, capsys) -> None:
    for name in read_files(run):
        copy = tmp_path / name.replace("/", "_")
        shutil.copytree(run, copy)
        (copy / name).unlink()
        status, err = report(copy, capsys)
        if name == "history.jsonl":  # a run evaluated, not searched, has none
            assert (status, err) == (0, "")
        else:
            assert (status, err) == (2, f"error: {copy / name}: missing\n")


def test_a_report_that_cannot_be_written_is_one_line(run: Path, tmp_path: Path, capsys) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    shutil.rmtree(copy / "figures")
    (copy / "figures").write_text("a file where the figures' folder goes")
    status, err = report(copy, capsys)
    assert (status, err) == (2, f"error: {copy / 'figures'}: cannot write: File exists\n")
