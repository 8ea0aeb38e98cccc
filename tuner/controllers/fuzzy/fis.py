"""MATLAB Fuzzy Logic Toolbox ``.fis`` files: export a tuned FLC, read one back.

A ``.fis`` file holds the fuzzy PD part of a loop, ``u_fuzzy = FIS(e, de)``, in
physical units: input 1 is the error ``e`` on ``[-1/ge, 1/ge]``, input 2 its rate
``de`` on ``[-1/gde, 1/gde]`` and the output ``u = gu f`` on ``[-|gu|, |gu|]``, every
set's parameters scaled alike (the output's by ``gu``: with ``gu < 0`` each set is
mirrored and the output sets are listed in reverse, so that they still ascend,
with the rule consequents renumbered). What a ``.fis`` file cannot say is left
out and listed by ``fis_notes``: the PD+I integral term, the PI accumulation, the
output limits, the rate's sample time and tuner's clipping of the inputs to their
ranges.

End sets are shoulders, written in the strictest form the engines accept (GNU
Octave's fuzzy-logic-toolkit needs ``a < b <= c < d`` in a ``trapmf`` and
``a < b < c`` in a ``trimf``): a triangle or trapezoid shoulder is a ``trapmf``
whose flat top reaches ``SHOULDER_FOOT`` times the range end and whose outer foot
lies twice as far (``[-2F -F b c]``, ``[a b F 2F]`` with ``F = SHOULDER_FOOT * hi``),
a Gaussian shoulder a ``gauss2mf`` with its flat side reaching ``F``. Inside the
range every membership is the same as tuner's. MATLAB, fuzzylite and Octave do not
clip inputs to the range, so up to ``F`` they agree with tuner's clipping; beyond
``2F`` no set fires (MATLAB then returns the middle of the output range, fuzzylite
NaN). On reading, a ``trapmf`` whose top reaches a range end (``b <= lo`` or
``c >= hi``) is a shoulder, wherever its outer foot lies.

Mamdani systems write AndMethod min|prod, OrMethod max, ImpMethod min|prod,
AggMethod max and DefuzzMethod centroid|bisector|mom; zero-order Sugeno systems
write ``constant`` output sets (the singletons times ``gu``), ImpMethod prod,
AggMethod sum and DefuzzMethod wtaver. Numbers are written as Python's shortest
round-trip representation, so reading and writing again reproduces the text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from tuner.controllers.fuzzy.inference import FuzzySystem, Partition
from tuner.controllers.fuzzy.loop import VARIABLES, FuzzyLoop

__all__ = ["SHOULDER_FOOT", "FisController", "write_fis", "read_fis", "fis_notes"]

#: Shoulders stay flat up to this multiple of the range end (their outer feet at twice it).
SHOULDER_FOOT = 1000.0

_AND = {"min": "min", "product": "prod"}
_METHODS = {"min": "min", "prod": "product"}
_VARIABLE_NAMES = ("e", "de", "u")


@dataclass(frozen=True)
class _Variable:
    """One ``[InputK]`` or ``[Output1]`` section: name, range and MFs (physical units)."""

    name: str
    range: tuple[float, float]
    mfs: tuple[tuple[str, str, tuple[float, ...]], ...]  # (label, type, params)
    lines: tuple[int, ...] = field(default=(), compare=False)  # MF line numbers
    range_line: int = field(default=0, compare=False)


@dataclass(frozen=True)
class _Fis:
    """The content of a ``.fis`` file, as written."""

    name: str
    kind: str
    version: str
    methods: tuple[str, str, str, str, str]  # And, Or, Imp, Agg, Defuzz
    inputs: tuple[_Variable, _Variable]
    output: _Variable
    rules: tuple[tuple[int, int, int], ...]  # 1-based (input 1 MF, input 2 MF, output MF)
    #: Line numbers of the methods (as ``methods``; absent: the [System] header) and rules.
    method_lines: tuple[int, int, int, int, int] = field(default=(0,) * 5, compare=False)
    rule_lines: tuple[int, ...] = field(default=(), compare=False)


@dataclass(frozen=True, eq=False)
class FisController:
    """A fuzzy PD controller read from a ``.fis`` file, ``u = gu f(ge e, gde de)``.

    Attributes
    ----------
    name
        The file's system name.
    system
        The fuzzy system on normalised universes ``[-1, 1]``, with explicit
        partitions (every set's parameters divided by its range end).
    rules
        ``(n1, n2)`` output set index for set i of e and set j of de; -1 for no rule.
    singletons
        Sugeno output values ``(n_out,)``, normalised by the output range end;
        None for Mamdani.
    ge, gde
        Input scaling gains, 1/(range end) of e and de: 1/(e's unit), 1/(de's unit).
    gu
        Output scaling gain, the output range end, in output units (positive: a
        file cannot tell a negative ``gu`` from mirrored sets).
    labels
        MF names of e, de and the output, in file order.
    lines
        The file's line number of each of those MFs.
    """

    name: str
    system: FuzzySystem
    rules: np.ndarray
    singletons: np.ndarray | None
    ge: float
    gde: float
    gu: float
    labels: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]
    lines: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]
    _fis: _Fis = field(repr=False)

    def evaluate(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        """The controller's output ``(R,)``, output units, for errors and rates ``(R,)``.

        Inputs beyond the ranges are clipped to them, as in tuner's loops.
        """
        e = np.atleast_1d(np.asarray(e, dtype=float))
        de = np.broadcast_to(np.asarray(de, dtype=float), e.shape)
        f = self.system.infer(self.ge * e, self.gde * de, self.rules, (None, None, None),
                              (0.0, 0.0, 0.0), self.singletons)
        return self.gu * f

    def to_fis(self) -> str:
        """The ``.fis`` text this controller was read from, in canonical layout."""
        return _format(self._fis)


# ---------------------------------------------------------------------------- writing


def write_fis(loop: FuzzyLoop, values: dict[str, float], name: str) -> str:
    """The ``.fis`` text of one fuzzy loop's fuzzy part for one candidate.

    Parameters
    ----------
    loop
        The fuzzy loop (its structure).
    values
        Every parameter of the loop by full name (as in a gains file): scaling
        gains ``ge`` (1/error unit), ``gde`` (1/rate unit), ``gu`` (output unit),
        gaps, spreads, rule consequents, singletons. Other names are ignored.
    name
        The system name written to the file.

    Returns
    -------
    str
        The file's text, ending in a newline. The file computes ``gu f(ge e, gde de)``
        with e in the error's unit and de in the error's unit per second.

    Raises
    ------
    ValueError
        When a parameter is missing, ``ge`` or ``gde`` is not positive, ``gu`` is 0,
        or a name or label cannot be quoted in a ``.fis`` file.
    """
    missing = [p for p in loop.parameter_names if p not in values]
    if missing:
        raise ValueError(f"loop {loop.name!r}: no value for {', '.join(missing)}")
    n = loop.name
    parts = loop.one_candidate(values)
    ge, gde, gu = (float(values[f"{n}.{g}"]) for g in ("ge", "gde", "gu"))
    for label, gain in (("ge", ge), ("gde", gde)):
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"loop {loop.name!r}: {label} = {gain!r}; a .fis range needs "
                             f"a positive, finite input gain")
    if not (np.isfinite(gu) and gu != 0):
        raise ValueError(f"loop {loop.name!r}: gu = {gu!r}; a .fis output range needs a "
                         f"nonzero, finite output gain")
    system = loop.system
    for text in (name,) + system.first.labels + system.second.labels + system.output.labels:
        if "'" in text or "\n" in text:
            raise ValueError(f"{text!r} cannot be quoted in a .fis file")
    centres = [parts["centres"][var] for var in VARIABLES]
    spreads = [parts["spreads"][var] for var in VARIABLES]
    rules = parts["table"]
    inputs = []
    for k, (partition, gain) in enumerate(((system.first, ge), (system.second, gde))):
        bound = 1.0 / gain
        mfs, _ = _encode(partition, centres[k], spreads[k], bound)
        inputs.append(_Variable(_VARIABLE_NAMES[k], (-bound, bound), mfs))
    bound = abs(gu)
    if system.kind == "sugeno":
        z = parts["singletons"]
        mfs = tuple((label, "constant", (gu * float(v),))
                    for label, v in zip(system.output.labels, z))
        order = np.arange(system.output.size)
        methods = (_AND[system.and_method], "max", "prod", "sum", "wtaver")
    else:
        mfs, order = _encode(system.output, centres[2], spreads[2], bound, mirror=gu < 0)
        methods = (_AND[system.and_method], "max", _AND[system.implication], "max",
                   system.defuzzification)
    output = _Variable(_VARIABLE_NAMES[2], (-bound, bound), mfs)
    position = np.argsort(order)  # output set index -> MF position
    table = tuple((i + 1, j + 1, int(position[k]) + 1)
                  for i in range(rules.shape[0]) for j in range(rules.shape[1])
                  if (k := int(rules[i, j])) >= 0)
    return _format(_Fis(name, system.kind, "2.0", methods, tuple(inputs), output, table))


def _encode(partition: Partition, centres: np.ndarray, spread: float, bound: float,
            mirror: bool = False) -> tuple[tuple, np.ndarray]:
    """MFs of a partition scaled by ``bound`` (mirrored first if asked), and their order.

    Returns the MFs in ascending order and ``order[m]``, the set index of MF m.
    """
    shape = partition.shape
    if shape == "triangle" and not partition.is_explicit:
        # feet exactly at the neighbouring centres (as the exact centroid assumes)
        left = np.concatenate([[centres[0] - 1.0], centres[:-1]])
        right = np.concatenate([centres[1:], [centres[-1] + 1.0]])
        params = (left, np.asarray(centres, dtype=float), right)
    else:
        params = tuple(np.broadcast_to(p, (partition.size,))
                       for p in partition.parameters(centres, spread))
    open_left, open_right = partition.open_left, partition.open_right
    order = np.arange(partition.size)
    if mirror:
        if shape == "gaussian":
            params = (-params[0], params[1])
        else:
            params = tuple(-p for p in params[::-1])
        open_left, open_right = open_right, open_left
        order = order[::-1]
    foot = SHOULDER_FOOT * bound
    mfs = []
    for i in order:
        p = [float(v[i]) for v in params]
        lo, hi = bool(open_left[i]), bool(open_right[i])
        if shape == "gaussian":
            mean, sigma = p[0] * bound, p[1] * bound
            if lo or hi:
                mf = ("gauss2mf", (sigma, -foot if lo else mean, sigma, foot if hi else mean))
            else:
                mf = ("gaussmf", (sigma, mean))
        else:
            q = [v * bound for v in p]
            if shape == "triangle":
                q = [q[0], q[1], q[1], q[2]]
            if lo:
                q[0], q[1] = -2.0 * foot, -foot
            if hi:
                q[2], q[3] = foot, 2.0 * foot
            if shape == "triangle" and not (lo or hi):
                mf = ("trimf", (q[0], q[1], q[3]))
            else:
                mf = ("trapmf", tuple(q))
        mfs.append((partition.labels[i],) + mf)
    return tuple(mfs), order


def _number(x: float) -> str:
    return repr(float(x) + 0.0)  # + 0.0: no negative zero


def _format(fis: _Fis) -> str:
    and_m, or_m, imp, agg, defuzz = fis.methods
    lines = ["[System]", f"Name='{fis.name}'", f"Type='{fis.kind}'", f"Version={fis.version}",
             "NumInputs=2", "NumOutputs=1", f"NumRules={len(fis.rules)}",
             f"AndMethod='{and_m}'", f"OrMethod='{or_m}'", f"ImpMethod='{imp}'",
             f"AggMethod='{agg}'", f"DefuzzMethod='{defuzz}'", ""]
    sections = [("Input1", fis.inputs[0]), ("Input2", fis.inputs[1]), ("Output1", fis.output)]
    for title, var in sections:
        lines += [f"[{title}]", f"Name='{var.name}'",
                  f"Range=[{_number(var.range[0])} {_number(var.range[1])}]",
                  f"NumMFs={len(var.mfs)}"]
        lines += [f"MF{m + 1}='{label}':'{kind}',[{' '.join(map(_number, params))}]"
                  for m, (label, kind, params) in enumerate(var.mfs)]
        lines.append("")
    lines.append("[Rules]")
    lines += [f"{i} {j}, {k} (1) : 1" for i, j, k in fis.rules]
    return "\n".join(lines) + "\n"


def fis_notes(loop: FuzzyLoop) -> tuple[str, ...]:
    """What of the loop its ``.fis`` file does not hold, one sentence each."""
    notes = ["de is the error's rate (e_k - e_{k-1}) / dt with dt = "
             f"{loop.dt!r} s, computed outside the FIS",
             "tuner clips e and de to the FIS ranges; MATLAB, fuzzylite and Octave do not: "
             f"up to {SHOULDER_FOOT!r} times a range end the shoulders still agree, beyond "
             f"{2 * SHOULDER_FOOT!r} times it no set fires",
             f"the loop clamps its output to {list(loop.output_limits)} outside the FIS"]
    if loop.mode == "pd+i":
        notes.append("mode pd+i: the integral term gi * integral(e dt), with clamping "
                     "anti-windup, is added to the FIS output outside the FIS")
    elif loop.mode == "pi":
        notes.append("mode pi: the FIS output is a rate; u_k = u_{k-1} + dt * FIS(e, de) "
                     "is accumulated (and held in saturation) outside the FIS")
    system = loop.system
    if "gaussian" in (system.first.shape, system.second.shape):
        notes.append("Gaussian sets never vanish, so beyond the ranges, where tuner clips "
                     "the inputs, their tails see the unclipped value in MATLAB and fuzzylite")
    if system.kind == "mamdani" and not (system.output.shape == "triangle"
                                         and system.defuzzification == "centroid"):
        notes.append(f"tuner defuzzifies on {system.resolution} grid points; MATLAB and "
                     "fuzzylite use their own sample counts")
    return tuple(notes)


# ---------------------------------------------------------------------------- reading

_SECTION = re.compile(r"^\[(\w+)\]$")
_KEY = re.compile(r"^(\w+)\s*=\s*(.*)$")
_MF = re.compile(r"^'([^']*)'\s*:\s*'([^']*)'\s*,\s*\[([^\]]*)\]$")
_RULE = re.compile(r"^([^,]*),([^(]*)\(([^)]*)\)\s*:\s*(\S+)$")
_METHOD_KEYS = ("AndMethod", "OrMethod", "ImpMethod", "AggMethod", "DefuzzMethod")
_MF_PARAMS = {"trimf": 3, "trapmf": 4, "gaussmf": 2, "gauss2mf": 4, "constant": 1}


def read_fis(text: str, resolution: int = 201) -> FisController:
    """A controller from ``.fis`` text of two inputs and one output.

    Parameters
    ----------
    text
        The file's content. Supported: Mamdani (AndMethod min|prod, ImpMethod
        min|prod, AggMethod max, DefuzzMethod centroid|bisector|mom) and zero-order
        Sugeno (``constant`` outputs, ImpMethod prod, AggMethod sum, DefuzzMethod
        wtaver), OrMethod max|probor (unused: rules are AND rules); MFs trimf, trapmf,
        gaussmf and gauss2mf shoulders; AND rules of weight 1 naming both inputs,
        at most one per pair of sets. Every range must be symmetric, ``[-a, a]``.
    resolution
        Output grid points of the system, for the defuzzifications tuner computes
        on a grid.

    Raises
    ------
    ValueError
        On anything unsupported or malformed: ``line N: what``.
    """
    fis = _parse(text)
    kind = fis.kind
    and_m, or_m, imp, agg, defuzz = fis.methods
    supported = {"AndMethod": ("min", "prod"), "OrMethod": ("max", "probor")}  # no OR rules
    if kind == "mamdani":
        supported.update(ImpMethod=("min", "prod"), AggMethod=("max",),
                         DefuzzMethod=("centroid", "bisector", "mom"))
    else:
        supported.update(ImpMethod=("prod",), AggMethod=("sum",), DefuzzMethod=("wtaver",))
    for key, value, number in zip(_METHOD_KEYS, fis.methods, fis.method_lines):
        if value not in supported[key]:
            raise ValueError(f"line {number}: {key} {value!r} is not supported for {kind} "
                             f"({' or '.join(supported[key])})")
    bounds = []
    partitions = []
    for k, var in enumerate(fis.inputs + (fis.output,)):
        where = f"input {k + 1}" if k < 2 else "output"
        lo, hi = var.range
        if not (np.isfinite(hi) and hi > 0 and lo == -hi):
            raise ValueError(f"line {var.range_line}: {where} {var.name!r}: range "
                             f"[{_number(lo)} {_number(hi)}] is not symmetric about 0; tuner "
                             "needs [-a, a] with a > 0")
        bounds.append(hi)
        if k == 2 and kind == "sugeno":
            bad = [(m, t) for m, (_, t, _) in enumerate(var.mfs) if t != "constant"]
            if bad:
                raise ValueError(f"line {var.lines[bad[0][0]]}: sugeno output MF type "
                                 f"{bad[0][1]!r} is not supported (constant)")
            partitions.append(Partition("triangle", tuple(m[0] for m in var.mfs)))
        else:
            partitions.append(_partition(var, hi, where))
    first, second, output = partitions
    rules = np.full((first.size, second.size), -1, dtype=int)
    for (i, j, k), number in zip(fis.rules, fis.rule_lines):
        if rules[i - 1, j - 1] >= 0:
            raise ValueError(f"line {number}: two rules for e is {first.labels[i - 1]!r} and "
                             f"de is {second.labels[j - 1]!r}; tuner's table holds one")
        rules[i - 1, j - 1] = k - 1
    system = FuzzySystem(kind, first, second, output, and_method=_METHODS[and_m],
                         implication=_METHODS.get(imp, "min"),
                         defuzzification=defuzz if kind == "mamdani" else "centroid",
                         resolution=resolution)
    singletons = None
    if kind == "sugeno":
        singletons = np.array([m[2][0] / bounds[2] for m in fis.output.mfs])
    labels = (first.labels, second.labels, output.labels)
    lines = (fis.inputs[0].lines, fis.inputs[1].lines, fis.output.lines)
    return FisController(fis.name, system, rules, singletons, 1.0 / bounds[0],
                         1.0 / bounds[1], bounds[2], labels, lines, fis)


def _partition(var: _Variable, bound: float, where: str) -> Partition:
    """An explicit partition on ``[-1, 1]`` from a variable's MFs on ``[-bound, bound]``."""
    kinds = {t for _, t, _ in var.mfs}
    labels = tuple(m[0] for m in var.mfs)
    lo, hi = var.range
    sets = []  # (shape, params, open_left, open_right), normalised
    for (label, kind, p), line in zip(var.mfs, var.lines):
        if kind == "trimf":
            a, b, c = p
            sets.append(("triangle", (a, b, c), a == b and a <= lo, b == c and c >= hi))
        elif kind == "trapmf":
            a, b, c, d = p
            left, right = b <= lo, c >= hi
            if left != right:  # a triangle shoulder: [lo lo b c] or [a b hi hi]
                sets.append(("triangle?", (a, c, d) if left else (a, b, c), left, right))
            else:
                sets.append(("trapezoid", (a, b, c, d), left, right))
        elif kind == "gaussmf":
            sigma, mean = p
            sets.append(("gaussian", (mean, sigma), False, False))
        elif kind == "gauss2mf":
            s1, c1, s2, c2 = p
            if c1 <= lo and c2 < hi:
                sets.append(("gaussian", (c2, s2), True, False))
            elif c2 >= hi and c1 > lo:
                sets.append(("gaussian", (c1, s1), False, True))
            else:
                raise ValueError(f"line {line}: gauss2mf is supported only as a shoulder, "
                                 "one centre inside the range and the other at or beyond "
                                 "its end")
        else:
            raise ValueError(f"line {line}: MF type {kind!r} is not supported in {where}")
    shapes = {s[0] for s in sets}
    if shapes <= {"triangle", "triangle?"}:
        shape = "triangle"
        params = [s[1] for s in sets]
    elif shapes <= {"triangle", "triangle?", "trapezoid"}:
        shape = "trapezoid"
        params = [(p[0], p[1], p[1], p[2]) if s == "triangle" else
                  (p[0], p[0], p[1], p[2]) if (s == "triangle?" and left) else
                  (p[0], p[1], p[2], p[2]) if s == "triangle?" else p
                  for s, p, left, _ in sets]
    elif shapes == {"gaussian"}:
        shape = "gaussian"
        params = [s[1] for s in sets]
    else:
        gaussian = [s[0] == "gaussian" for s in sets]
        odd = next(n for g, n in zip(gaussian, var.lines) if g != gaussian[0])
        raise ValueError(f"line {odd}: {where} {var.name!r}: mixes MF types "
                         f"{', '.join(sorted(kinds))}; a tuner partition has one shape")
    rows = tuple(tuple(v / bound for v in row) for row in zip(*params))
    return Partition.explicit(shape, labels, rows, [s[2] for s in sets], [s[3] for s in sets])


