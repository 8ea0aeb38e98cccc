"""MATLAB .fis export and import (tuner.controllers.fuzzy.fis), checked against tuner and fuzzylite."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from tuner.controllers.fuzzy.inference import FuzzySystem
from tuner.controllers.fuzzy.fis import SHOULDER_FOOT, fis_notes, read_fis, write_fis
from tuner.problem.build import build
from tuner.spec import load_text

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "balancing_robot_flc.yaml"
BASELINE = ROOT / "configs" / "gains" / "nasir2011_flc_baseline.yaml"
FUZZYLITE = shutil.which("fuzzylite")


def _problem(edit=None):
    """The FLC config's problem, after ``edit(document)`` if given."""
    document = yaml.safe_load(CONFIG.read_text())
    if edit is not None:
        edit(document)
    return build(load_text(yaml.safe_dump(document, sort_keys=False), source=CONFIG))


def _tuned(problem, seed: int = 1) -> dict[str, float]:
    """Baseline gains with uneven set centres and a few rules changed."""
    rng = np.random.default_rng(seed)
    values = {**problem.values, **yaml.safe_load(BASELINE.read_text())["gains"]}
    for name in values:
        if ".gap" in name:
            values[name] = float(rng.uniform(0.3, 3.0))
    rules = [name for name in values if ".rule." in name]
    for name in rng.choice(rules, size=min(6, len(rules)), replace=False):
        values[name] = float((int(values[name]) + rng.integers(1, 6)) % 7)
    return values


def _loop_output(loop, values, e, de):
    """The loop's fuzzy part in output units, gu * f(ge e, gde de), as tuner computes it."""
    params = {name: np.array([float(values[name])]) for name in loop.parameter_names}
    params.update(loop.prepare(params))
    return float(values[f"{loop.name}.gu"]) * loop.evaluate(params, e, de)


def _points(loop, values, count=200, reach=1.3, seed=0):
    """Random (e, de) over ``reach`` times the ranges (beyond them too)."""
    rng = np.random.default_rng(seed)
    ge, gde = (float(values[f"{loop.name}.{g}"]) for g in ("ge", "gde"))
    return rng.uniform(-reach / ge, reach / ge, count), rng.uniform(-reach / gde, reach / gde,
                                                                    count)


@pytest.fixture(scope="module")
def flc():
    problem = _problem()
    return problem, _tuned(problem)


def _sugeno_gaussian(document):
    """Position loop: Sugeno, Gaussian e, trapezoid de, PD+I; tilt: Gaussian output."""
    position, tilt = document["controller"]["loops"][:2]
    position.update(inference="sugeno", mode="pd+i", gi=0.5, **{"and": "product"})
    position["inputs"]["e"].update(shape="gaussian", spread=0.7)
    position["inputs"]["de"].update(shape="trapezoid", spread=0.3)
    position["output"] = {"sets": position["output"]["sets"],
                          "singletons": [-1.0, -0.7, -0.3, 0.0, 0.25, 0.8, 1.1]}
    tilt["output"].update(shape="gaussian", spread=0.5)
    tilt["defuzzification"] = "centroid"


# -------------------------------------------------------------------------- round trip


@pytest.mark.parametrize("index", [0, 1, 2])
def test_round_trip_is_lossless_and_computes_the_loop(flc, index):
    problem, values = flc
    loop = problem.controller.loops[index]
    text = write_fis(loop, values, loop.name)
    controller = read_fis(text)
    assert controller.to_fis() == text
    assert read_fis(controller.to_fis()).to_fis() == text
    assert controller.ge == pytest.approx(values[f"{loop.name}.ge"], rel=1e-15)
    assert controller.gde == pytest.approx(values[f"{loop.name}.gde"], rel=1e-15)
    assert controller.gu == abs(values[f"{loop.name}.gu"])
    e, de = _points(loop, values, count=500)
    expected = _loop_output(loop, values, e, de)
    np.testing.assert_allclose(controller.evaluate(e, de), expected, rtol=0, atol=1e-12)


