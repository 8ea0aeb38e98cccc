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