def _parse(text: str) -> _Fis:
    """The sections of ``.fis`` text; checks structure, not tuner's support."""
    sections: dict[str, dict[str, tuple[str, int]]] = {}
    rules: list[tuple[str, int]] = []
    headers: dict[str, int] = {}  # section -> line of its header
    current = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line[0] in "%#":
            continue
        header = _SECTION.match(line)
        if header:
            current = header.group(1)
            if current in sections:
                raise ValueError(f"line {number}: section [{current}] appears twice")
            sections[current] = {}
            headers[current] = number
            continue
        if current is None:
            raise ValueError(f"line {number}: expected a [System] section first")
        if current == "Rules":
            rules.append((line, number))
            continue
        key = _KEY.match(line)
        if not key:
            raise ValueError(f"line {number}: expected key=value, got {line!r}")
        if key.group(1) in sections[current]:
            raise ValueError(f"line {number}: {key.group(1)} appears twice in [{current}]")
        sections[current][key.group(1)] = (key.group(2).strip(), number)
    for title in ("System", "Input1", "Input2", "Output1", "Rules"):
        if title not in sections:
            raise ValueError(f"line {len(text.splitlines())}: the file ends without a "
                             f"[{title}] section")
    system = sections["System"]
    for key, expected in (("NumInputs", 2), ("NumOutputs", 1)):
        value, number = _get(system, key, "System", headers["System"])
        if _integer(value, number) != expected:
            raise ValueError(f"line {number}: {key}={value}; tuner's FLCs have two inputs "
                             "(e, de) and one output")
    extra = [t for t in sections if t.startswith(("Input", "Output"))
             and t not in ("Input1", "Input2", "Output1")]
    if extra:
        raise ValueError(f"line {headers[extra[0]]}: section [{extra[0]}]: tuner's FLCs have "
                         "two inputs and one output")
    kind = _string(*_get(system, "Type", "System", headers["System"])).lower()
    if kind not in ("mamdani", "sugeno"):
        raise ValueError(f"line {system['Type'][1]}: Type {kind!r} is not supported "
                         "(mamdani or sugeno)")
    name = _string(*_get(system, "Name", "System", headers["System"]))
    version = system.get("Version", ("2.0", 0))[0]
    defaults = {"AndMethod": "min", "OrMethod": "max",
                "ImpMethod": "prod" if kind == "sugeno" else "min",
                "AggMethod": "sum" if kind == "sugeno" else "max",
                "DefuzzMethod": "wtaver" if kind == "sugeno" else "centroid"}
    methods = tuple(_string(*system[key]) if key in system else value
                    for key, value in defaults.items())
    method_lines = tuple(system.get(key, ("", headers["System"]))[1] for key in defaults)
    variables = [_variable(sections[t], t, headers[t]) for t in ("Input1", "Input2", "Output1")]
    table = []
    n1, n2, n_out = (len(v.mfs) for v in variables)
    for line, number in rules:
        table.append(_rule(line, number, n1, n2, n_out))
    count, number = system.get("NumRules", (str(len(table)), 0))
    if _integer(count, number) != len(table):
        raise ValueError(f"line {number}: NumRules={count} but [Rules] lists {len(table)}")
    if not table:
        raise ValueError(f"line {headers['Rules']}: the [Rules] section has no rule")
    return _Fis(name, kind, version, methods, (variables[0], variables[1]), variables[2],
                tuple(table), method_lines, tuple(n for _, n in rules))


