"""Property-based: mutated specs exit 2 with one line ``path: message``, never a traceback."""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from support import CONFIG, PAPER_GAINS, ROOT
from tuner.cli import main

# A dotted path into the YAML (``controller.loops[1].kp``, ``specs['a b']``), a
# command-line flag or a file, then ": " and the message.
# a bracketed key is quoted (any character, quotes escaped) or a plain index
_KEY = r"\[(?:'(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\"|[^\]]+)\]"
ERROR_LINE = re.compile(r"^error: (--?[a-z-]+|/\S+|(?:[^\s.:\[\]/-][^\s.:\[\]]*|" + _KEY + ")"
                        r"(?:" + _KEY + r"|\.[^\s.:\[\]]+)*): \S")


def base_specs() -> dict[str, dict[str, Any]]:
    """Valid specs that between them use every section the reader knows."""
    pid = yaml.safe_load(CONFIG.read_text())
    pid["baseline"]["gains"] = str(PAPER_GAINS)
    pid["plant"]["params"] = {"Mp": 1.2}
    pid["controller"]["loops"][1]["kd"] = {"bounds": [-60, 0], "initial": -11, "step": 0.5}
    pid["controller"]["loops"][1]["derivative_on"] = "measurement"
    pid["controller"]["loops"][1]["output_limits"] = [-20, 20]
    step = pid["scenarios"][1]
    step["references"]["x"] = [{"type": "step", "at": 0, "value": 1.0},
                               {"type": "ramp", "at": 1, "slope": 0.1, "duration": 2}]
    step["disturbances"] = {"fdp": {"type": "pulse", "at": 2, "duration": 0.1, "value": 0.5},
                            "fdL": {"type": "noise", "std": 0.1}}
    pid["sensors"] = {"theta": {"noise": 0.002, "bandwidth": 20, "quantum": 0.0005,
                                "delay": 0.01}, "x": {"quantum": 0.0005}}
    pid["actuators"] = {"VL": {"rate_limit": 600}}
    pid["frequency"] = {"position": {"phase_margin": {"min": 30},
                                     "crossover": {"min": 0.1, "max": 10}}}
    step["params"] = {"Mp": 1.3}
    pid["objective"]["cost"].append({"metric": "effort", "signal": "VR", "weight": 0.001,
                                     "scenario": "step"})
    pid["optimiser"]["stages"] = [{"share": 0.5, "parameters": ["tilt.*"]}, {"share": 0.5}]
    pid["optimiser"]["executor"] = {"name": "processes", "workers": 2}

    flc = yaml.safe_load((ROOT / "configs" / "balancing_robot_flc.yaml").read_text())
    for item in [flc["baseline"], *flc["compare"]]:
        for key in ("spec", "gains"):
            item[key] = str(ROOT / "configs" / item[key])
    tilt = flc["controller"]["loops"][1]
    tilt["inputs"]["de"].update(shape="gaussian", spread={"bounds": [0.3, 1.0]})
    tilt["defuzzification"] = "bisector"
    return {"pid": pid, "flc": flc}


BASES = base_specs()


def shipped_specs() -> dict[str, dict[str, Any]]:
    """Every shipped config, with the files it names made absolute (the mutants live
    elsewhere)."""
    out = {}
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        spec = yaml.safe_load(path.read_text())
        for item in [spec.get("baseline"), *spec.get("compare", [])]:
            for key in ("spec", "gains"):
                if item and key in item:
                    item[key] = str(ROOT / "configs" / item[key])
        out[path.stem] = spec
    return out


SHIPPED = shipped_specs()


def nodes(tree: Any, path: tuple = ()) -> list[tuple]:
    """The path (keys and indices) of every node below the root."""
    out = []
    children = tree.items() if isinstance(tree, dict) else enumerate(tree) \
        if isinstance(tree, list) else ()
    for key, child in children:
        out.append(path + (key,))
        out.extend(nodes(child, path + (key,)))
    return out


