"""``tuner export --format c``: the C99 controller compiles with ``-Wall -Werror -pedantic`` and
replays tuner's own closed loop, sample by sample, within 1e-12 (PID) and 1e-9 (fuzzy) in
double precision and 1e-4 of the largest command in float; names from a spec never reach the C
code as code.

The oracle is tuner's NumPy controller stepping the run's closed loop (``test_vectors.csv``);
the recorded traces of the run confirm that the vectors are that run's closed loop.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

import tuner
from tuner.cli import main
from tuner.commands.export import c_identifier, controller_c, write_export
from tuner.controllers.fuzzy.fis import write_fis
from tuner.controllers.fuzzy.loop import FuzzyLoop
from tuner.records.filenames import file_stems

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc) on this machine")
PID_BOUND, FUZZY_BOUND, FLOAT_BOUND = 1e-12, 1e-9, 1e-4


def replay(folder: Path) -> tuple[int, float, float]:
    """Compile the export in ``folder`` with the strict flags, run its test_main; the samples,
    largest difference and largest relative difference it prints."""
    binary = folder / "replay"
    built = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                            "-o", str(binary), str(folder / "test_main.c"),
                            str(folder / "tuner_controller.c"), "-lm"],
                           capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    ran = subprocess.run([str(binary), str(folder / "test_vectors.csv")], capture_output=True,
                         text=True, check=True)
    found = re.fullmatch(r"samples (\d+) largest difference (\S+) relative (\S+)\n", ran.stdout)
    assert found, ran.stdout
    return int(found[1]), float(found[2]), float(found[3])


def bound(problem: tuner.api.Problem) -> float:
    fuzzy = any(isinstance(loop, FuzzyLoop) for loop in problem.controller.loops)
    return FUZZY_BOUND if fuzzy else PID_BOUND


def vectors(folder: Path) -> dict[str, np.ndarray]:
    with open(folder / "test_vectors.csv") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, k] for k, name in enumerate(rows[0])}


def recorded_vectors(run: Path, problem: tuner.api.Problem, samples: list[int]) -> str:
    """``test_vectors.csv`` made of the run's recorded traces: each loop's measured signal and
    reference, each input's command, the first ``samples[s]`` of scenario s (the samples the
    controller stepped: to the scenario's end or the plant's failure)."""
    ys = [c_identifier(signal, set()) for signal in problem.controller.measured]
    us = [c_identifier(name, set()) for name in problem.controller.inputs]
    lines = [",".join(["scenario", "t"] + [f"y_{n}" for n in ys] + [f"r_{n}" for n in ys]
                      + [f"u_{n}" for n in us])]
    for s, stem in enumerate(file_stems(sc.name for sc in problem.scenarios)):
        with open(run / "traces" / f"tuned_{stem}.csv") as f:
            rows = list(csv.DictReader(f))
        for row in rows[:samples[s]]:
            values = ([row["t"]] + [row[m] for m in problem.controller.measured]
                      + [row[f"{m}_ref"] for m in problem.controller.measured]
                      + [row[u] for u in problem.controller.inputs])
            lines.append(",".join([str(s), *values]))
    return "\n".join(lines) + "\n"


# --- every shipped config family, from a short tune -------------------------------------------

FAMILIES = ["balancing_robot_pid", "balancing_robot_flc",
            pytest.param("linear_third_order_pidstd", marks=pytest.mark.slow),
            pytest.param("mimo_state_space_pid", marks=pytest.mark.slow),
            pytest.param("balancing_robot_pid_noisy", marks=pytest.mark.slow),
            pytest.param("balancing_robot_flc_smooth", marks=pytest.mark.slow),
            pytest.param("double_pendulum_pdpid", marks=pytest.mark.slow),
            pytest.param("double_pendulum_flc", marks=pytest.mark.slow)]


@needs_cc
@pytest.mark.parametrize("config", FAMILIES)
def test_a_tuned_run_exports_c_that_replays_its_closed_loop(config: str, tmp_path: Path) -> None:
    result = tuner.tune(CONFIGS / f"{config}.yaml", budget=4, seed=1, out=tmp_path / "run",
                        check=False, baselines=False, report=False)
    assert main(["export", str(result.run_dir), "--format", "c"]) == 0
    folder = result.run_dir / "export"
    _, problem, values = tuner.api.load_run(result.run_dir)
    samples, largest, _ = replay(folder)
    expected = sum(int(round(sc.duration / problem.controller.dt)) + 1
                   for sc in problem.scenarios)
    assert 0 < samples <= expected
    assert largest <= bound(problem)

    # the vectors are the run's closed loop: its recorded traces
    data = vectors(folder)
    stems = file_stems(sc.name for sc in problem.scenarios)
    for s, stem in enumerate(stems):
        with open(result.run_dir / "traces" / f"tuned_{stem}.csv") as f:
            rows = list(csv.reader(f))
        trace = {name: np.array([float(r[k]) for r in rows[1:]]) for k, name in
                 enumerate(rows[0])}
        mine = data["scenario"] == s
        n = int(mine.sum())
        for a, name in enumerate(problem.controller.inputs):
            recorded = trace[name][:n]
            exported = data[f"u_{c_identifier(name)}"][mine]
            np.testing.assert_allclose(exported, recorded, rtol=1e-8,
                                       atol=1e-8 * max(1.0, np.abs(recorded).max()))
        if not problem.controller.quanta and not np.any(problem.schedule.noise):
            for j, signal in enumerate(problem.controller.measured):
                np.testing.assert_allclose(data[f"y_{c_identifier(signal)}"][mine],
                                           trace[signal][:n], rtol=1e-8, atol=1e-12)

    if not problem.controller.quanta and not np.any(problem.schedule.noise):
        # the C controller driven by the run's recorded measurements and references gives
        # the recorded commands: the code is the controller that was tuned
        replayed = tmp_path / "recorded"
        shutil.copytree(folder, replayed)
        counts = [int((data["scenario"] == s).sum()) for s in range(problem.n_scenarios)]
        (replayed / "test_vectors.csv").write_text(
            recorded_vectors(result.run_dir, problem, counts))
        assert replay(replayed)[1] <= bound(problem)

    float_dir = tmp_path / "float"
    tuner.export(result.run_dir, "c", precision="float", out=float_dir)
    assert "typedef float tuner_real;" in (float_dir / "tuner_controller.h").read_text()
    assert replay(float_dir)[2] <= FLOAT_BOUND


# --- every loop kind, set shape and defuzzification ------------------------------------------

def robot_flc() -> dict:
    spec = yaml.safe_load((CONFIGS / "balancing_robot_flc.yaml").read_text())
    for key in ("baseline", "compare"):   # files beside the config
        spec.pop(key)
    return spec


def variant(**tilt: object) -> dict:
    """The FLC robot with its tilt loop changed (keys set, None removes one)."""
    spec = robot_flc()
    loop = spec["controller"]["loops"][1]
    for key, value in tilt.items():
        if value is None:
            loop.pop(key, None)
        else:
            loop[key] = copy.deepcopy(value)
    return spec


SETS = ["NB", "NM", "NS", "ZE", "PS", "PM", "PB"]
TRAPEZOIDS = {"e": {"sets": SETS, "shape": "trapezoid", "spread": 0.3},
              "de": {"sets": SETS, "shape": "trapezoid", "spread": 0.2}}
GAUSSIANS = {"e": {"sets": SETS, "shape": "gaussian", "spread": 0.6},
             "de": {"sets": SETS, "shape": "gaussian", "spread": 0.5}}
VARIANTS = {
    "product implication, exact centroid": dict(**{"and": "product"}, implication="product"),
    "trapezoid inputs, gaussian output on the grid": dict(
        inputs=TRAPEZOIDS, output={"sets": SETS, "shape": "gaussian", "spread": 0.5}),
    "bisector": dict(defuzzification="bisector", resolution=101),
    "mean of maximum, trapezoid output": dict(
        defuzzification="mom", implication="product",
        output={"sets": SETS, "shape": "trapezoid", "spread": 0.4}),
    "sugeno, gaussian inputs, PI-like": dict(
        inference="sugeno", mode="pi", gi=None, implication=None, defuzzification=None,
        tune_rules=None, inputs=GAUSSIANS, gu={"bounds": [-6000, -100], "initial": -1200},
        output={"sets": SETS, "singletons": [-1, -0.6, -0.2, 0, 0.3, 0.7, 1]}),
    "PD-like, gaussian output centroid, product and": dict(
        mode="pd", gi=None, **{"and": "product"},
        output={"sets": SETS, "shape": "gaussian", "spread": 0.7}),
}


@needs_cc
@pytest.mark.parametrize("name", list(VARIANTS))
def test_every_fuzzy_kind_replays_within_the_fuzzy_bound(name: str, tmp_path: Path) -> None:
    problem = tuner.build_problem(variant(**VARIANTS[name]))
    values = dict(problem.values)
    write_export(problem, values, "c", tmp_path)
    samples, largest, _ = replay(tmp_path)
    assert samples > 50   # the PI-like start lets the robot fall after half a second
    assert largest <= FUZZY_BOUND


@needs_cc
def test_a_loop_read_from_a_fis_file_replays_its_explicit_sets(tmp_path: Path) -> None:
    spec = robot_flc()
    problem = tuner.build_problem(copy.deepcopy(spec))
    fis = tmp_path / "tilt.fis"
    fis.write_text(write_fis(problem.controller.loops[1], dict(problem.values), "tilt"))
    tilt = spec["controller"]["loops"][1]
    for key in ("inputs", "output", "rules", "tune_rules", "inference", "and", "implication",
                "defuzzification"):
        tilt.pop(key)
    tilt["from_fis"] = str(fis)
    problem = tuner.build_problem(spec)
    assert problem.controller.loops[1].system.first.is_explicit
    write_export(problem, dict(problem.values), "c", tmp_path / "c")
    samples, largest, _ = replay(tmp_path / "c")
    assert samples > 20 and largest <= FUZZY_BOUND


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("config", sorted(p.stem for p in CONFIGS.glob("*.yaml")))
def test_every_shipped_config_s_start_replays(config: str, tmp_path: Path) -> None:
    problem = tuner.build_problem(CONFIGS / f"{config}.yaml")
    write_export(problem, dict(problem.values), "c", tmp_path)
    assert replay(tmp_path)[1] <= bound(problem)


FORMS = {"series": {"form": "series"},
         "standard without ti and n": {"ti": None, "n": None},
         "series without n, tuned c": {"form": "series", "n": None,
                                       "c": {"bounds": [0, 1], "initial": 0.4}},
         "parallel with a filter": {"form": None, "ti": None, "td": None, "n": None,
                                    "ki": {"bounds": [0, 5]}, "kd": {"bounds": [0, 1]},
                                    "derivative_filter": 0.05}}


@needs_cc
@pytest.mark.parametrize("form", list(FORMS))
def test_every_pid_form_replays_exactly(form: str, tmp_path: Path) -> None:
    spec = yaml.safe_load((CONFIGS / "linear_third_order_pidstd.yaml").read_text())
    loop = spec["controller"]["loops"][0]
    for key, value in FORMS[form].items():
        if value is None:
            loop.pop(key)
        else:
            loop[key] = value
    problem = tuner.build_problem(spec)
    write_export(problem, dict(problem.values), "c", tmp_path)
    samples, largest, _ = replay(tmp_path)
    assert samples > 100 and largest <= PID_BOUND


@needs_cc
def test_a_rate_limit_and_feedforward_and_weights_replay_exactly(tmp_path: Path) -> None:
    problem = tuner.build_problem(CONFIGS / "linear_third_order_pidstd.yaml")
    controller = problem.controller
    loop = dataclasses.replace(controller.loops[0], b=0.6, c=0.25)
    limits = tuple((low / 4, high / 4) for low, high in controller.input_limits)
    controller = dataclasses.replace(controller, loops=(loop,), input_limits=limits,
                                     feedforward=(0.1,) * len(controller.inputs),
                                     rate_limits=(2.0,) * len(controller.inputs),
                                     quanta=(0.01,), delays=(2,))
    problem = dataclasses.replace(problem, controller=controller)
    write_export(problem, dict(problem.values), "c", tmp_path)
    samples, largest, _ = replay(tmp_path)
    assert samples > 100 and largest <= PID_BOUND
    data = vectors(tmp_path)
    u = data[f"u_{c_identifier(controller.inputs[0])}"]
    for s in np.unique(data["scenario"]):
        moves = np.abs(np.diff(u[data["scenario"] == s]))
        assert moves.max() == pytest.approx(2.0 * controller.dt)   # the rate limit binds


# --- names from a spec are data, never code ---------------------------------------------------

HOSTILE = ["*/ #include <stdio.h> /*", "a\nb", "??/", "x'); system('ls'); %", "9lives",
           "TUNER_DT", "naïve \u202e", '"quoted"', "a b", "a-b"]


@needs_cc
def test_hostile_names_become_identifiers_and_comments(tmp_path: Path) -> None:
    problem = tuner.build_problem(CONFIGS / "mimo_state_space_pid.yaml")
    controller = problem.controller
    loops = {loop.name: HOSTILE[k] for k, loop in enumerate(controller.loops)}
    inputs = {name: HOSTILE[-1 - k] for k, name in enumerate(controller.inputs)}

    def renamed(name: str) -> str:
        parts = name.split(".")
        if parts[0] == "mix":
            return f"mix.{inputs[parts[1]]}.{loops[parts[2]]}"
        return f"{loops[parts[0]]}.{parts[1]}"

    new = dataclasses.replace(
        controller, loops=tuple(dataclasses.replace(loop, name=loops[loop.name])
                                for loop in controller.loops),
        measured=tuple(HOSTILE[k + 3] for k in range(len(controller.measured))),
        inputs=tuple(inputs[name] for name in controller.inputs),
        mixing=tuple((inputs[a], loops[j]) for a, j in controller.mixing))
    problem = dataclasses.replace(problem, controller=new, name="*/ evil(); /* ??/")
    values = {renamed(n): v for n, v in problem.values.items()}
    for fmt in ("c", "matlab", "control"):
        write_export(problem, values, fmt, tmp_path)
    samples, largest, _ = replay(tmp_path)   # -Werror: no stray comment, trigraph or token
    assert largest <= PID_BOUND
    for name in ("tuner_controller.h", "tuner_controller.c"):
        text = (tmp_path / name).read_text()
        assert text.count("/*") == text.count("*/") and "??" not in text
        assert "evil();" not in text and "\u202e" not in text
    header = (tmp_path / "tuner_controller.h").read_text()
    assert "#define TUNER_Y__9LIVES 1" in header
    macros = re.findall(r"#define (TUNER_\w+)", header)
    assert len(set(macros)) == len(macros)
    script = (tmp_path / "tuner_controller.m").read_text()
    assert "system('ls')" not in script and "evil();" not in script
    assert all(line.startswith(("%", "if ", "else", "Ts", "octave", "formulas", "inputs",
                                "loops", "M =", "F =", "limits", ""))
               for line in script.splitlines())
    document = yaml.safe_load((tmp_path / "tuner_control.yaml").read_text())
    assert set(document["transfer"]) == set(loops.values())
    assert set(document["gains"]) == set(values)


def test_identifiers_are_sanitised_and_unique() -> None:
    taken: set[str] = set()
    assert [c_identifier(n, taken) for n in ["a-b", "a b", "A_B", "1x", "", "é"]] == [
        "A_B", "A_B_2", "A_B_3", "_1X", "_", "__2"]
    assert all(re.fullmatch(r"[A-Z_][A-Z0-9_]*", c_identifier(n)) for n in HOSTILE)


def test_only_math_and_string_are_included() -> None:
    problem = tuner.build_problem(CONFIGS / "balancing_robot_flc.yaml")
    header, source = controller_c(problem, dict(problem.values), "double")
    assert re.findall(r"#include (\S+)", source) == ["<math.h>", "<string.h>",
                                                     '"tuner_controller.h"']
    assert "#include" not in header
    assert "malloc" not in source