def test_negative_gu_mirrors_the_output_sets(flc):
    problem, values = flc
    loop = problem.controller.loops[1]
    assert values["tilt.gu"] < 0
    text = write_fis(loop, values, "tilt")
    controller = read_fis(text)
    labels = loop.system.output.labels
    assert controller.labels[2] == labels[::-1]
    output = text.split("[Output1]")[1].split("[Rules]")[0]
    assert f"Range=[{-abs(values['tilt.gu'])!r} {abs(values['tilt.gu'])!r}]" in output
    assert "MF1='PB':'trapmf'" in output and "MF7='NB':'trapmf'" in output
    peaks = controller.system.output.triangle_centres()
    assert peaks is not None and np.all(np.diff(peaks) > 0)  # exact centroid applies


def test_shoulders_reach_beyond_the_range(flc):
    problem, values = flc
    text = write_fis(problem.controller.loops[0], values, "position")
    bound = 1.0 / values["position.ge"]
    foot = SHOULDER_FOOT * bound
    assert f"MF1='NB':'trapmf',[{-2 * foot!r} {-foot!r} " in text
    assert f" {foot!r} {2 * foot!r}]" in text
    assert "Name='e'" in text and "Name='de'" in text and "Name='u'" in text
    rules = text.split("[Rules]\n")[1].strip().splitlines()
    assert f"NumRules={len(rules)}" in text
    assert all(line.endswith(" (1) : 1") for line in rules)


def test_sugeno_gaussian_trapezoid_round_trip():
    problem = _problem(_sugeno_gaussian)
    values = _tuned(problem, seed=2)
    values["position.e.spread"], values["position.de.spread"] = 0.65, 0.35
    for loop in problem.controller.loops[:2]:
        text = write_fis(loop, values, loop.name)
        controller = read_fis(text, resolution=loop.system.resolution)
        assert controller.to_fis() == text
        e, de = _points(loop, values, count=400, seed=3)
        np.testing.assert_allclose(controller.evaluate(e, de), _loop_output(loop, values, e, de),
                                   rtol=0, atol=1e-12)
    position = write_fis(problem.controller.loops[0], values, "position")
    assert "Type='sugeno'" in position and "DefuzzMethod='wtaver'" in position
    assert "AndMethod='prod'" in position and "'constant',[" in position
    assert "'gauss2mf'" in position and "'gaussmf'" in position
    assert "'trapmf'" in position and "'trimf'" not in position
    assert any("integral" in note for note in fis_notes(problem.controller.loops[0]))


def _matlab_mf(kind: str, p: list[float], x: np.ndarray) -> np.ndarray:
    """A membership function by MATLAB's definition (which allows a = b or c = d)."""
    if kind == "trimf":
        kind, p = "trapmf", [p[0], p[1], p[1], p[2]]
    if kind == "trapmf":
        a, b, c, d = p
        rise = np.where(x >= b, 1.0, np.where(x > a, (x - a) / (b - a if b > a else 1.0), 0.0))
        fall = np.where(x <= c, 1.0, np.where(x < d, (d - x) / (d - c if d > c else 1.0), 0.0))
        return np.minimum(rise, fall)
    if kind == "gaussmf":
        return np.exp(-0.5 * ((x - p[1]) / p[0]) ** 2)
    s1, c1, s2, c2 = p
    left = np.where(x < c1, np.exp(-0.5 * ((x - c1) / s1) ** 2), 1.0)
    return left * np.where(x > c2, np.exp(-0.5 * ((x - c2) / s2) ** 2), 1.0)


def _mfs(text: str, section: str) -> tuple[float, list[tuple[str, list[float]]]]:
    """A section's range end and its MFs (type, parameters), parsed from the text."""
    body = text.split(f"[{section}]\n")[1].split("\n\n")[0].splitlines()
    bound = float(body[1].split()[-1].rstrip("]"))
    mfs = []
    for line in body[3:]:
        kind, params = line.split(":'")[1].split("',[")
        mfs.append((kind, [float(v) for v in params.rstrip("]").split()]))
    return bound, mfs