PATHS = {name: nodes(spec) for name, spec in {**BASES, **SHIPPED}.items()}

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.sampled_from([math.nan, math.inf, -math.inf, -1, 0, -0.5, 1e-12, 1e300, "", "fast",
                     [], {}, [1], [1, 2, 3], [5, -5], [math.nan, 1], {"bounds": [1, 0]}]),
    st.lists(st.one_of(st.floats(), st.text(max_size=3)), max_size=3),
    st.dictionaries(st.one_of(st.text(max_size=4), st.integers()), st.integers(), max_size=2))


def deep(depth: int) -> Any:
    """A list nested ``depth`` levels deep."""
    value: Any = 1
    for _ in range(depth):
        value = [value]
    return value


HOSTILE_NAMES = ["../../etc/passwd", "..", "a/../../b", "<script>alert(1)</script>", "a b",
                 "x" * 300, "\u202e", "CON", "-rf", "*", "${HOME}", "%s%s", "'; drop"]
#: What a hostile spec puts in a node: wrong types, huge, tiny, negative and non-finite
#: numbers, long strings, hostile names, deep nesting.
hostile = st.one_of(
    junk, st.sampled_from(HOSTILE_NAMES), st.integers(-10**400, 10**400),
    st.sampled_from([10**400, -10**400, 1e308, -1e308, 5e-324, 1e9, 10**9, 10**5 + 1, 2**64]),
    st.text(min_size=100, max_size=3000), st.integers(60, 80).map(deep),
    st.dictionaries(st.sampled_from(HOSTILE_NAMES), junk, min_size=1, max_size=2))


@st.composite
def mutated(draw: st.DrawFn, bases: dict[str, dict[str, Any]] = BASES,
            values: st.SearchStrategy = junk) -> dict[str, Any]:
    """A base spec with one to three random nodes deleted, replaced or given extra keys."""
    name = draw(st.sampled_from(sorted(bases)))
    spec = copy.deepcopy(bases[name])
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS[name]))
        try:
            parent = spec
            for key in path[:-1]:
                parent = parent[key]
            key = path[-1]
            parent[key]  # noqa: B018 - the path still exists after earlier mutations
        except (KeyError, IndexError, TypeError):
            continue
        if not isinstance(parent, (dict, list)):  # an earlier mutation made it a string
            continue
        action = draw(st.sampled_from(["delete", "replace", "replace", "extra", "grow"]))
        if action == "delete":
            del parent[key]
        elif action == "replace":
            parent[key] = draw(values)
        elif action == "extra" and isinstance(parent[key], dict):
            parent[key][draw(st.text(min_size=1, max_size=6) | st.sampled_from(
                HOSTILE_NAMES))] = draw(values)
        elif isinstance(parent[key], list):
            parent[key].append(copy.deepcopy(parent[key][-1]) if parent[key] else draw(values))
        else:
            parent[key] = [parent[key], draw(values)]
    return spec


def validate(spec: Any, folder: Path, capsys: pytest.CaptureFixture) -> tuple[int, str]:
    path = folder / "mutated.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    status = main(["validate", str(path)])
    return status, capsys.readouterr().err


def check_verdict(status: int, err: str) -> None:
    """Accepted (0), or refused (2) with exactly one line naming the place."""
    assert "Traceback" not in err
    if status == 0:
        assert err == ""
        return
    assert status == 2
    lines = err.splitlines()
    assert len(lines) == 1 and ERROR_LINE.match(lines[0]), err


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("bad")


