"""A run's tuned controller as code and objects to deploy: C99, MATLAB, python-control.

``tuner export RUN --format c`` writes

- ``tuner_controller.h`` / ``tuner_controller.c``: the whole discrete controller (every PID
  and fuzzy loop, the mixing into the inputs, their limits and rate limits, the anti-windup)
  with the tuned constants, no dynamic memory, only ``<math.h>`` and ``<string.h>``, in
  ``double`` or ``float`` (``tuner_real``);
- ``test_vectors.csv``: every sample of every scenario of the run's closed loop, as the
  controller saw it (the measurements as its sensors read them, the references) and the
  commands tuner's own controller gave, written exactly (17 significant digits);
- ``test_main.c``: replays the vectors through the C step and prints the largest difference.

The C step takes the measurements as the microcontroller reads them: a sensor's quantum and
delay are the sensor's, so ``test_vectors.csv`` holds each measurement quantised and delayed
as tuner's controller saw it (noise included) and the C code does not quantise or delay
again. An input's rate limit is the controller's to respect, so the C step limits each
command's change and holds the integrators against it, as tuner does.

``--format matlab`` writes ``tuner_controller.m`` (each PID loop as a ``pid`` / ``pidstd``
object, or ``pid2`` / ``pidstd2`` with setpoint weights, with its sample time; the mixing as
a matrix) and ``--format control`` writes ``tuner_control.yaml``, a gains file that also
holds each PID loop's parallel gains and its discrete transfer functions, which
``tuner.control_loops`` turns into ``control.TransferFunction`` objects and ``tune --start``
reads as a start.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from tuner.controllers.fuzzy.inference import _centroid_weights
from tuner.controllers.fuzzy.loop import FuzzyLoop
from tuner.controllers.loops import LoopController, mixing_name
from tuner.controllers.pid import PIDLoop
from tuner.problem.problem import Problem
from tuner.records.folder import write_text

__all__ = ["FORMATS", "PRECISIONS", "Vectors", "c_identifier", "controller_c", "test_vectors",
           "vectors_csv", "test_main_c", "matlab_script", "control_document", "write_export"]

FORMATS = ("fis", "c", "matlab", "control")
PRECISIONS = ("double", "float")
#: The files ``--format c`` writes, in that order (``fis`` writes one ``<loop>.fis`` per loop).
C_FILES = ("tuner_controller.h", "tuner_controller.c", "test_vectors.csv", "test_main.c")
MATLAB_FILE = "tuner_controller.m"
CONTROL_FILE = "tuner_control.yaml"
_MODES = {"pd": "TUNER_PD", "pd+i": "TUNER_PD_I", "pi": "TUNER_PI"}
_SHAPES = {"triangle": "TUNER_TRIANGLE", "trapezoid": "TUNER_TRAPEZOID",
           "gaussian": "TUNER_GAUSSIAN"}
_DEFUZZIFICATION = {"centroid": "TUNER_CENTROID", "bisector": "TUNER_BISECTOR",
                    "mom": "TUNER_MOM"}


def c_identifier(name: str, taken: set[str] | None = None) -> str:
    """``name`` as an upper-case C identifier part: every character but ASCII letters and
    digits becomes ``_``, a leading digit gets ``_`` before it, at most 40 characters, and
    a suffix ``_2``, ``_3``, ... when ``taken`` already holds it (then it is added)."""
    base = re.sub(r"[^A-Za-z0-9]", "_", name).upper()[:40] or "_"
    base = "_" + base if base[0].isdigit() else base
    out, k = base, 1
    while taken is not None and out in taken:
        k += 1
        out = f"{base}_{k}"
    if taken is not None:
        taken.add(out)
    return out


def _comment(name: str) -> str:
    """``name`` safe inside a C, MATLAB or YAML comment, at most 60 characters: ASCII letters,
    digits, spaces and ``_.+-:()[]``, every other character ``_`` (so no comment mark, line
    break, trigraph or quote)."""
    return re.sub(r"[^A-Za-z0-9 _.+\-:()\[\]]", "_", name)[:60]


# --- test vectors ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Vectors:
    """One scenario's closed loop as the controller saw it.

    Attributes
    ----------
    scenario
        The scenario's name.
    t
        ``(N,)`` sample times, s (up to the end, or to the sample before a failure).
    y
        ``(N, L)`` what each loop read: the measurement plus its noise, quantised and
        delayed by the loop's sensor (signal units).
    r
        ``(N, L)`` each loop's reference (signal units).
    u
        ``(N, m)`` the commands tuner's controller gave (input units).
    """

    scenario: str
    t: np.ndarray
    y: np.ndarray
    r: np.ndarray
    u: np.ndarray


def test_vectors(problem: Problem, values: dict[str, float]) -> list[Vectors]:
    """The closed loop of the controller ``values`` on every scenario of ``problem``, simulated
    on NumPy: per scenario, what the controller read and what it commanded at each sample.

    A scenario whose plant fails (falls over) ends at the last sample before the failure,
    after which the simulation holds the inputs rather than stepping the controller.
    """
    numpy_problem = dataclasses.replace(problem, backend_request="numpy")
    trace = numpy_problem.simulate({n: np.array([float(v)]) for n, v in values.items()})
    schedule = problem.schedule
    noise = schedule.noise.transpose(1, 0, 2)  # (S, N + 1, L)
    measured = trace.outputs[:, :, problem.measured] + noise
    read = problem.controller.sensed(measured)
    dt = problem.controller.dt
    out = []
    for s, scenario in enumerate(problem.scenarios):
        end = int(round(scenario.duration / dt)) + 1
        end = min(end, int(np.searchsorted(trace.t, trace.failed_at[s], side="left")))
        out.append(Vectors(scenario.name, trace.t[:end], read[s, :end], trace.r[s, :end],
                           trace.u[s, :end]))
    return out


def _signal_names(controller: LoopController) -> tuple[list[str], list[str]]:
    """The C names of the measurement (and reference) columns, one per loop, and of the inputs."""
    taken: set[str] = set()
    ys = [c_identifier(signal, taken) for signal in controller.measured]
    taken = set()
    us = [c_identifier(name, taken) for name in controller.inputs]
    return ys, us


def vectors_csv(controller: LoopController, vectors: list[Vectors]) -> str:
    """``test_vectors.csv``: ``scenario`` (its index), ``t`` (s), then ``y_<SIGNAL>``,
    ``r_<SIGNAL>`` per loop and ``u_<INPUT>`` per input, one row per sample, every number
    with 17 significant digits (read back exactly)."""
    ys, us = _signal_names(controller)
    lines = [",".join(["scenario", "t"] + [f"y_{n}" for n in ys] + [f"r_{n}" for n in ys]
                      + [f"u_{n}" for n in us])]
    for s, v in enumerate(vectors):
        data = np.column_stack([v.t, v.y, v.r, v.u])
        lines += [f"{s}," + ",".join(f"{x:.17g}" for x in row) for row in data]
    return "\n".join(lines) + "\n"


# --- C ----------------------------------------------------------------------------------------

def _literal(value: float, precision: str) -> str:
    """A C literal that reads back as ``value`` (rounded to ``float`` for that precision, and
    ``HUGE_VAL`` / ``HUGE_VALF`` beyond the type's range)."""
    if precision == "float":
        with np.errstate(over="ignore"):
            value = np.float32(value)
    if np.isinf(value):
        infinity = "HUGE_VALF" if precision == "float" else "HUGE_VAL"
        return infinity if value > 0 else f"-{infinity}"
    if precision == "float":
        text = str(value)  # the shortest text that reads back as this float
        return text + ("f" if any(c in text for c in ".e") else ".0f")
    return repr(float(value))


def _array(name: str, values: np.ndarray, precision: str, kind: str = "tuner_real") -> str:
    values = np.ravel(values)
    if kind == "tuner_real":
        items = [_literal(float(v), precision) for v in values]
    else:
        items = [str(int(v)) for v in values]
    rows = [", ".join(items[k:k + 6]) for k in range(0, len(items), 6)]
    return f"static const {kind} {name}[{len(items)}] = {{\n    " + ",\n    ".join(rows) + "\n};\n"


def _fuzzy_system(loop: FuzzyLoop, values: dict[str, float], tag: str, precision: str
                  ) -> tuple[str, int, int]:
    """The constants of a fuzzy loop's system and its ``tuner_fuzzy_system``; with the
    largest number of sets and grid points it needs."""
    derived = loop.prepare({p: np.array([float(values[p])]) for p in loop.parameter_names})
    inference = derived[f"{loop.name}#inference"]
    system = loop.system
    n1, n2, n_out = system.first.size, system.second.size, system.output.size
    table = np.asarray(derived[f"{loop.name}#table"]).reshape(-1, n1, n2)[0]
    text = []
    fields = {"sugeno": int(system.kind == "sugeno"),
              "and_product": int(system.and_method == "product"),
              "implication_product": int(system.implication == "product"),
              "defuzzification": _DEFUZZIFICATION[system.defuzzification]}
    for label, partition, params in (("E", system.first, inference.first),
                                     ("DE", system.second, inference.second)):
        sets = {"shape": _SHAPES[partition.shape], "n": partition.size}
        for k, row in enumerate(params):
            sets[f"p{k}"] = f"{tag}_{label}_P{k}"
            text.append(_array(sets[f"p{k}"], np.ravel(np.asarray(row, dtype=float)), precision))
        for side, flags in (("open_left", partition.open_left),
                            ("open_right", partition.open_right)):
            sets[side] = f"{tag}_{label}_{side.upper()}"
            text.append(_array(sets[side], flags.astype(int), precision, "unsigned char"))
        fields["first" if label == "E" else "second"] = _initializer(sets, "    ")
    fields.update(n_out=n_out, rules=f"{tag}_RULES")
    text.append(_array(fields["rules"], table, precision, "int"))
    named: dict[str, np.ndarray] = {}
    if inference.singletons is not None:
        named["singletons"] = inference.singletons
    elif inference.triangle is not None:  # the exact centroid's coefficients
        area, moment, overlap = inference.triangle
        for group, arrays in (("area", area), ("moment", moment), ("overlap", overlap)):
            named.update({f"{group}{k}": a for k, a in enumerate(arrays)})
    else:  # the output sets on the grid
        named.update(zip(("area_weights", "moment_weights"), _grid_weights(system.grid)))
        named["grid"] = system.grid
        named["grid_sets"] = np.concatenate([np.broadcast_to(np.asarray(mu, dtype=float),
                                                             (1, system.resolution))[0]
                                             for mu in inference.output])
        fields["grid_size"] = system.resolution
    for key, data in named.items():
        fields[key] = f"{tag}_{key.upper()}"
        text.append(_array(fields[key], np.ravel(np.asarray(data, dtype=float)), precision))
    text.append(f"static const tuner_fuzzy_system {tag}_SYSTEM = {_initializer(fields, '')};\n")
    return "\n".join(text), max(n1, n2, n_out), int(fields.get("grid_size", 0))


def _initializer(fields: dict[str, str | int], indent: str) -> str:
    """A C99 designated initializer, one field a line (the others are 0 and NULL)."""
    inner = f",\n{indent}    ".join(f".{k} = {v}" for k, v in fields.items())
    return f"{{\n{indent}    {inner}\n{indent}}}"


def _grid_weights(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The area and moment weights of the samples on the output grid (the centroid of the
    piecewise-linear interpolant), the ones tuner's inference uses."""
    area, moment = _centroid_weights(grid.size)
    return area[:, 0], moment[:, 0]


_TYPES = """\
typedef struct {
    tuner_real kp, ki, kd, tf, b, c;
} tuner_pid;

typedef struct {
    int shape, n;
    const tuner_real *p0, *p1, *p2, *p3;
    const unsigned char *open_left, *open_right;
} tuner_partition;

typedef struct {
    int sugeno, and_product, implication_product, defuzzification;
    tuner_partition first, second;
    int n_out;
    const int *rules;
    const tuner_real *singletons;
    const tuner_real *area0, *area1, *moment0, *moment1, *moment2;
    const tuner_real *overlap0, *overlap1, *overlap2;
    const tuner_real *grid, *grid_sets, *area_weights, *moment_weights;
    int grid_size;
} tuner_fuzzy_system;

typedef struct {
    int mode;
    tuner_real ge, gde, gu, gi;
    const tuner_fuzzy_system *system;
} tuner_fuzzy;
"""


def _runtime(sections: set[str]) -> str:
    """The hand-written loop kinds (``controller_runtime.c``), the sections asked for."""
    text = resources.files("tuner.commands").joinpath("controller_runtime.c").read_text()
    parts = re.split(r"/\* section: (\w+) \*/\n", text)
    return parts[0] + "".join(body for name, body in zip(parts[1::2], parts[2::2])
                              if name in sections)


def controller_c(problem: Problem, values: dict[str, float], precision: str = "double"
                 ) -> tuple[str, str]:
    """``tuner_controller.h`` and ``tuner_controller.c`` of the controller ``values``.

    Raises
    ------
    ValueError
        For a precision other than ``double`` and ``float``.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision is double or float, not {precision!r}")
    controller = problem.controller
    ys, us = _signal_names(controller)
    taken: set[str] = set()
    tags = ["LOOP_" + c_identifier(loop.name, taken) for loop in controller.loops]
    lit = functools.partial(_literal, precision=precision)
    name = _comment(problem.name)
    header = [f"/* {name}: the controller tuner tuned, as C99 (tuner export --format c). */",
              "#ifndef TUNER_CONTROLLER_H", "#define TUNER_CONTROLLER_H", "",
              f"typedef {precision} tuner_real;",
              f"#define TUNER_DT {lit(controller.dt)}  /* sample time, s */",
              f"#define TUNER_N_Y {len(ys)}  /* measurements, one per loop */",
              f"#define TUNER_N_R {len(ys)}  /* references, one per loop */",
              f"#define TUNER_N_U {len(us)}  /* plant inputs */", ""]
    for j, (loop, y) in enumerate(zip(controller.loops, ys)):
        header.append(f"#define TUNER_Y_{y} {j}  /* loop {_comment(loop.name)} measures "
                      f"{_comment(controller.measured[j])} */")
    for j, y in enumerate(ys):
        header.append(f"#define TUNER_R_{y} {j}")
    for a, u in enumerate(us):
        header.append(f"#define TUNER_U_{u} {a}  /* input {_comment(controller.inputs[a])} */")
    header += ["", "/* Everything the controller remembers between samples: no other memory. */",
               "struct tuner_controller_state {",
               "    int started;  /* 0 until the first step, which starts the loops from its "
               "measurement */",
               f"    tuner_real loop[{len(tags)}][3];",
               f"    tuner_real previous[{len(us)}];  /* each input's last command */", "};",
               "typedef struct tuner_controller_state tuner_controller_state;", "",
               "/* Forget everything: the next step is the first. */",
               "void tuner_controller_init(tuner_controller_state *s);",
               "/* One sample, every TUNER_DT seconds: y[TUNER_N_Y] as the sensors read them, "
               "r[TUNER_N_R], the commands into u[TUNER_N_U]. */",
               "void tuner_controller_step(tuner_controller_state *s, const tuner_real *y, "
               "const tuner_real *r, tuner_real *u);", "", "#endif", ""]
    suffix = "f" if precision == "float" else ""
    source = [f"/* {name}: the controller tuner tuned (tuner export --format c). */",
              "#include <math.h>", "#include <string.h>", '#include "tuner_controller.h"', "",
              f"#define TUNER_REAL(x) x{'##f' if suffix else ''}",
              f"#define TUNER_FMIN fmin{suffix}", f"#define TUNER_FMAX fmax{suffix}",
              f"#define TUNER_EXP exp{suffix}", "#define TUNER_TINY TUNER_REAL(1e-12)",
              "enum { TUNER_TRIANGLE, TUNER_TRAPEZOID, TUNER_GAUSSIAN };",
              "enum { TUNER_CENTROID, TUNER_BISECTOR, TUNER_MOM };",
              "enum { TUNER_PD, TUNER_PD_I, TUNER_PI };", "", _TYPES]
    most_sets, most_grid, constants = 1, 1, []
    sections = {"common"}
    for loop, tag in zip(controller.loops, tags):
        constants.append(f"/* loop {_comment(loop.name)} */")
        if isinstance(loop, PIDLoop):
            sections.add("pid")
            kp, ki, kd, tf = loop.parallel(values)
            b, c = loop.weights(values)
            constants.append(f"/* {loop.form} form, as its parallel equivalent */")
            gains = dict(zip(("kp", "ki", "kd", "tf", "b", "c"),
                             (lit(v) for v in (kp, ki, kd, tf, b, c))))
            constants.append(f"static const tuner_pid {tag} = {_initializer(gains, '')};")
        else:
            sections.add("fuzzy")
            text, sets, grid = _fuzzy_system(loop, values, tag, precision)
            most_sets, most_grid = max(most_sets, sets), max(most_grid, grid)
            constants.append(text)
            gains = {"mode": _MODES[loop.mode]}
            gains.update((g, lit(values[f"{loop.name}.{g}"])) for g in ("ge", "gde", "gu", "gi")
                         if f"{loop.name}.{g}" in values)
            gains["system"] = f"&{tag}_SYSTEM"
            constants.append(f"static const tuner_fuzzy {tag} = {_initializer(gains, '')};")
        low, high = loop.output_limits
        constants.append(f"#define {tag}_LOW ({lit(low)})")
        constants.append(f"#define {tag}_HIGH ({lit(high)})")
        constants.append("")
    source += [f"#define TUNER_MAX_SETS {most_sets}", f"#define TUNER_MAX_GRID {most_grid}", ""]
    source += constants
    source.append(_runtime(sections))
    source += _step(problem, values, tags, precision)
    return "\n".join(header), "\n".join(source)


def _step(problem: Problem, values: dict[str, float], tags: list[str], precision: str
          ) -> list[str]:
    """``tuner_controller_init`` and ``tuner_controller_step``, written out loop by loop."""
    controller = problem.controller
    lit = functools.partial(_literal, precision=precision)
    n, m = len(controller.loops), len(controller.inputs)
    rated = {a for a, rate in enumerate(controller.rate_limits or ()) if np.isfinite(rate)}
    out = ["void tuner_controller_init(tuner_controller_state *s)", "{",
           "    memset(s, 0, sizeof *s);", "}", "",
           "void tuner_controller_step(tuner_controller_state *s, const tuner_real *y, "
           "const tuner_real *r, tuner_real *u)", "{",
           f"    tuner_real raw[{n}], out[{n}], push[{n}], total, saturation[{m}];",
           "    if (!s->started) {"]
    for j, (loop, tag) in enumerate(zip(controller.loops, tags)):
        out.append(f"        pid_start(&{tag}, s->loop[{j}], y[{j}], r[{j}]);"
                   if isinstance(loop, PIDLoop) else
                   f"        fuzzy_start(s->loop[{j}], y[{j}], r[{j}]);")
    out += ["        s->started = 1;", "    }"]
    for j, (loop, tag) in enumerate(zip(controller.loops, tags)):
        out.append(f"    /* loop {_comment(loop.name)} */")
        if isinstance(loop, PIDLoop):
            out.append(f"    raw[{j}] = pid_output(&{tag}, s->loop[{j}], y[{j}], r[{j}]);")
            out.append(f"    push[{j}] = pid_push(&{tag}, y[{j}], r[{j}]);")
        else:
            out.append(f"    raw[{j}] = fuzzy_output(&{tag}, s->loop[{j}], y[{j}], r[{j}], "
                       f"&push[{j}]);")
            out.append(f"    push[{j}] = fuzzy_push(&{tag}, push[{j}], y[{j}], r[{j}]);")
        out.append(f"    out[{j}] = clip(raw[{j}], {tag}_LOW, {tag}_HIGH);")
    index = {loop.name: j for j, loop in enumerate(controller.loops)}
    offsets = controller.feedforward or (0.0,) * m
    for a, (name, (low, high), offset) in enumerate(zip(controller.inputs,
                                                        controller.input_limits, offsets)):
        terms = "".join(f" + {lit(values[mixing_name(name, l)])} * out[{index[l]}]"
                        for act, l in controller.mixing if act == name)
        out.append(f"    /* input {_comment(name)}: feedforward and mixing, limits */")
        out.append(f"    total = {lit(offset)}{terms};")
        out.append(f"    u[{a}] = clip(total, {lit(low)}, {lit(high)});")
        if a in rated:
            step = controller.rate_limits[a] * controller.dt
            out.append(f"    u[{a}] = s->previous[{a}] + clip(u[{a}] - s->previous[{a}], "
                       f"{lit(-step)}, {lit(step)});  /* rate limit */")
            out.append(f"    s->previous[{a}] = u[{a}];")
            out.append(f"    saturation[{a}] = direction(total, u[{a}], u[{a}]);")
        else:
            out.append(f"    saturation[{a}] = direction(total, {lit(low)}, {lit(high)});")
    inputs = {name: a for a, name in enumerate(controller.inputs)}
    out.append("    /* anti-windup: hold an integrator whose push deepens a saturation of its "
               "own output or of an input it feeds */")
    for j, (loop, tag) in enumerate(zip(controller.loops, tags)):
        blocked = [f"direction(raw[{j}], {tag}_LOW, {tag}_HIGH) * push[{j}] > 0"]
        blocked += [f"saturation[{inputs[a]}] * {lit(values[mixing_name(a, l)])} * push[{j}] > 0"
                    for a, l in controller.mixing if l == loop.name]
        condition = "\n                    || ".join(blocked)
        if isinstance(loop, PIDLoop):
            out.append(f"    pid_advance(s->loop[{j}], y[{j}], r[{j}],\n"
                       f"                {condition});")
        else:
            out.append(f"    fuzzy_advance(&{tag}, s->loop[{j}], out[{j}], y[{j}], r[{j}],\n"
                       f"                  {condition});")
    out += ["}", ""]
    return out


_TEST_MAIN = r"""/* Replays test_vectors.csv through tuner_controller_step and prints the largest
 * difference from tuner's commands (tuner export --format c). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "tuner_controller.h"

int main(int argc, char **argv)
{
    char line[65536];
    FILE *file = fopen(argc > 1 ? argv[1] : "test_vectors.csv", "r");
    tuner_controller_state state;
    tuner_real y[TUNER_N_Y], r[TUNER_N_R], u[TUNER_N_U];
    double expected[TUNER_N_U], largest = 0.0, scale = 1.0;
    long scenario = -1, rows = 0;
    if (file == NULL || fgets(line, sizeof line, file) == NULL) {
        fprintf(stderr, "cannot read the test vectors\n");
        return 2;
    }
    while (fgets(line, sizeof line, file) != NULL) {
        char *at = line;
        long current = strtol(at, &at, 10);
        int k;
        strtod(at + 1, &at);  /* t */
        for (k = 0; k < TUNER_N_Y; ++k) y[k] = (tuner_real)strtod(at + 1, &at);
        for (k = 0; k < TUNER_N_R; ++k) r[k] = (tuner_real)strtod(at + 1, &at);
        for (k = 0; k < TUNER_N_U; ++k) expected[k] = strtod(at + 1, &at);
        if (current != scenario) {
            tuner_controller_init(&state);
            scenario = current;
        }
        tuner_controller_step(&state, y, r, u);
        for (k = 0; k < TUNER_N_U; ++k) {
            double difference = fabs((double)u[k] - expected[k]);
            if (!(difference <= largest)) largest = difference;
            if (fabs(expected[k]) > scale) scale = fabs(expected[k]);
        }
        ++rows;
    }
    fclose(file);
    printf("samples %ld largest difference %.3e relative %.3e\n", rows, largest, largest / scale);
    return 0;
}
"""


def test_main_c() -> str:
    """``test_main.c``: replays ``test_vectors.csv`` (the path its first argument, by
    default the file beside it) and prints ``samples N largest difference D relative R``
    (R: D over the largest command, or over 1 when every command is smaller)."""
    return _TEST_MAIN


# --- MATLAB and python-control ---------------------------------------------------------------

def _pid_loops(problem: Problem) -> list[PIDLoop]:
    """The controller's PID loops, in order."""
    return [loop for loop in problem.controller.loops if isinstance(loop, PIDLoop)]