@pytest.mark.parametrize("edit", [None, _sugeno_gaussian])
def test_moving_shoulders_outward_keeps_every_membership_in_the_range(edit):
    """The strict shoulders ``[-2F -F b c]`` equal the former ``[-F -F b c]`` and tuner's sets
    everywhere inside the range (MATLAB's definitions, evaluated independently)."""
    problem = _problem(edit)
    values = _tuned(problem, seed=6)
    values.update({name: 0.35 for name in values if name.endswith(".spread")})
    shoulders = 0
    for loop in problem.controller.loops:
        text = write_fis(loop, values, loop.name)
        controller = read_fis(text)
        sections = ("Input1", "Input2") + (("Output1",) if loop.system.kind == "mamdani" else ())
        partitions = (controller.system.first, controller.system.second,
                      controller.system.output)
        for section, partition in zip(sections, partitions):
            bound, mfs = _mfs(text, section)
            x = np.linspace(-bound, bound, 2001)
            ours = partition.memberships((x / bound)[:, None], partition.row_parameters(
                None, None))
            for m, (kind, p) in enumerate(mfs):
                now = _matlab_mf(kind, p, x)
                if kind == "trapmf" and p[1] <= -bound:  # the former form: a = b = -F
                    assert p[0] < p[1] <= p[2] < p[3] and p[0] == 2 * p[1]
                    shoulders += 1
                    np.testing.assert_array_equal(now, _matlab_mf(kind, [p[1]] + p[1:], x))
                if kind == "trapmf" and p[2] >= bound:
                    assert p[0] < p[1] <= p[2] < p[3] and p[3] == 2 * p[2]
                    np.testing.assert_array_equal(now, _matlab_mf(kind, p[:3] + [p[2]], x))
                if kind == "trimf":
                    assert p[0] < p[1] < p[2]
                np.testing.assert_allclose(ours[:, m], now, rtol=0, atol=1e-12)
    assert shoulders >= 4


def test_notes_say_what_the_file_leaves_out(flc):
    problem, _ = flc
    notes = " ".join(fis_notes(problem.controller.loops[0]))
    assert "clamps" in notes and "clips" in notes and "dt" in notes


def test_write_rejects_unrepresentable_gains(flc):
    problem, values = flc
    loop = problem.controller.loops[0]
    with pytest.raises(ValueError, match="gu"):
        write_fis(loop, {**values, "position.gu": 0.0}, "x")
    with pytest.raises(ValueError, match="ge"):
        write_fis(loop, {**values, "position.ge": -1.0}, "x")
    with pytest.raises(ValueError, match="no value for position.ge"):
        write_fis(loop, {k: v for k, v in values.items() if k != "position.ge"}, "x")


# ----------------------------------------------------------------------------- reading

_SMALL = """[System]
Name='small'
Type='mamdani'
Version=2.0
NumInputs=2
NumOutputs=1
NumRules=2
AndMethod='min'
OrMethod='max'
ImpMethod='min'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='e'
Range=[-2 2]
NumMFs=2
MF1='N':'trimf',[-4 -2 2]
MF2='P':'trimf',[-2 2 4]

[Input2]
Name='de'
Range=[-1 1]
NumMFs=2
MF1='N':'trapmf',[-5 -5 -1 1]
MF2='P':'trapmf',[-1 1 5 5]

[Output1]
Name='u'
Range=[-3 3]
NumMFs=2
MF1='N':'trapmf',[-9 -9 -3 3]
MF2='P':'trapmf',[-3 3 9 9]

[Rules]
1 1, 1 (1) : 1
2 2, 2 (1) : 1
"""


