"""The ``type: flc`` loop section of a spec: sets, rule table, what is tuned.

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
``fis: controller.fis`` instead takes the sets, rules and methods from a MATLAB
``.fis`` file (its ranges give the default scaling gains). A variable's ``centres`` may be given (ordered, in ``[-1, 1]``); else they are even.
With ``tune: true`` its centres are searched as positive gaps (``symmetric`` halves
them about 0). A Sugeno output lists ``singletons`` (values or ranges) per set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tuner.controllers.fuzzy import SHAPES, FuzzySystem, Partition, generated_rules
from tuner.controllers.fuzzy_loop import MODES, FuzzyStructure
from tuner.fis import read_fis
from tuner.reader import Node
from tuner.values import Tunable, Value, read_value

__all__ = ["read_fuzzy"]

_NO_RULE = (None, "-", "", ".")


def read_fuzzy(node: Node, base_dir: Path) -> tuple[dict[str, Value], FuzzyStructure]:
    """The parameters (names within the loop) and the structure of a fuzzy loop.

    ``base_dir`` is the spec's folder, where a ``fis:`` file is looked for.
    """
    if node.has("fis"):
        return _imported(node, base_dir)
    mode = node.get("mode", "pd").string(MODES)
    kind = node.get("inference", "mamdani").string(("mamdani", "sugeno"))
    inputs = node.get("inputs")
    parameters: dict[str, Value] = {}
    centres: dict[str, np.ndarray | None] = {}
    symmetric: dict[str, bool] = {}
    gaps: dict[str, int] = {}
    partitions = []
    variables = [("e", inputs.get("e")), ("de", inputs.get("de"))]
    inputs.done()
    output_node = node.get("output")
    if kind == "mamdani":
        variables.append(("out", output_node))
    for var, child in variables:
        partition, fixed, sym, params = _variable(var, child)
        partitions.append(partition)
        centres[var], symmetric[var] = fixed, sym
        if fixed is None:
            gaps[var] = sum(1 for name in params if ".gap" in name)
        parameters.update(params)
    if kind == "sugeno":
        labels = tuple(output_node.get("sets").string_list())
        partitions.append(Partition("triangle", labels))
        values = output_node.get("singletons").elements()
        if len(values) != len(labels):
            raise output_node.get("singletons").fail(f"expected {len(labels)} values, one per set")
        for label, value in zip(labels, values):
            parameters[f"z.{label}"] = read_value(value)
        centres["out"] = np.linspace(-1, 1, len(labels))
        output_node.done()
    first, second, out = partitions
    system = FuzzySystem(
        kind, first, second, out,
        and_method=node.get("and", "min").string(("min", "product")),
        implication=node.get("implication", "min").string(("min", "product")),
        defuzzification=node.get("defuzzification", "centroid").string(
            ("centroid", "bisector", "mom")),
        resolution=node.get("resolution", 201).integer(minimum=3, maximum=100001))
    rules = _rules(node.get("rules", "generated"), first, second, out)
    tuned, mirror, step = _tuned_rules(node.get("tune_rules", False), rules, first, second,
                                       out)
    for (i, j), (low, start) in tuned.items():
        parameters[f"rule.{i}.{j}"] = Tunable(low, out.size - 1, start, integer=True,
                                              value=float(rules[i, j]), step=step)
    parameters["ge"] = read_value(node.get("ge"))
    parameters["gde"] = read_value(node.get("gde"))
    parameters["gu"] = read_value(node.get("gu"))
    if mode == "pd+i":
        parameters["gi"] = read_value(node.get("gi"))
    if mirror:
        rules = rules.copy()
        rules[first.size // 2, second.size // 2] = out.size // 2
    return parameters, FuzzyStructure(mode, system, centres, symmetric, gaps, rules, tuple(tuned),
                                 mirror)


def _imported(node: Node, base_dir: Path) -> tuple[dict[str, Value], FuzzyStructure]:
    """A fuzzy loop whose sets, rules and methods come from a MATLAB ``.fis`` file.

    The file's ranges give the default scaling gains (``ge``, ``gde``, ``gu``), which
    the spec may override with values or ranges; ``tune_rules`` works as usual.
    """
    rel = Path(node.get("fis").string())
    path = rel if rel.is_absolute() else base_dir / rel
    try:
        fis = read_fis(path.read_text())
    except OSError as exc:
        raise node.get("fis").fail(f"cannot read {path}: {exc.strerror}") from None
    except ValueError as exc:
        raise node.get("fis").fail(f"{path}: {exc}") from None
    mode = node.get("mode", "pd").string(MODES)
    system = fis.system
    rules = fis.rules
    first, second, out = system.first, system.second, system.output
    parameters: dict[str, Value] = {}
    tuned, mirror, step = _tuned_rules(node.get("tune_rules", False), rules, first, second,
                                       out)
    for (i, j), (low, start) in tuned.items():
        parameters[f"rule.{i}.{j}"] = Tunable(low, out.size - 1, start, integer=True,
                                              value=float(rules[i, j]), step=step)
    if system.kind == "sugeno":
        for label, value in zip(out.labels, fis.singletons):
            parameters[f"z.{label}"] = float(value)
    for key, default in (("ge", fis.ge), ("gde", fis.gde), ("gu", fis.gu)):
        parameters[key] = read_value(node.get(key, default))
    if mode == "pd+i":
        parameters["gi"] = read_value(node.get("gi"))
    centres = {"e": None, "de": None, "out": None}
    return parameters, FuzzyStructure(mode, system, centres, {}, {}, rules, tuple(tuned), mirror)


def _variable(var: str, node: Node) -> tuple[Partition, np.ndarray | None, bool,
                                               dict[str, Value]]:
    labels = tuple(node.get("sets").string_list())
    if len(labels) < 2 or len(set(labels)) != len(labels):
        raise node.get("sets").fail("expected two or more distinct set labels")
    shape = node.get("shape", "triangle").string(SHAPES)
    params: dict[str, Value] = {}
    if shape != "triangle":
        params[f"{var}.spread"] = read_value(node.get("spread", 0.5))
    centres = np.linspace(-1.0, 1.0, len(labels))
    if node.has("centres"):
        centres = np.array([c.number() for c in node.get("centres").elements()])
        if centres.size != len(labels) or np.any(np.diff(centres) <= 0) \
                or centres[0] < -1 or centres[-1] > 1:
            raise node.get("centres").fail(
                f"expected {len(labels)} increasing centres within [-1, 1]")
    sym = node.get("symmetric", False).boolean()
    tune = node.get("tune", False).boolean()
    node.done()
    if not tune:
        return Partition(shape, labels), centres, sym, params
    if sym:
        if len(labels) % 2 == 0 or not np.allclose(centres, -centres[::-1]):
            raise node.fail("symmetric tuning needs an odd number of sets placed "
                            "symmetrically about 0")
        half = centres[len(labels) // 2:]
        initial = np.diff(half) / (half[-1] - half[0])
    else:
        if centres[0] != -1 or centres[-1] != 1:
            raise node.get("centres").fail("tuned centres start at -1 and end at 1")
        initial = np.diff(centres) / 2.0
    for k, g in enumerate(initial):
        params[f"{var}.gap{k + 1}"] = Tunable(g / 3, g * 3, float(g), log=True)
    return Partition(shape, labels), None, sym, params


def _tuned_rules(node: Node, rules: np.ndarray, first: Partition, second: Partition,
                 out: Partition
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
    step = 1.0
    if not node.is_mapping():
        if not node.boolean():
            return {}, False, step
        cells, start, mirror = "existing", "table", False
    else:
        cells = node.get("cells", "existing").string(("existing", "all"))
        start = node.get("start", "table").string(("table", "generated"))
        mirror = node.get("symmetric", False).boolean()
        step = node.get("step", 1.0).number(positive=True)
        node.done()
        if mirror and not (first.size % 2 and second.size % 2 and out.size % 2):
            raise node.get("symmetric").fail("symmetric rules need odd numbers of sets")
    origin = rules if start == "table" else generated_rules(first.size, second.size, out.size)
    chosen = np.argwhere(rules >= 0) if cells == "existing" else np.argwhere(rules >= -1)
    if mirror:
        half = (first.size * second.size) // 2
        chosen = [(i, j) for i, j in chosen if i * second.size + j < half]
    low = 0 if cells == "existing" else -1
    return {(int(i), int(j)): (low, float(origin[i, j])) for i, j in chosen}, mirror, step


def _rules(node: Node, first: Partition, second: Partition, out: Partition) -> np.ndarray:
    """Rule table indexed ``[set of e, set of de]``; the spec lists rows by de."""
    if node.value == "generated":
        return generated_rules(first.size, second.size, out.size)
    rows = node.elements()
    if len(rows) != second.size:
        raise node.fail(f"expected {second.size} rows, one per set of de")
    table = np.full((first.size, second.size), -1, dtype=int)
    for j, row in enumerate(rows):
        cells = row.elements()
        if len(cells) != first.size:
            raise row.fail(f"expected {first.size} cells, one per set of e")
        for i, cell in enumerate(cells):
            if cell.value in _NO_RULE:
                continue
            label = cell.string(out.labels)
            table[i, j] = out.labels.index(label)
    if not (table >= 0).any():
        raise node.fail("the table has no rule")
    return table