def matlab_script(problem: Problem, values: dict[str, float]) -> str:
    """``tuner_controller.m``: each PID loop as a discrete ``pid`` / ``pidstd`` object (``pid2``
    / ``pidstd2`` with setpoint weights other than 1) with forward-Euler integral and
    backward-Euler filtered derivative, as tuner steps it, named ``C_<loop>``; the mixing
    as the matrix ``M`` (inputs by loops) with the feedforward ``F`` and the input limits.

    In GNU Octave, whose control package has no discretisation formulas for ``pid``, each
    ``C_<loop>`` is the same transfer function built from ``z = tf('z', Ts)``.
    """
    controller = problem.controller
    taken: set[str] = set()
    lines = [f"% {_comment(problem.name)}: the PID loops tuner tuned and their mixing "
             "(tuner export --format matlab).",
             "% Each loop's output is u = C_r(z) r - C(z) y; with b = c = 1 it is C(z) e.",
             f"Ts = {controller.dt!r};  % sample time, s",
             "octave = exist('OCTAVE_VERSION', 'builtin') > 0;",
             "if octave, z = tf('z', Ts); end",
             "formulas = {'IFormula', 'ForwardEuler', 'DFormula', 'BackwardEuler'};"]
    for j, loop in enumerate(controller.loops):
        if not isinstance(loop, PIDLoop):
            continue
        name = c_identifier(loop.name, taken).lower()
        kp, ki, kd, tf = (float(v) for v in loop.parallel(values))
        b, c = (float(v) for v in loop.weights(values))
        p = {t: float(values[f"{loop.name}.{t}"]) for t in loop.terms}
        lines.append(f"% loop {_comment(loop.name)}: {loop.form} form, measures "
                     f"{_comment(controller.measured[j])}")
        weights = "" if b == 1.0 and c == 1.0 else "2"
        extra = "" if not weights else f", {b!r}, {c!r}"
        if loop.form == "standard":
            ti = p.get("ti", float("inf"))
            n = p.get("n", float("inf"))
            args = f"{p['kp']!r}, {_m(ti)}, {p['td']!r}, {_m(n)}{extra}, Ts"
            matlab = f"pidstd{weights}({args}, formulas{{:}})"
        else:
            if loop.form == "series":
                lines.append("% the series form as its parallel equivalent")
            matlab = f"pid{weights}({kp!r}, {ki!r}, {kd!r}, {tf!r}{extra}, Ts, formulas{{:}})"
        octave = (f"{kp!r} + {ki!r} * Ts / (z - 1) + {kd!r} * (z - 1) / "
                  f"(({tf!r} + Ts) * z - {tf!r})")
        lines += [f"if octave, C_{name} = {octave};",
                  f"else, C_{name} = {matlab}; end"]
    inputs = ", ".join(f"'{_comment(a)}'" for a in controller.inputs)
    loops = ", ".join(f"'{_comment(loop.name)}'" for loop in controller.loops)
    matrix = np.zeros((len(controller.inputs), len(controller.loops)))
    index = {loop.name: j for j, loop in enumerate(controller.loops)}
    for a, l in controller.mixing:
        matrix[controller.inputs.index(a), index[l]] = values[mixing_name(a, l)]
    offsets = controller.feedforward or (0.0,) * len(controller.inputs)
    lines += ["% mixing: input a receives F(a) + M(a, :) * loop outputs, clipped to its limits",
              f"inputs = {{{inputs}}};", f"loops = {{{loops}}};",
              "M = [" + "; ".join(" ".join(repr(float(v)) for v in row) for row in matrix) + "];",
              "F = [" + "; ".join(repr(float(v)) for v in offsets) + "];",
              "limits = [" + "; ".join(f"{_m(lo)} {_m(hi)}" for lo, hi in controller.input_limits)
              + "];", ""]
    return "\n".join(lines)