def _get(section: dict[str, tuple[str, int]], key: str, title: str,
         header: int) -> tuple[str, int]:
    if key not in section:
        raise ValueError(f"line {header}: [{title}] has no {key}")
    return section[key]


def _string(value: str, number: int) -> str:
    if len(value) >= 2 and value[0] == value[-1] == "'":
        return value[1:-1]
    raise ValueError(f"line {number}: expected a quoted string, got {value!r}")


def _integer(value: str, number: int) -> int:
    try:
        x = float(value)
    except ValueError:
        x = float("nan")
    if not (np.isfinite(x) and x == int(x)):
        raise ValueError(f"line {number}: expected an integer, got {value!r}")
    return int(x)


def _numbers(value: str, number: int) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value.replace(",", " ").split())
    except ValueError:
        raise ValueError(f"line {number}: expected numbers, got [{value}]") from None
    if not all(np.isfinite(out)):
        raise ValueError(f"line {number}: expected finite numbers, got [{value}]")
    return out


def _variable(section: dict[str, tuple[str, int]], title: str, header: int) -> _Variable:
    name = _string(*_get(section, "Name", title, header))
    value, range_line = _get(section, "Range", title, header)
    number = range_line
    bracket = re.match(r"^\[([^\]]*)\]$", value)
    bounds = _numbers(bracket.group(1), number) if bracket else ()
    if len(bounds) != 2 or not bounds[0] < bounds[1]:
        raise ValueError(f"line {number}: expected Range=[low high] with low < high")
    count, count_line = _get(section, "NumMFs", title, header)
    count = _integer(count, count_line)
    mfs, lines = [], []
    for m in range(1, count + 1):
        value, number = _get(section, f"MF{m}", title, header)
        match = _MF.match(value)
        if not match:
            raise ValueError(f"line {number}: expected MF{m}='name':'type',[params]")
        label, kind, params = match.group(1), match.group(2), _numbers(match.group(3), number)
        if kind not in _MF_PARAMS:
            raise ValueError(f"line {number}: unknown MF type {kind!r} (supported: "
                             f"{', '.join(_MF_PARAMS)})")
        if len(params) != _MF_PARAMS[kind]:
            raise ValueError(f"line {number}: {kind} takes {_MF_PARAMS[kind]} parameters, "
                             f"got {len(params)}")
        if kind in ("trimf", "trapmf") and any(np.diff(params) < 0):
            raise ValueError(f"line {number}: {kind} parameters must not decrease")
        sigmas = {"gaussmf": params[:1], "gauss2mf": params[::2]}.get(kind, ())
        if any(sigma <= 0 for sigma in sigmas):
            raise ValueError(f"line {number}: {kind} sigma must be positive")
        if kind == "gauss2mf" and params[1] > params[3]:
            raise ValueError(f"line {number}: gauss2mf centres must not decrease")
        mfs.append((label, kind, params))
        lines.append(number)
    extra = [k for k in section if k.startswith("MF") and k[2:].isdigit()
             and not 1 <= int(k[2:]) <= count]
    if extra:
        raise ValueError(f"line {section[extra[0]][1]}: {extra[0]} beyond NumMFs={count}")
    labels = [m[0] for m in mfs]
    if len(set(labels)) != len(labels) or len(labels) < 2:
        raise ValueError(f"line {header}: [{title}] needs two or more MFs with distinct names")
    return _Variable(name, bounds, tuple(mfs), tuple(lines), range_line)


