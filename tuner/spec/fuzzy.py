"""Second pass over a ``type: flc`` loop: sets, rule table, what is tuned.

```yaml
- name: tilt
  type: flc
  mode: pd                 # pd | pd+i | pi
  measure: theta
  inference: mamdani       # mamdani | sugeno
  and: min                 # min | product
  implication: min         # min | product (mamdani)
  defuzzification: centroid  # centroid | bisector | mom (mamdani)
  resolution: 201          # output grid points (bisector, mom, non-triangle centroid)
  inputs:
    e:  {sets: [NB, NM, NS, ZE, PS, PM, PB], shape: triangle, tune: true, symmetric: true}
    de: {sets: [NB, NM, NS, ZE, PS, PM, PB], shape: gaussian, spread: 0.6}
  output: {sets: [NB, NM, NS, ZE, PS, PM, PB], shape: triangle}
  rules: generated         # or a table: one row per set of de, one column per set of e
  tune_rules: true         # every cell with a rule becomes an integer parameter, or
                           # {cells: all | existing, start: table | generated}
  ge: {bounds: [0.5, 20], log: true}
  gde: 0.1
  gu: {bounds: [-40, 0]}
```
``from_fis: controller.fis`` instead takes the sets, rules and methods from a MATLAB
``.fis`` file, read relative to the spec's folder with the same limits as the spec;
its ranges give the scaling gains' defaults and search starts (see ``_imported``).
What tuner cannot represent is refused naming the file's line. A variable's ``centres`` may be
given (ordered, in ``[-1, 1]``); else they are even. With ``tune: true`` its
centres are searched as positive gaps (``symmetric`` halves them about 0). A
Sugeno output lists ``singletons`` (values or ranges) per set.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from tuner.controllers.fuzzy.inference import FuzzySystem, Partition, generated_rules
from tuner.controllers.fuzzy.loop import FuzzyStructure
from tuner.errors import SpecError, listed, shown
from tuner.controllers.fuzzy.fis import read_fis
from tuner.spec import schema
from tuner.spec.safe_yaml import child_path
from tuner.spec.sections import read_value
from tuner.spec.files import referenced_file
from tuner.model.values import Tunable, Value

__all__ = ["read_fuzzy"]

_NO_RULE = (None, "-", "", ".")
#: Keys a loop with ``from_fis:`` takes from the file instead.
_FROM_FIS = ("inputs", "output", "rules", "inference", "and", "implication",
             "defuzzification", "resolution")
_SUGENO_OUTPUT = {"sets", "singletons"}


def read_fuzzy(model: schema.FuzzyLoop, path: str,
               base_dir: Path) -> tuple[dict[str, Value], FuzzyStructure]:
    """The parameters (names within the loop) and the structure of a fuzzy loop.

    ``base_dir`` is the spec's folder, where a ``from_fis:`` file is looked for.
    """
    given = {type(model).model_fields[name].alias or name for name in model.model_fields_set}
    if model.mode != "pd+i" and model.gi is not None:
        raise SpecError(child_path(path, "gi"), "only a pd+i loop has an integral gain gi")
    if model.from_fis is not None:
        return _imported(model, path, base_dir, given)
    for key in ("inputs", "output", "ge", "gde", "gu") + (("gi",) if model.mode == "pd+i"
                                                           else ()):
        if getattr(model, key) is None:
            raise SpecError(child_path(path, key), "required key is missing (or give 'from_fis')")
    sugeno = model.inference == "sugeno"
    inputs = child_path(path, "inputs")
    output = child_path(path, "output")
    parameters: dict[str, Value] = {}
    centres: dict[str, np.ndarray | None] = {}
    symmetric: dict[str, bool] = {}
    gaps: dict[str, int] = {}
    partitions = []
    variables = [("e", model.inputs.e, child_path(inputs, "e")),
                 ("de", model.inputs.de, child_path(inputs, "de"))]
    if not sugeno:
        variables.append(("out", model.output, output))
    for var, variable, where in variables:
        if variable.singletons is not None:
            raise SpecError(child_path(where, "singletons"),
                            "only the output of a sugeno loop has singletons")
        partition, fixed, sym, params = _variable(var, variable, where)
        partitions.append(partition)
        centres[var], symmetric[var] = fixed, sym
        if fixed is None:
            gaps[var] = sum(1 for name in params if ".gap" in name)
        parameters.update(params)
    if sugeno:
        extra = sorted(model.output.model_fields_set - _SUGENO_OUTPUT)
        if extra:
            raise SpecError(child_path(output, extra[0]),
                            "a sugeno output has only sets and singletons")
        labels = tuple(model.output.sets)
        _distinct(labels, child_path(output, "sets"))
        partitions.append(Partition("triangle", labels))
        values = model.output.singletons
        if values is None or len(values) != len(labels):
            raise SpecError(child_path(output, "singletons"),
                            f"expected {len(labels)} values, one per set")
        for i, (label, value) in enumerate(zip(labels, values)):
            parameters[f"z.{label}"] = read_value(value, child_path(child_path(
                output, "singletons"), i))
        centres["out"] = np.linspace(-1, 1, len(labels))
    first, second, out = partitions
    system = FuzzySystem(model.inference, first, second, out, and_method=model.and_,
                         implication=model.implication,
                         defuzzification=model.defuzzification, resolution=model.resolution)
    rules = _rules(model.rules, child_path(path, "rules"), first, second, out)
    tuned, mirror, step = _tuned_rules(model.tune_rules, child_path(path, "tune_rules"),
                                       rules, first, second, out)
    for (i, j), (low, start) in tuned.items():
        parameters[f"rule.{i}.{j}"] = Tunable(low, out.size - 1, start, integer=True,
                                              value=float(rules[i, j]), step=step)
    for key in ("ge", "gde", "gu") + (("gi",) if model.mode == "pd+i" else ()):
        parameters[key] = read_value(getattr(model, key), child_path(path, key))
    if mirror:
        rules = rules.copy()
        rules[first.size // 2, second.size // 2] = out.size // 2
    return parameters, FuzzyStructure(model.mode, system, centres, symmetric, gaps, rules,
                                      tuple(tuned), mirror)


def _imported(model: schema.FuzzyLoop, path: str, base_dir: Path,
              given: set[str]) -> tuple[dict[str, Value], FuzzyStructure]:
    """A fuzzy loop whose sets, rules and methods come from a MATLAB ``.fis`` file.

    The file's ranges ``[-a, a]`` give the scaling gains ``ge = 1/a_e``,
    ``gde = 1/a_de`` and ``gu = a_u``. A gain the spec leaves out is fixed there; a
    number replaces it; a range ``{bounds: ...}`` is searched, starting from the
    file's gain unless it gives ``initial`` (the file's gain must then lie within
    the bounds). ``tune_rules`` works as usual.
    """
    for key in _FROM_FIS:
        if key in given:
            raise SpecError(child_path(path, key), "a loop with 'from_fis' takes this from "
                                                   "the .fis file")
    where = child_path(path, "from_fis")
    text, _ = referenced_file(model.from_fis, base_dir, where)
    file = shown(model.from_fis, 60)
    try:
        fis = read_fis(text)
    except ValueError as exc:
        raise SpecError(where, f"{file} {exc}") from None
    for labels, lines in zip(fis.labels, fis.lines):
        for label, number in zip(labels, lines):
            expected = schema.check_set_label(label)
            if expected:
                raise SpecError(where, f"{file} line {number}: set name {shown(label, 20)}: "
                                       f"{expected}")
    system = fis.system
    rules = fis.rules
    first, second, out = system.first, system.second, system.output
    parameters: dict[str, Value] = {}
    tuned, mirror, step = _tuned_rules(model.tune_rules, child_path(path, "tune_rules"),
                                       rules, first, second, out)
    for (i, j), (low, start) in tuned.items():
        parameters[f"rule.{i}.{j}"] = Tunable(low, out.size - 1, start, integer=True,
                                              value=float(rules[i, j]), step=step)
    if system.kind == "sugeno":
        for label, value in zip(out.labels, fis.singletons):
            parameters[f"z.{label}"] = float(value)
    for key, default in (("ge", fis.ge), ("gde", fis.gde), ("gu", fis.gu)):
        value = getattr(model, key)
        parameters[key] = float(default) if value is None else read_value(
            value, child_path(path, key))
        gain = parameters[key]
        if isinstance(gain, Tunable) and gain.initial is None:
            if not gain.low <= default <= gain.high:
                raise SpecError(child_path(path, key),
                                f"the .fis file's {key} = {default:g} (from its range) is "
                                f"outside the bounds [{gain.low:g}, {gain.high:g}]; give "
                                "'initial'")
            parameters[key] = dataclasses.replace(gain, initial=float(default))
    if model.mode == "pd+i":
        if model.gi is None:
            raise SpecError(child_path(path, "gi"), "required key is missing")
        parameters["gi"] = read_value(model.gi, child_path(path, "gi"))
    centres = {"e": None, "de": None, "out": None}
    return parameters, FuzzyStructure(model.mode, system, centres, {}, {}, rules, tuple(tuned),
                                      mirror)


def _distinct(labels: tuple[str, ...], path: str) -> None:
    if len(set(labels)) != len(labels):
        raise SpecError(path, "expected two or more distinct set labels")


def _variable(var: str, model: schema.FuzzyVariable, path: str
              ) -> tuple[Partition, np.ndarray | None, bool, dict[str, Value]]:
    labels = tuple(model.sets)
    _distinct(labels, child_path(path, "sets"))
    params: dict[str, Value] = {}
    if model.shape != "triangle":
        params[f"{var}.spread"] = read_value(0.5 if model.spread is None else model.spread,
                                             child_path(path, "spread"))
    elif model.spread is not None:
        raise SpecError(child_path(path, "spread"), "only trapezoid and gaussian sets have a "
                                                    "spread")
    centres = np.linspace(-1.0, 1.0, len(labels))
    if model.centres is not None:
        centres = np.array(model.centres, dtype=float)
        if centres.size != len(labels) or np.any(np.diff(centres) <= 0) \
                or centres[0] < -1 or centres[-1] > 1:
            raise SpecError(child_path(path, "centres"),
                            f"expected {len(labels)} increasing centres within [-1, 1]")
    if not model.tune:
        return Partition(model.shape, labels), centres, model.symmetric, params
    if model.symmetric:
        if len(labels) % 2 == 0 or not np.allclose(centres, -centres[::-1]):
            raise SpecError(path, "symmetric tuning needs an odd number of sets placed "
                                  "symmetrically about 0")
        half = centres[len(labels) // 2:]
        initial = np.diff(half) / (half[-1] - half[0])
    else:
        if centres[0] != -1 or centres[-1] != 1:
            raise SpecError(child_path(path, "centres"), "tuned centres start at -1 and end at 1")
        initial = np.diff(centres) / 2.0
    for k, g in enumerate(initial):
        params[f"{var}.gap{k + 1}"] = Tunable(g / 3, g * 3, float(g), log=True)
    return Partition(model.shape, labels), None, model.symmetric, params


def _tuned_rules(model: bool | schema.RuleTuning, path: str, rules: np.ndarray,
                 first: Partition, second: Partition, out: Partition
                 ) -> tuple[dict[tuple[int, int], tuple[int, float]], bool, float]:
    """Tuned cells -> (lowest index, search start); whether mirrored; the search step.

    ``tune_rules: true`` tunes the cells that have a rule, starting from the table;
    ``{cells: all | existing, start: table | generated, symmetric: bool}`` chooses
    the cells (``all``: a cell may also hold no rule, index -1), where the search
    starts, and odd symmetry: only the first half of the cells are parameters, the
    cell mirrored through the centre takes the mirrored set
    (``rule[n1-1-i, n2-1-j] = n_out-1-rule[i, j]``) and the centre cell is the
    middle set. ``step`` (default 1) scales the optimiser's first steps on the
    rule parameters relative to the others.
    """
    if model is False:
        return {}, False, 1.0
    if model is True:
        model = schema.RuleTuning()
    mirror = model.symmetric
    if mirror and not (first.size % 2 and second.size % 2 and out.size % 2):
        raise SpecError(child_path(path, "symmetric"), "symmetric rules need odd numbers of sets")
    origin = rules if model.start == "table" else generated_rules(first.size, second.size,
                                                                  out.size)
    chosen = np.argwhere(rules >= 0) if model.cells == "existing" else np.argwhere(rules >= -1)
    if mirror:
        half = (first.size * second.size) // 2
        chosen = [(i, j) for i, j in chosen if i * second.size + j < half]
    low = 0 if model.cells == "existing" else -1
    return {(int(i), int(j)): (low, float(origin[i, j])) for i, j in chosen}, mirror, \
        model.step


def _rules(model: str | list[list[str | None]], path: str, first: Partition,
           second: Partition, out: Partition) -> np.ndarray:
    """Rule table indexed ``[set of e, set of de]``; the spec lists rows by de."""
    if model == "generated":
        return generated_rules(first.size, second.size, out.size)
    if len(model) != second.size:
        raise SpecError(path, f"expected {second.size} rows, one per set of de")
    table = np.full((first.size, second.size), -1, dtype=int)
    for j, row in enumerate(model):
        if len(row) != first.size:
            raise SpecError(child_path(path, j), f"expected {first.size} cells, one per set of e")
        for i, cell in enumerate(row):
            if cell in _NO_RULE:
                continue
            if cell not in out.labels:
                raise SpecError(child_path(child_path(path, j), i),
                                f"unknown set {shown(cell)}; expected one of: "
                                + listed(out.labels))
            table[i, j] = out.labels.index(cell)
    if not (table >= 0).any():
        raise SpecError(path, "the table has no rule")
    return table