def _m(value: float) -> str:
    """A MATLAB number (``Inf`` for infinity)."""
    return ("Inf" if value > 0 else "-Inf") if np.isinf(value) else repr(float(value))


def control_document(problem: Problem, values: dict[str, float]) -> dict[str, dict]:
    """``tuner_control.yaml``'s content: ``gains`` (every parameter of the run's controller, so
    the file serves ``tune --start`` and ``evaluate --gains``), ``parallel`` (each PID loop's
    continuous parallel gains) and ``transfer``: per PID loop its sample time ``dt`` (s) and
    ``C(z)`` (``numerator``, ``denominator``) and ``C_r(z)`` (``reference_numerator``,
    ``reference_denominator``), coefficients from the highest power of z down, with
    ``u = C_r(z) r - C(z) y`` while the limits are inactive."""
    transfer = {}
    for loop in _pid_loops(problem):
        num, den = loop.transfer(values)
        rnum, rden = loop.reference_transfer(values)
        transfer[loop.name] = {"dt": float(loop.dt),
                               "numerator": [float(v) for v in num],
                               "denominator": [float(v) for v in den],
                               "reference_numerator": [float(v) for v in rnum],
                               "reference_denominator": [float(v) for v in rden]}
    return {"gains": {n: float(values[n]) for n in problem.controller.parameter_names},
            "parallel": problem.controller.parallel_equivalents(values),
            "transfer": transfer}