def _rule(line: str, number: int, n1: int, n2: int, n_out: int) -> tuple[int, int, int]:
    match = _RULE.match(line)
    if not match:
        raise ValueError(f"line {number}: expected a rule 'i j, k (weight) : connective'")
    antecedent = _numbers(match.group(1), number)
    consequent = _numbers(match.group(2), number)
    weight = _numbers(match.group(3), number)
    connective = _integer(match.group(4), number)
    if len(antecedent) != 2 or len(consequent) != 1 or len(weight) != 1:
        raise ValueError(f"line {number}: expected two input MF indices and one output index")
    if any(v != int(v) for v in antecedent + consequent):
        raise ValueError(f"line {number}: MF indices must be integers")
    i, j, k = (int(v) for v in antecedent + consequent)
    if weight[0] != 1:
        raise ValueError(f"line {number}: rule weight {weight[0]!r} is not supported (1)")
    if connective != 1:
        raise ValueError(f"line {number}: OR rules are not supported (connective 1, AND)")
    if min(i, j, k) < 0:
        raise ValueError(f"line {number}: negated (NOT) terms are not supported")
    if min(i, j, k) == 0:
        raise ValueError(f"line {number}: every rule must name a set of both inputs and "
                         "of the output (index 0 is not supported)")
    if i > n1 or j > n2 or k > n_out:
        raise ValueError(f"line {number}: MF index beyond NumMFs")
    return i, j, k