def test_read_a_hand_written_file():
    controller = read_fis(_SMALL)
    assert (controller.ge, controller.gde, controller.gu) == (0.5, 1.0, 3.0)
    assert controller.labels == (("N", "P"), ("N", "P"), ("N", "P"))
    np.testing.assert_array_equal(controller.rules, [[0, -1], [-1, 1]])
    first, second = controller.system.first, controller.system.second
    assert first.shape == second.shape == "triangle"  # trapmf shoulders read as triangles
    assert not first.open_left.any() and not first.open_right.any()
    np.testing.assert_array_equal(second.open_left, [True, False])
    np.testing.assert_array_equal(first.params, [[-2, -1], [-1, 1], [1, 2]])
    assert controller.system.output.triangle_centres() is not None
    assert controller.evaluate(np.array([0.0]), np.array([0.0]))[0] == pytest.approx(0.0,
                                                                                     abs=1e-15)
    assert controller.evaluate(np.array([2.0]), np.array([1.0]))[0] > 0
    rewritten = controller.to_fis()
    assert read_fis(rewritten).to_fis() == rewritten


@pytest.mark.parametrize("old, new, message", [
    ("MF2='P':'trimf',[-2 2 4]", "MF2='P':'gbellmf',[1 2 3]",
     r"line 19: unknown MF type 'gbellmf'"),
    ("Range=[-2 2]", "Range=[0 2]", r"input 1 'e': range \[0.0 2.0\] is not symmetric"),
    ("Range=[-3 3]", "Range=[-3 4]", r"output 'u': range .* not symmetric"),
    ("NumInputs=2", "NumInputs=3", r"line 5: NumInputs=3"),
    ("2 2, 2 (1) : 1", "2 2, 2 (1) : 2", r"line 37: OR rules are not supported"),
    ("2 2, 2 (1) : 1", "2 2, 2 (0.5) : 1", r"line 37: rule weight 0.5"),
    ("2 2, 2 (1) : 1", "2 0, 2 (1) : 1", r"line 37: every rule must name"),
    ("2 2, 2 (1) : 1", "1 1, 2 (1) : 1", r"two rules for e is 'N' and de is 'N'"),
    ("AggMethod='max'", "AggMethod='sum'", r"AggMethod 'sum' is not supported"),
    ("DefuzzMethod='centroid'", "DefuzzMethod='lom'", r"DefuzzMethod 'lom'"),
    ("Type='mamdani'", "Type='tsk'", r"Type 'tsk' is not supported"),
    ("NumMFs=2\nMF1='N':'trimf'", "NumMFs=3\nMF1='N':'trimf'", r"\[Input1\] has no MF3"),
    ("MF1='N':'trimf',[-4 -2 2]", "MF1='N':'trimf',[-4 -2]", r"line 18: trimf takes 3"),
    ("MF1='N':'trimf',[-4 -2 2]", "MF1='N':'gaussmf',[1 -2]",
     r"input 1 'e': mixes MF types gaussmf, trimf"),
])
def test_read_rejects_what_tuner_cannot_compute(old, new, message):
    assert old in _SMALL
    with pytest.raises(ValueError, match=message):
        read_fis(_SMALL.replace(old, new, 1))


# --------------------------------------------------------------------------- fuzzylite

needs_fuzzylite = pytest.mark.skipif(
    FUZZYLITE is None, reason="fuzzylite command-line tool not installed "
                              "(Debian/Ubuntu: apt-get install fuzzylite)")


def _fuzzylite(engine: Path, e, de, tmp_path: Path, importer: str) -> np.ndarray:
    """fuzzylite's outputs at (e, de) for an engine file (``fis`` or ``fll``)."""
    data = tmp_path / "inputs.fld"
    np.savetxt(data, np.column_stack([e, de]), fmt="%.17g", header="e de", comments="")
    result = subprocess.run([FUZZYLITE, "-i", str(engine), "-if", importer, "-of", "fld",
                             "-d", str(data), "-decimals", "17"],
                            capture_output=True, text=True, check=True, timeout=60)
    table = np.loadtxt(result.stdout.splitlines()[1:], ndmin=2)
    np.testing.assert_allclose(table[:, :2], np.column_stack([e, de]), rtol=0, atol=1e-16)
    return table[:, 2]