def write_export(problem: Problem, values: dict[str, float], fmt: str, target: Path,
                 precision: str = "double") -> list[Path]:
    """Write the ``c``, ``matlab`` or ``control`` export of the controller ``values`` into the
    folder ``target``; the paths written.

    Raises
    ------
    ValueError
        For another format or precision, or ``matlab`` / ``control`` without a PID loop.
    """
    if fmt == "c":
        header, source = controller_c(problem, values, precision)
        texts = [header, source, vectors_csv(problem.controller, test_vectors(problem, values)),
                 test_main_c()]
        paths = [target / name for name in C_FILES]
    elif fmt in ("matlab", "control"):
        if not _pid_loops(problem):
            raise ValueError(f"--format {fmt} exports PID loops, and the run's controller "
                             "has none")
        if fmt == "matlab":
            texts, paths = [matlab_script(problem, values)], [target / MATLAB_FILE]
        else:
            document = control_document(problem, values)
            texts = [f"# {_comment(problem.name)}: the PID loops tuner tuned "
                     "(tuner export --format control)\n"
                     + yaml.safe_dump(document, sort_keys=False)]
            paths = [target / CONTROL_FILE]
    else:
        raise ValueError(f"format is c, matlab or control, not {fmt!r}")
    for path, text in zip(paths, texts):
        write_text(path, text)
    return paths
