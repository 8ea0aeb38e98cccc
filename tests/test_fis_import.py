"""A fuzzy loop started from a MATLAB .fis file (``from_fis``): structure, gains, refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import tuner
from tuner.cli import main
from tuner.controllers.fuzzy.fis import write_fis
from tuner.errors import SpecError

ROOT = Path(__file__).resolve().parents[1]
PAPER_FLC = ROOT / "configs" / "nasir2011_flc.yaml"
FROM_FIS = ROOT / "configs" / "nasir2011_fis.yaml"
TABLE_II = ROOT / "configs" / "nasir2011_table2.fis"
TUNED_FLC = ROOT / "configs" / "balancing_robot_flc.yaml"


def _problem(path: Path):
    return tuner.build_problem(tuner.load_spec(path))


def _spec_with(tmp_path: Path, fis_text: str, **loop: object) -> Path:
    """nasir2011_fis.yaml with a short scenario, its position loop reading ``fis_text``."""
    document = yaml.safe_load(FROM_FIS.read_text())
    (tmp_path / "mine.fis").write_text(fis_text)
    position = document["controller"]["loops"][0]
    for key in ("ge", "gde", "gu"):
        position.pop(key)
    position.update(from_fis="mine.fis", **loop)
    for other in document["controller"]["loops"][1:]:
        other["from_fis"] = str(TABLE_II)
    document["baseline"]["gains"] = str(ROOT / "configs" / "gains" /
                                        "nasir2011_flc_baseline.yaml")
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


# ------------------------------------------------------------------ the shipped config


def test_the_shipped_fis_config_is_the_paper_flc() -> None:
    """Same parameters, same losses bit for bit, at the start and at random points."""
    paper, imported = _problem(PAPER_FLC), _problem(FROM_FIS)
    assert imported.space.names == paper.space.names
    np.testing.assert_array_equal(imported.space.start(), paper.space.start())
    z = np.vstack([paper.space.start(), np.random.default_rng(3).random((4, paper.space.dim))])
    np.testing.assert_array_equal(imported.loss(z), paper.loss(z))
    baseline = yaml.safe_load((ROOT / "configs" / "gains" /
                               "nasir2011_flc_baseline.yaml").read_text())["gains"]
    at = paper.space.encode({**paper.values, **baseline})[None, :]
    np.testing.assert_array_equal(imported.loss(at), paper.loss(at))


def test_the_shipped_fis_file_is_table_ii_and_exports_to_itself() -> None:
    """Import -> export gives the shipped file byte for byte (its ranges are unit)."""
    paper, imported = _problem(PAPER_FLC), _problem(FROM_FIS)
    text = TABLE_II.read_text()
    for loop, original in zip(imported.controller.loops, paper.controller.loops):
        values = {**imported.values, f"{loop.name}.ge": 1.0, f"{loop.name}.gde": 1.0,
                  f"{loop.name}.gu": 1.0}
        assert write_fis(loop, values, "nasir2011_table2") == text
        np.testing.assert_array_equal(loop.structure.rules, original.structure.rules)
        assert loop.system.output.triangle_centres() is not None  # exact centroid


def _tuned_values(problem, seed: int) -> dict[str, float]:
    """Start values with uneven centres and a few rules changed: a file worth exporting."""
    rng = np.random.default_rng(seed)
    values = dict(problem.values)
    for name in values:
        if ".gap" in name:
            values[name] = float(rng.uniform(0.3, 3.0))
        elif ".rule." in name and rng.random() < 0.2:
            values[name] = float((int(values[name]) + 3) % 7)
    return values


@pytest.mark.parametrize("index", [0, 1, 2])
def test_export_import_export_is_identical(tmp_path: Path, index: int) -> None:
    """A tuned loop's file (negative gu: mirrored output sets) read by a spec and written
    again is the same text, and the imported loop computes the same output."""
    problem = _problem(TUNED_FLC)
    values = _tuned_values(problem, seed=index)
    loop = problem.controller.loops[index]
    text = write_fis(loop, values, loop.name)
    spec = _spec_with(tmp_path, text)
    imported = _problem(spec)
    again = imported.controller.loops[0]
    assert write_fis(again, imported.values, loop.name) == text
    rng = np.random.default_rng(index)
    ge, gde = values[f"{loop.name}.ge"], values[f"{loop.name}.gde"]
    e, de = rng.uniform(-1.2 / ge, 1.2 / ge, 300), rng.uniform(-1.2 / gde, 1.2 / gde, 300)

    def output(lp, vals):
        params = {name: np.array([float(vals[name])]) for name in lp.parameter_names}
        params.update(lp.prepare(params))
        return float(vals[f"{lp.name}.gu"]) * lp.evaluate(params, e, de)

    np.testing.assert_allclose(output(again, imported.values), output(loop, values),
                               rtol=0, atol=1e-12 * abs(values[f"{loop.name}.gu"]))


# ------------------------------------------------------------------------ scaling gains


def test_ranges_give_the_gains_fixed_replaced_or_as_search_starts(tmp_path: Path) -> None:
    text = TABLE_II.read_text().replace("Range=[-1.0 1.0]", "Range=[-0.5 0.5]", 1) \
        .replace("[Output1]\nName='u'\nRange=[-1.0 1.0]", "[Output1]\nName='u'\nRange=[-8.0 8.0]")
    spec = _spec_with(tmp_path, text, ge={"bounds": [0.1, 10], "log": True}, gde=0.75)
    problem = _problem(spec)
    assert problem.values["position.ge"] == 2.0  # 1 / 0.5: the search starts there
    assert problem.values["position.gde"] == 0.75
    assert problem.values["position.gu"] == 8.0  # fixed at the output range end
    searched = {p.name: p for p in problem.space.parameters}
    assert "position.gde" not in searched and "position.gu" not in searched
    ge = searched["position.ge"]
    assert (ge.low, ge.high, ge.initial, ge.log) == (0.1, 10, 2.0, True)
    with pytest.raises(SpecError, match=r"controller\.loops\[0\]\.ge: the \.fis file's ge = 2 "
                                        r"\(from its range\) is outside the bounds \[3, 10\]"):
        _problem(_spec_with(tmp_path, text, ge={"bounds": [3, 10]}))
    started = _problem(_spec_with(tmp_path, text, ge={"bounds": [3, 10], "initial": 4}))
    assert started.values["position.ge"] == 4


# -------------------------------------------------------------------------- the CLI


def test_tuning_from_an_imported_fis_works_from_the_cli(tmp_path: Path) -> None:
    document = yaml.safe_load(FROM_FIS.read_text())
    for loop in document["controller"]["loops"]:
        loop["from_fis"] = str(TABLE_II)
    document["controller"]["loops"][1]["tune_rules"] = {"cells": "existing", "step": 0.3}
    document["baseline"]["gains"] = str(ROOT / "configs" / "gains" /
                                        "nasir2011_flc_baseline.yaml")
    for scenario in document["scenarios"]:
        scenario["duration"] = 2
        for channel in scenario["specs"].values():
            channel.pop("settling_time", None)
    document["optimiser"] = {"name": "cmaes", "budget": 8, "options": {"popsize": 4}}
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(document, sort_keys=False))
    run = tmp_path / "run"
    assert main(["tune", str(spec), "--out", str(run), "--skip-check", "--quiet"]) in (0, 1)
    gains = yaml.safe_load((run / "gains.yaml").read_text())["gains"]
    assert "tilt.rule.3.3" in gains and "position.ge" in gains
    assert main(["export", str(run), "--format", "fis"]) == 0
    exported = (run / "export" / "tilt.fis").read_text()
    assert "NumRules=35" in exported and "MF1='NB':'trapmf',[" in exported


# --------------------------------------------------------------------------- refusals

_AT = "controller.loops[0].from_fis: 'mine.fis' line"


@pytest.mark.parametrize("old, new, message", [
    ("NumInputs=2", "NumInputs=3", "line 5: NumInputs=3; tuner's FLCs have two inputs"),
    ("AndMethod='min'", "AndMethod='myand'", "line 8: AndMethod 'myand' is not supported"),
    ("ImpMethod='min'", "ImpMethod='custom'", "line 10: ImpMethod 'custom' is not supported"),
    ("DefuzzMethod='centroid'", "DefuzzMethod='lom'", "line 12: DefuzzMethod 'lom'"),
    ("MF2='NM':'trimf'", "MF2='NM':'gbellmf'", "line 19: unknown MF type 'gbellmf'"),
    ("MF4='ZE':'trimf',[-0.33333333333333337 0.0 0.33333333333333326]",
     "MF4='ZE':'gaussmf',[0.2 0.0]", "line 21: input 1 'e': mixes MF types"),
    ("Range=[-1.0 1.0]", "Range=[-1.0 2.0]", "line 16: input 1 'e': range [-1.0 2.0] is "
                                             "not symmetric"),
    ("MF3='NS'", "MF3='N S'", "line 20: set name 'N S': expected at most 16 letters"),
    ("MF3='NS'", "MF3='\x1b[2J'", "line 20: set name '\\x1b[2J': expected"),  # escaped
    ("1 1, 1 (1) : 1", "1 1, 1 (1) : 2", "line 51: OR rules are not supported"),
    ("1 1, 1 (1) : 1", "1 1, 1 (0.5) : 1", "line 51: rule weight 0.5 is not supported"),
])
def test_what_tuner_cannot_represent_is_refused_with_the_line(tmp_path: Path, capsys, old: str,
                                                             new: str, message: str) -> None:
    text = TABLE_II.read_text()
    assert old in text
    spec = _spec_with(tmp_path, text.replace(old, new, 1))
    assert main(["validate", str(spec)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"error: {_AT}") and message in err, err


def test_a_loop_with_from_fis_takes_no_sets_of_its_own(tmp_path: Path) -> None:
    spec = _spec_with(tmp_path, TABLE_II.read_text(), rules="generated")
    with pytest.raises(SpecError, match=r"controller\.loops\[0\]\.rules: a loop with "
                                        r"'from_fis' takes this from the \.fis file"):
        _problem(spec)


def test_a_missing_fis_file_names_the_key(tmp_path: Path) -> None:
    spec = _spec_with(tmp_path, TABLE_II.read_text())
    (tmp_path / "mine.fis").unlink()
    with pytest.raises(SpecError, match=r"controller\.loops\[0\]\.from_fis: 'mine\.fis'"):
        _problem(spec)