def _fis_to_fll(fis: Path, tmp_path: Path, resolution: int) -> Path:
    """fuzzylite's own import of the .fis file, with its centroid resolution raised."""
    fll = tmp_path / (fis.stem + ".fll")
    subprocess.run([FUZZYLITE, "-i", str(fis), "-if", "fis", "-o", str(fll), "-of", "fll",
                    "-decimals", "17"], capture_output=True, text=True, check=True, timeout=60)
    text = fll.read_text()
    assert text.count("defuzzifier: Centroid 100\n") == 1
    fll.write_text(text.replace("defuzzifier: Centroid 100\n",
                                f"defuzzifier: Centroid {resolution}\n"))
    return fll


@needs_fuzzylite
@pytest.mark.parametrize("index, methods", [(0, ("min", "min")), (1, ("min", "min")),
                                            (1, ("product", "product"))])
def test_fuzzylite_mamdani_centroid_agrees(tmp_path, index, methods):
    """Mamdani centroid: fuzzylite integrates by the midpoint rule on N points.

    The aggregate is piecewise linear with kinks, so the centroid's error is
    O(h^2) in the relative step h = 2 / N: measured up to 3 h^2 |gu|, so 10 h^2 |gu|
    is asserted. A .fis file cannot set N and fuzzylite's importer takes 100
    (h^2 = 4e-4; measured up to 9e-4 |gu|); in fuzzylite's own export of the
    imported engine N is raised to 1e5 (h^2 = 4e-10; measured up to 1.3e-9 |gu|).
    """
    def edit(document):
        for loop in document["controller"]["loops"]:
            loop["and"], loop["implication"] = methods
    problem = _problem(edit)
    values = _tuned(problem, seed=5 + index)
    loop = problem.controller.loops[index]
    fis = tmp_path / f"{loop.name}.fis"
    fis.write_text(write_fis(loop, values, loop.name))
    e, de = _points(loop, values)
    expected = _loop_output(loop, values, e, de)
    gu = abs(values[f"{loop.name}.gu"])
    coarse = np.nan_to_num(_fuzzylite(fis, e, de, tmp_path, "fis"), nan=0.0)
    assert np.max(np.abs(coarse - expected)) < 10 * (2 / 100) ** 2 * gu
    fine = np.nan_to_num(_fuzzylite(_fis_to_fll(fis, tmp_path, 100_000), e, de, tmp_path,
                                    "fll"), nan=0.0)
    assert np.max(np.abs(fine - expected)) < 10 * (2 / 100_000) ** 2 * gu


def _sugeno(e_shape: str, de_shape: str):
    """Edit: the position loop as a Sugeno PD with these input shapes and product AND."""
    def edit(document):
        _sugeno_gaussian(document)
        position = document["controller"]["loops"][0]
        position["mode"] = "pd"
        del position["gi"]
        for var, shape in (("e", e_shape), ("de", de_shape)):
            position["inputs"][var]["shape"] = shape
            position["inputs"][var].pop("spread", None)
            if shape != "triangle":
                position["inputs"][var]["spread"] = 0.4
    return edit


@needs_fuzzylite
def test_fuzzylite_sugeno_agrees(tmp_path):
    """Sugeno weighted average: no integration, so agreement to rounding."""
    problem = _problem(_sugeno("triangle", "trapezoid"))
    values = _tuned(problem, seed=4)
    loop = problem.controller.loops[0]
    fis = tmp_path / "position.fis"
    fis.write_text(write_fis(loop, values, "position"))
    e, de = _points(loop, values)
    got = np.nan_to_num(_fuzzylite(fis, e, de, tmp_path, "fis"), nan=0.0)
    np.testing.assert_allclose(got, _loop_output(loop, values, e, de), rtol=0, atol=1e-9)