FEW = settings(max_examples=20, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@FEW
@given(spec=mutated())
def test_mutated_specs_are_accepted_or_refused_in_one_line(spec, folder, capsys) -> None:
    check_verdict(*validate(spec, folder, capsys))


@pytest.mark.slow
@settings(FEW, max_examples=600, derandomize=False)
@given(spec=mutated())
def test_600_mutated_specs_give_no_traceback(spec, folder, capsys) -> None:
    check_verdict(*validate(spec, folder, capsys))


def check_short_verdict(status: int, err: str) -> None:
    """Accepted (0), or refused (2) in one line ``error: ...`` of at most 200 characters."""
    assert "Traceback" not in err
    if status == 0:
        assert err == ""
        return
    lines = err.splitlines()
    assert status == 2 and len(lines) == 1, err
    assert lines[0].startswith("error: ") and len(lines[0]) <= 200, err


@settings(FEW, max_examples=580)
@given(spec=mutated(SHIPPED, hostile))
def test_hostile_mutants_of_every_shipped_config_are_one_short_line(spec, folder,
                                                                   capsys) -> None:
    """With the 20 above, the default suite's 600 generated specs (about 15 s)."""
    check_short_verdict(*validate(spec, folder, capsys))


@pytest.mark.slow
@settings(FEW, max_examples=2000, derandomize=False)
@given(spec=mutated(SHIPPED, hostile))
def test_2000_hostile_mutants_of_every_shipped_config_give_no_traceback(spec, folder,
                                                                       capsys) -> None:
    check_short_verdict(*validate(spec, folder, capsys))


def edit(name: str, path: str, value: Any = None, delete: bool = False) -> dict[str, Any]:
    """A base spec with the node at dotted ``path`` (``a.b[1].c``) replaced or deleted."""
    spec = copy.deepcopy(BASES[name])
    keys = [int(k) if k.isdigit() else k for k in re.findall(r"[^.\[\]]+", path)]
    parent = spec
    for key in keys[:-1]:
        parent = parent[key]
    if delete:
        del parent[keys[-1]]
    else:
        parent[keys[-1]] = value
    return spec


# Each of these is wrong; the reader must say where.
BAD = [
    ("pid", "plant.id", None, True, "plant.id: required key is missing"),
    ("pid", "controller.dt", None, True, "controller.dt: required key is missing"),
    ("pid", "scenarios[0].duration", None, True, "scenarios[0].duration: required key"),
    ("pid", "scenarios[0].name", 7, False, "scenarios[0].name: expected a string"),
    ("pid", "controller.loops[0].kp", "fast", False, "controller.loops[0].kp: expected a number"),
    ("pid", "scenarios[1].duration", -10, False, "scenarios[1].duration: expected a positive"),
    ("pid", "simulation.dt", 20, False, "controller.dt: expected a whole multiple"),
    ("pid", "controller.dt", 20, False, "scenarios[0].duration: shorter than the controller"),
    ("pid", "scenarios[1].references.x[0].at", 12, False,
     "scenarios[1].references.x[0].at: after the scenario's end"),
    ("pid", "scenarios[1].disturbances.fdp.at", 10, False,
     "scenarios[1].disturbances.fdp.at: after the scenario's end"),
    ("pid", "plant.id", "segway", False, "plant.id: unknown plant 'segway' (a plugin's plant needs"),
    ("pid", "controller.loops[0].type", "lqr", False, "controller.loops[0].type: unknown value"),
    ("pid", "scenarios[0].specs.x.wobble", 3, False, "scenarios[0].specs.x.wobble: unknown key"),
    ("pid", "objective.cost[0].metric", "speed", False, "objective.cost[0].metric: unknown value"),
    ("pid", "optimiser.name", "annealing", False, "optimiser.name: unknown value 'annealing'"),
    ("pid", "controller.loops[0].kp.bounds", [math.nan, 1], False,
     "controller.loops[0].kp.bounds[0]: expected a finite number"),
    ("pid", "controller.loops[0].kp.bounds", [5, -5], False,
     "controller.loops[0].kp.bounds: lower bound 5 is not below upper bound -5"),
    ("pid", "controller.loops[0].kp.bounds", [1, 2, 3], False,
     "controller.loops[0].kp.bounds: expected at most 2 entries, got 3"),
    ("pid", "plant.input_limits.VL", [20, -20], False, "plant.input_limits.VL: lower bound"),
    ("pid", "plant.params.Mp", -1.2, False, "plant.params.Mp: expected a positive number"),
    ("pid", "plant.params.r", 0, False, "plant.params.r: expected a positive number"),
    ("pid", "scenarios[1].params.Mp", 0, False, "scenarios[1].params.Mp: expected a positive"),
    ("pid", "simulation.dt", 1e-9, False, "simulation.dt: 1e-09 s gives 1e+10 steps"),
    ("pid", "scenarios[0].duration", 1e9, False, "simulation.dt: 0.01 s gives 1e+11 steps"),
    ("pid", "optimiser.options", {"popsize": 0}, False,
     "optimiser.options.popsize: expected an integer >= 2"),
    ("pid", "optimiser.options", {"sigma0": 0}, False,
     "optimiser.options.sigma0: expected a positive number"),
    ("pid", "optimiser.options", {"popsiz": 8}, False,
     "optimiser.options.popsiz: unknown key (did you mean 'popsize'?); known keys: popsize, "
     "sigma0"),
    ("pid", "optimiser.executor", "threads", False, "optimiser.executor: unknown value"),
    ("pid", "seed", -1, False, "seed: expected an integer >= 0"),
    ("flc", "controller.loops[2].rules[0]", ["NB", "NM"], False,
     "controller.loops[2].rules[0]: expected 7 cells"),
    ("flc", "controller.loops[2].rules", [["NB"] * 7] * 6, False,
     "controller.loops[2].rules: expected 7 rows"),
    ("flc", "controller.loops[0].inputs.e.sets", ["N"], False,
     "controller.loops[0].inputs.e.sets: expected at least 2 entries, got 1"),
    ("flc", "controller.loops[1].resolution", 10**9, False,
     "controller.loops[1].resolution: expected an integer <= 100001"),
    ("flc", "controller.loops[1].gu.bounds", [-600, math.inf], False,
     "controller.loops[1].gu.bounds[1]: expected a finite number"),
]


@pytest.mark.parametrize("name, path, value, delete, expected", BAD)
def test_each_kind_of_bad_input_names_its_place(name, path, value, delete, expected, folder,
                                                capsys) -> None:
    status, err = validate(edit(name, path, value, delete), folder, capsys)
    check_verdict(status, err)
    assert status == 2 and err.startswith(f"error: {expected}"), err


def test_the_document_itself_and_unsafe_yaml(folder: Path, capsys) -> None:
    status, err = validate(["not", "a", "mapping"], folder, capsys)
    check_verdict(status, err)
    assert status == 2 and "expected a mapping" in err
    path = folder / "unsafe.yaml"
    path.write_text("plant: !!python/object/apply:os.system ['echo owned']\n")
    assert main(["validate", str(path)]) == 2  # safe loading refuses the tag
    assert "not valid YAML" in capsys.readouterr().err


def test_yaml_is_read_with_safe_loading_only() -> None:
    sources = [p for folder in ("tuner",)
               for p in (ROOT / folder).rglob("*.py")]
    unsafe = re.compile(r"yaml\.(load|unsafe_load|full_load|load_all)\(|Loader\s*=")
    assert sources and not [p for p in sources if unsafe.search(p.read_text())]


@pytest.mark.parametrize("index", [0, 5, 12, 20])
def test_a_sample_through_the_real_command(index: int, folder: Path) -> None:
    name, path, value, delete, expected = BAD[index]
    spec = folder / f"sample{index}.yaml"
    spec.write_text(yaml.safe_dump(edit(name, path, value, delete), sort_keys=False))
    result = subprocess.run([sys.executable, "-m", "tuner", "validate", str(spec)],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith(f"error: {expected}")


@pytest.mark.slow
@settings(FEW, max_examples=25, derandomize=False,
          suppress_health_check=[*FEW.suppress_health_check, HealthCheck.filter_too_much])
@given(spec=mutated())
def test_mutated_specs_that_validate_also_tune_without_traceback(spec, folder, capsys) -> None:
    """What only a run reads (stage patterns, gains files, options in use) fails in one line too."""
    assume(validate(spec, folder, capsys)[0] == 0)
    status = main(["tune", str(folder / "mutated.yaml"), "--budget", "2", "--skip-check",
                   "--executor", "serial", "--out", str(folder / "run"), "--quiet"])
    err = capsys.readouterr().err
    check_verdict(0 if status == 1 else status, err)