@needs_fuzzylite
def test_fuzzylite_gaussian_sets_agree_up_to_its_firing_threshold(tmp_path, monkeypatch):
    """fuzzylite triggers only rules firing above its macheps, 1e-6.

    Gaussian sets never vanish, so many rules fire below that and fuzzylite drops
    them (about 1e-5 |gu| here); with tuner's strengths cut the same way the two
    agree to rounding. Inputs stay within the ranges: beyond them tuner clips and
    fuzzylite does not, which Gaussian tails see.
    """
    problem = _problem(_sugeno("gaussian", "triangle"))
    values = _tuned(problem, seed=4)
    loop = problem.controller.loops[0]
    fis = tmp_path / "position.fis"
    fis.write_text(write_fis(loop, values, "position"))
    e, de = _points(loop, values, reach=1.0)
    got = _fuzzylite(fis, e, de, tmp_path, "fis")
    gu = abs(values["position.gu"])
    assert np.max(np.abs(got - _loop_output(loop, values, e, de))) < 1e-4 * gu
    firing = FuzzySystem.firing
    monkeypatch.setattr(FuzzySystem, "firing", lambda self, a, b, ops: np.where(
        firing(self, a, b, ops) > 1e-6, firing(self, a, b, ops), 0.0))
    np.testing.assert_allclose(got, _loop_output(loop, values, e, de), rtol=0, atol=1e-9)


# ----------------------------------------------------- every shipped FLC, in the engines


def _shipped_flc_configs() -> list[str]:
    return sorted(path.name for path in (ROOT / "configs").glob("*.yaml")
                  if "type: flc" in path.read_text())


def _shipped_exports(name: str, tmp_path: Path, count: int):
    """Per fuzzy loop of a shipped config at its start values: the exported file, a
    ``count`` x ``count`` grid over its input ranges (ends included), tuner's output
    there and ``|gu|``."""
    path = ROOT / "configs" / name
    problem = build(load_text(path.read_text(), source=path))
    values = problem.values
    for loop in problem.controller.loops:
        if not hasattr(loop, "system"):
            continue
        fis = tmp_path / f"{loop.name}.fis"
        fis.write_text(write_fis(loop, values, loop.name))
        # the ranges as written: 1/ge and 1/gde exactly (Octave refuses inputs beyond them)
        ends = [1.0 / float(values[f"{loop.name}.{g}"]) for g in ("ge", "gde")]
        e, de = (g.ravel() for g in np.meshgrid(*(np.linspace(-1.0, 1.0, count) * end
                                                  for end in ends)))
        yield (loop, fis, e, de, _loop_output(loop, values, e, de),
               abs(float(values[f"{loop.name}.gu"])))


def test_every_shipped_flc_config_is_covered():
    assert {"nasir2011_flc.yaml", "nasir2011_fis.yaml", "balancing_robot_flc.yaml",
            "double_pendulum_flc.yaml"} <= set(_shipped_flc_configs())


@needs_fuzzylite
@pytest.mark.parametrize("name", _shipped_flc_configs())
def test_every_shipped_flc_export_agrees_in_fuzzylite(tmp_path, name):
    """fuzzylite 6 loads each export as written and agrees on a 21 x 21 grid.

    Its importer integrates the centroid on 100 points, so within 10 h^2 |gu| with
    h = 2/100 (measured up to 2.4e-4 |gu|, about 0.6 h^2). Sugeno files agree to
    fuzzylite's firing threshold (Gaussian tails below 1e-6 dropped: 2.3e-6 |gu|).
    No rule fires: tuner gives 0, fuzzylite NaN.
    """
    loops = 0
    for loop, fis, e, de, expected, gu in _shipped_exports(name, tmp_path, 21):
        got = np.nan_to_num(_fuzzylite(fis, e, de, tmp_path, "fis"), nan=0.0)
        bound = 1e-5 if loop.system.kind == "sugeno" else 10 * (2 / 100) ** 2
        assert np.max(np.abs(got - expected)) < bound * gu, (name, loop.name)
        loops += 1
    assert loops >= 2


OCTAVE = shutil.which("octave")


def _octave_toolkit() -> str | None:
    """Why Octave's fuzzy-logic-toolkit cannot run here, or None when it can."""
    if OCTAVE is None:
        return ("GNU Octave not installed (Debian/Ubuntu: apt-get install octave "
                "octave-fuzzy-logic-toolkit)")
    probe = subprocess.run([OCTAVE, "--no-gui", "-q", "--eval",
                            "pkg load fuzzy-logic-toolkit"], capture_output=True, timeout=120)
    if probe.returncode:
        return ("Octave's fuzzy-logic-toolkit not installed (Debian/Ubuntu: apt-get install "
                "octave-fuzzy-logic-toolkit)")
    return None


@pytest.fixture(scope="module")
def octave():
    reason = _octave_toolkit()
    if reason:
        pytest.skip(reason)
    return OCTAVE


def _evalfis(octave: str, fis: Path, e, de, tmp_path: Path) -> np.ndarray:
    """Octave's ``evalfis`` (fuzzy-logic-toolkit) of a .fis file at (e, de); NaN: no rule."""
    inputs, outputs = tmp_path / "inputs.csv", tmp_path / "outputs.csv"
    np.savetxt(inputs, np.column_stack([e, de]), delimiter=",", fmt="%.17g")
    script = (f"pkg load fuzzy-logic-toolkit; fis = readfis('{fis}'); "
              f"y = evalfis(dlmread('{inputs}'), fis); "
              f"dlmwrite('{outputs}', y, 'precision', 17);")
    result = subprocess.run([octave, "--no-gui", "-q", "--eval", script], capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    return np.loadtxt(outputs, delimiter=",", ndmin=1)


def _octave_agrees(octave: str, name: str, tmp_path: Path, count: int) -> None:
    """Octave's centroid is ``trapz`` on 101 points over the output range: O(h^2) in the
    relative step h = 2/100, asserted within 10 h^2 |gu| (measured up to 5.4e-4 |gu|,
    about 1.3 h^2, with Gaussian inputs); Sugeno agrees to rounding."""
    for loop, fis, e, de, expected, gu in _shipped_exports(name, tmp_path, count):
        got = np.nan_to_num(_evalfis(octave, fis, e, de, tmp_path), nan=0.0)
        bound = 1e-12 if loop.system.kind == "sugeno" else 10 * (2 / 100) ** 2
        assert np.max(np.abs(got - expected)) < bound * gu, (name, loop.name)


def test_octave_loads_and_evaluates_the_shipped_fis_file(octave, tmp_path):
    """The Table II file as shipped, on a 5 x 5 grid (Octave's evalfis is slow)."""
    _octave_agrees(octave, "nasir2011_fis.yaml", tmp_path, 5)
    fis = ROOT / "configs" / "nasir2011_table2.fis"
    grid = np.linspace(-1.0, 1.0, 5)
    e, de = (g.ravel() for g in np.meshgrid(grid, grid))
    got = np.nan_to_num(_evalfis(octave, fis, e, de, tmp_path), nan=0.0)
    expected = read_fis(fis.read_text()).evaluate(e, de)
    assert np.max(np.abs(got - expected)) < 10 * (2 / 100) ** 2


def test_octave_refuses_the_former_shoulders(octave, tmp_path):
    """Why the shoulders are strict: Octave reads ``[a a c d]`` but evalfis stops on it."""
    text = (ROOT / "configs" / "nasir2011_table2.fis").read_text()
    old = text.replace("[-2000.0 -1000.0 ", "[-1000.0 -1000.0 ")
    assert old != text
    fis = tmp_path / "former.fis"
    fis.write_text(old)
    result = subprocess.run([octave, "--no-gui", "-q", "--eval",
                             f"pkg load fuzzy-logic-toolkit; evalfis([0 0], readfis('{fis}'));"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode != 0
    assert "trapmf's second argument must be a parameter vector" in result.stderr


@pytest.mark.slow
@pytest.mark.parametrize("name", _shipped_flc_configs())
def test_every_shipped_flc_export_agrees_in_octave(octave, tmp_path, name):
    """Every shipped fuzzy loop's export in Octave's evalfis on a 9 x 9 grid."""
    _octave_agrees(octave, name, tmp_path, 9)
