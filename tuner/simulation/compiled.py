"""The batched simulation as compiled C: the sample on SIMD lanes of rows, a small driver loops it.

The closed-loop sample of ``tuner.simulation.rollout`` (the same plant and controller
formulas the NumPy simulation runs) is written as C over ``LANES`` rows at once
(``tuner.simulation.lanes``: vector loops over SIMD lanes, each lane doing one row's scalar
operations in the same order). A hand-written driver of a few dozen lines
(``tuner/simulation/loop_driver.c``) runs it over blocks of rows and over the samples, with
OpenMP threads over the blocks, and keeps the NumPy simulation's bookkeeping: a
row whose state leaves the plant's ``state_limits`` or stops being finite is
frozen at its last good state with its inputs held, and its failure time
recorded. Rows are independent, so the result does not depend on the number of
threads or on a row's block. It
is compiled without contracting ``a * b + c`` into fused multiply-adds, as NumPy
computes, so the results are those of the NumPy backend bit for bit wherever
NumPy rounds as the C code does: its ``sin`` and ``cos`` are the C library's, but
its AVX-512 ``exp`` (Gaussian fuzzy sets) is one ulp off on some arguments and its
BLAS sums (over fuzzy rules) add in another order. From those 1e-16 differences a
settling row's states differ by 1e-13 at most, while a row that chatters at the
input limits amplifies them to tenths within seconds, as any one-ulp change of a
gain does.

``CompiledLoop.stream`` runs the same rows without traces: the driver computes the
metrics the search needs (``STREAMED``) as each row runs, to its own scenario's end, and
returns only those and the failure times, each value equal bit for bit to the metric
computed on the trace (``tuner.objectives.metrics``; the integrals add in NumPy's
pairwise order, ``pairwise_leaves``).

The number of threads is ``OMP_NUM_THREADS`` if set, else one per core this
process may run on; the ``processes`` and ``dask`` LocalCluster executors set it
in their workers so that workers times threads stays within the cores.

The plant's numeric parameters are inputs of the generated code, so one compiled
library serves every scenario override and every sampled plant variant. The
library is built once per closed-loop structure with the system C compiler
(``build``, which also compiles the gradient optimisers' NLP): its C source and
the ``.so`` lie side by side under ``$XDG_CACHE_HOME/tuner`` (by default
``~/.cache/tuner``), named by a hash of the CPU model, the compiler's version,
the flags and the source. A compiler that refuses ``-fopenmp`` gets a serial
build; one that refuses the code makes ``simulation.backend: auto`` warn once and
run on NumPy, and ``compiled`` an error.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from tuner.plants.contract import (Plant, describe_exception, fails_by_limits, has_outputs,
                                   output_names, outputs, row_parameters)
from tuner.errors import SpecError
from tuner.simulation.lanes import lanes_source
from tuner.objectives.metrics import saturation_thresholds
from tuner.objectives.specs import Channel
from tuner.simulation.simulate import Schedule, Trace, simulate
from tuner.simulation.loop_model import LoopModel
from tuner.maths.ops import NUMPY, casadi_ops
import casadi as ca
from tuner.simulation.rollout import closed_loop
from tuner.controllers.loops import LoopController

__all__ = ["CompileError", "CompiledLoop", "Library", "available_cores", "build", "cache_folder",
           "cache_key", "check_backend", "compiler", "compiler_available", "compile_loop",
           "cpu_model", "default_threads", "driver_source", "flags", "obstacle", "pairwise_leaves",
           "plant_obstacle", "STREAMED",
           "simulator", "TraceError", "varied_fields", "warn_fallback"]

#: Rows per call of the generated sample: 8 doubles fill one AVX-512 register. A batch
#: of fewer rows runs one row per call, as a wide call computes its empty lanes too.
LANES = 8

#: Flags of every build, before the optimisation level and ``-fopenmp``. No fused
#: multiply-adds (``-ffp-contract=off``): they round differently from NumPy's separate steps.
#: ``-fno-trapping-math`` lets the compiler evaluate both sides of a select (``fmin``,
#: ``fmax``, comparisons), which it needs to vectorise the lanes of a sample; it changes no
#: value, only whether a floating-point exception could trap.
FLAGS = ("-march=native", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math",
         "-fPIC", "-shared")

#: The warning a fallback prints, once per process and reason: ``{reason}`` is the compiler's
#: first error line (cut at 80 characters), ``{instead}`` what runs instead.
WARNING = "warning: compiled backend unavailable ({reason}); {instead}"


class CompileError(RuntimeError):
    """The C compiler refused a source.

    Attributes
    ----------
    reason
        The compiler's first error line, cut at 80 characters.
    """

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class TraceError(CompileError):
    """The plant's code does not run with its per-row fields (``row_parameters``) as CasADi
    symbols, so there is no C code to compile; ``reason`` says what it raised."""


@dataclass(frozen=True)
class Library:
    """A built shared library and the C source it was built from, side by side in the cache.

    Attributes
    ----------
    path
        The ``.so`` file.
    source
        The ``.c`` file beside it (same name but the suffix).
    parallel
        Built with ``-fopenmp``: its ``#pragma omp parallel`` loops run on threads.
    """

    path: Path
    source: Path
    parallel: bool

    def load(self) -> ctypes.CDLL:
        """The library, loaded into this process."""
        return ctypes.CDLL(str(self.path))


def compiler() -> str:
    """The C compiler: ``$CC``, else ``cc``."""
    return os.environ.get("CC", "cc")


def compiler_available() -> bool:
    """True when the C compiler (``compiler()``) is on the PATH."""
    return shutil.which(compiler()) is not None


def available_cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def default_threads() -> int:
    """Threads of a compiled loop: ``OMP_NUM_THREADS`` if set, else ``available_cores()``."""
    value = os.environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    return int(value) if value.isdigit() and int(value) > 0 else available_cores()


@dataclass(frozen=True)
class CompiledLoop:
    """A compiled closed loop: ``simulate`` runs R rows like ``tuner.simulation.simulate.simulate``.

    Attributes
    ----------
    libraries
        Lanes per call (1 and ``LANES``) to the loaded shared library with its
        ``rollout`` entry point.
    names
        Controller parameter names, in the order the library reads them.
    plant_fields
        Plant parameters the library reads per row, in order.
    n_z
        Closed-loop state size (plant state, controller state, and the held inputs of a
        plant with outputs).
    threads
        OpenMP threads ``simulate`` runs its blocks of rows on.
    constants
        The plant's other fields, compiled into the library: field -> value.
    """

    libraries: dict[int, Any]
    names: tuple[str, ...]
    plant_fields: tuple[str, ...]
    n_z: int
    threads: int
    constants: dict[str, Any]

    def simulate(self, plant: Plant, controller: LoopController, params: dict[str, Any],
                 x0: np.ndarray, measured: np.ndarray, schedule: Schedule) -> Trace:
        """Same arguments and result as ``tuner.simulation.simulate.simulate`` (NumPy backend).

        A ``plant`` whose constant fields (``constants``) differ from the compiled ones runs
        on NumPy, with a warning naming the field (``warn_fallback``).
        """
        changed = self._changed(plant)
        if changed is not None:
            warn_fallback(f"plant field {changed!r} differs from the compiled value and is a "
                          "constant of the code", "simulating on numpy")
            return simulate(plant, controller, params, x0, measured, schedule)
        n_rows, n_x = x0.shape
        n_samples = schedule.t.size - 1
        xs = np.empty((n_rows, n_samples + 1, n_x))
        us = np.empty((n_rows, n_samples + 1, len(plant.input_names)))
        ys = np.empty((n_rows, n_samples + 1, len(output_names(plant)))) \
            if has_outputs(plant) else None
        failed_at = np.empty(n_rows)
        stop = np.full(schedule.references.shape[1], n_samples, dtype=np.int_)
        self._run(plant, controller, params, x0, measured, schedule, failed_at, stop,
                  [_ptr(xs), _ptr(us), None if ys is None else _ptr(ys)], _NO_PROBES)
        rs = schedule.references.transpose(1, 0, 2)[schedule.rows]
        return Trace(schedule.t, xs, us, rs, failed_at, ys)

    def stream(self, plant: Plant, controller: LoopController, params: dict[str, Any],
               x0: np.ndarray, measured: np.ndarray, schedule: Schedule,
               probes: Sequence[Sequence[tuple[Channel, str]]], durations: Sequence[float],
               dt_hold: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The metrics of ``probes`` computed as the rows run, without traces.

        Parameters
        ----------
        plant, controller, params, x0, measured, schedule
            As for ``simulate``.
        probes
            Per scenario (in the schedule's order), its ``(channel, metric)`` pairs; every
            metric is one of ``STREAMED``.
        durations
            Per scenario, its duration, s: a row stops at its scenario's last sample (a
            failure after a scenario's end does not count).
        dt_hold
            Hold time of a sample, s (time in saturation).

        Returns
        -------
        (R, P) array and (R,) array, or None
            Row i's value of probe j of its scenario at ``[i, j]`` (P the most probes of a
            scenario), equal bit for bit to ``channel.metric`` on ``simulate``'s trace; the
            failure times, ``simulate``'s where a row failed within its scenario's duration
            and else inf or a time after the duration. None if ``plant``'s constant fields
            differ from the compiled ones (``simulate`` then runs on NumPy).
        """
        if self._changed(plant) is not None:
            return None
        n_samples = schedule.t.size - 1
        ints: list[list[int]] = []
        reals: list[tuple[float, ...]] = []
        leaves: list[tuple[int, int]] = []
        first = [0]
        stop = np.empty(len(probes), dtype=np.int_)
        integrals = buffered = 0
        failures = np.arange(1, n_samples + 1) * controller.dt  # failed_at of each sample
        for s, pairs in enumerate(probes):
            channels = {channel.signal: channel for channel, _ in pairs}
            for signal, channel in channels.items():
                begin, end = channel.window.start, channel.window.stop
                final = channel.kind == "response" and channel.target == "final"
                reference = -2 if final else -1 if channel.reference is None \
                    else channel.reference
                slots = [-1] * len(STREAMED)
                for j, (c, name) in enumerate(pairs):
                    if c.signal == signal:
                        slots[STREAMED[name]] = j
                summed = [-1] * len(_INTEGRALS)
                for j, name in enumerate(_INTEGRALS):
                    if slots[STREAMED[name]] >= 0:
                        summed[j] = integrals
                        integrals += 1
                mask = sum(1 << i for i, slot in enumerate(slots) if slot >= 0)
                ints.append([int(channel.kind == "input"), channel.column, reference, begin,
                             end, mask, 2 * len(leaves), buffered, *slots, *summed])
                reals.append((np.nan if channel.scale is None else channel.scale,
                              channel.band, *saturation_thresholds(*channel.limits), dt_hold))
                leaves.extend(pairwise_leaves(end - begin - 1))
                buffered += end - begin if final else 0
            first.append(len(ints))
            counted = np.flatnonzero(failures <= durations[s])  # samples whose failure counts
            stop[s] = min(n_samples, max([c.window.stop - 1 for c, _ in pairs]
                                         + [int(counted[-1]) if counted.size else 0]))
        slots = max(len(pairs) for pairs in probes)
        values = np.full((x0.shape[0], max(slots, 1)), np.nan)
        failed_at = np.empty(x0.shape[0])
        arrays = (np.array(first, dtype=np.intc),
                  np.array(ints, dtype=np.intc).reshape(len(ints), 8 + len(STREAMED)
                                                        + len(_INTEGRALS)),
                  np.array(reals, dtype=np.float64).reshape(len(reals), 5),
                  np.array(leaves or [(0, 0)], dtype=np.intc),
                  np.ascontiguousarray(schedule.references),
                  np.ascontiguousarray(schedule.t, dtype=np.float64))
        self._run(plant, controller, params, x0, measured, schedule, failed_at, stop,
                  [None, None, None],
                  [*(a.ctypes.data_as(ctypes.c_void_p) for a in arrays), integrals, buffered,
                   slots, _ptr(values)])
        return values, failed_at

    def _changed(self, plant: Plant) -> str | None:
        """The first constant field whose value in ``plant`` differs from the compiled one."""
        return next((n for n, v in self.constants.items()
                     if not _same(getattr(plant, n), v)), None)

    def _run(self, plant: Plant, controller: LoopController, params: dict[str, Any],
             x0: np.ndarray, measured: np.ndarray, schedule: Schedule, failed_at: np.ndarray,
             stop: np.ndarray, traces: list[ctypes.c_void_p | None],
             probes: list[ctypes.c_void_p | int | None]) -> None:
        """Run ``rollout`` (``loop_driver.c``) on the rows of ``schedule``, each to its
        scenario's ``stop`` sample: ``traces`` points at xs, us and ys, or is None where
        ``probes`` gives the probes' arrays and where their metrics go."""
        rows = schedule.rows
        n_rows, n_x = x0.shape
        p = np.ascontiguousarray(np.stack(
            [np.broadcast_to(np.asarray(params[n], dtype=float), (n_rows,)) for n in self.names],
            axis=1))
        q = np.ascontiguousarray(np.stack(
            [np.broadcast_to(np.asarray(getattr(plant, n), dtype=float), (n_rows,))
             for n in self.plant_fields], axis=1)) if self.plant_fields else np.zeros((n_rows, 1))
        u0 = np.zeros((n_rows, len(plant.input_names)))
        y0 = outputs(plant, x0, u0, NUMPY)
        s0 = controller.initial_state(y0[:, measured] + schedule.noise[0][rows],
                                      schedule.references[0][rows], NUMPY)
        held = u0 if has_outputs(plant) else np.zeros((n_rows, 0))  # z ends with u_{k-1}
        z0 = np.ascontiguousarray(np.concatenate([x0, np.reshape(s0, (n_rows, -1)), held],
                                                 axis=1))
        references = np.ascontiguousarray(schedule.loop_inputs)            # (N+1, S, 2L)
        # (N, substeps, S, nd) -> (N, S, substeps, nd): one sample's (nd, substeps) column-major
        disturbances = np.ascontiguousarray(schedule.disturbances.transpose(0, 2, 1, 3))
        low = np.full((n_rows, n_x), -np.inf)   # per row: a limit may be a (K,) parameter
        high = np.full((n_rows, n_x), np.inf)
        for name, (a, b) in plant.state_limits.items():
            i = plant.state_names.index(name)
            low[:, i], high[:, i] = a, b
        scenario = np.ascontiguousarray(rows, dtype=np.int_)
        self.libraries[LANES if n_rows >= LANES else 1].rollout(
            n_rows, schedule.t.size - 1, self.threads, _ptr(z0), _ptr(p), _ptr(q),
            _ptr(references), _ptr(disturbances), scenario.ctypes.data_as(ctypes.c_void_p),
            references.shape[1], _ptr(low), _ptr(high), ctypes.c_double(controller.dt),
            *traces, _ptr(failed_at), stop.ctypes.data_as(ctypes.c_void_p), *probes)


#: ``rollout``'s probe arguments when it writes traces: no probes.
_NO_PROBES: list[ctypes.c_void_p | int | None] = [None] * 6 + [0, 0, 0, None]

#: The metrics the compiled loop computes as it runs (``CompiledLoop.stream``), by name: the
#: numbers loop_driver.c knows them by. Any other metric is computed on a trace.
STREAMED: dict[str, int] = {name: i for i, name in enumerate(
    ("rise_time", "settling_time", "overshoot", "peak_error", "steady_state_error", "iae",
     "ise", "itae", "effort", "peak_abs", "saturation_time"))}

#: The integrals among `STREAMED`, in the order loop_driver.c keeps their sums.
_INTEGRALS = ("iae", "ise", "itae", "effort")


@lru_cache(maxsize=None)
def pairwise_leaves(n: int) -> tuple[tuple[int, int], ...]:
    """The order of NumPy's pairwise sum of ``n`` contiguous terms (``numpy.add.reduce``):
    its leaves of at most 128 terms in turn, as (length, partial sums joined after it)."""
    if n <= 128:
        return ((n, 0),)
    half = n // 2 - n // 2 % 8
    left, right = pairwise_leaves(half), pairwise_leaves(n - half)
    return left + right[:-1] + ((right[-1][0], right[-1][1] + 1),)


def _same(value: Any, compiled: Any) -> bool:
    """True if a plant field's value (a scalar, or one per row) is the compiled one."""
    if value is compiled:
        return True
    try:
        return bool(np.all(np.asarray(value) == np.asarray(compiled)))
    except (TypeError, ValueError):  # shapes or types that do not compare
        return False


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    assert a.flags.c_contiguous and a.dtype == np.float64
    return a.ctypes.data_as(ctypes.c_void_p)


def compile_loop(problem: LoopModel, threads: int | None = None) -> CompiledLoop:
    """Generate, compile (or take from the cache) and load the closed loop of ``problem``.

    ``threads`` defaults to ``default_threads()``; a library built without OpenMP
    (``build``) runs on one.

    Raises
    ------
    CompileError
        If the C compiler refuses the generated code (`TraceError` if the plant's code
        fails on symbolic parameters).
    """
    plant = problem.plant
    fields = row_parameters(plant)
    symbols = ca.SX.sym("q", max(len(fields), 1))
    try:
        symbolic_plant = dataclasses.replace(
            plant, **{name: symbols[i] for i, name in enumerate(fields)})
        loop = closed_loop(problem, symbolic_plant, symbols, quantise=True)
        inputs = loop.sample.sx_in()
        z_next, u_k, _, y_k = loop.sample.call(inputs)
        # a plant with outputs also gives y_k = outputs(x_k, u_{k-1}), as Trace.y holds
        sample = ca.Function("sample", inputs,
                             [z_next, u_k, y_k] if has_outputs(plant) else [z_next, u_k])
        x, u = ca.SX.sym("x", len(plant.state_names)), ca.SX.sym("u", len(plant.input_names))
        held_outputs = ca.Function("outputs", [x, u, symbols],
                                   [outputs(symbolic_plant, x, u, casadi_ops())])
    except Exception as exc:  # the plant's code on symbolic parameters
        raise TraceError(f"{type(plant).__name__} fails with its float fields as CasADi "
                         f"symbols ({describe_exception(exc)}); constant_fields lists the "
                         "fields to build into the code") from None
    n_y = len(output_names(plant)) if has_outputs(plant) else 0
    sizes = {"NZ": sample.nnz_in(0), "NX": len(plant.state_names),
             "NP": sample.nnz_in(1), "NR": sample.nnz_in(2), "ND": sample.nnz_in(3),
             "NQ": sample.nnz_in(4), "NU": sample.size1_out(1), "NY": n_y,
             "NL": problem.schedule.references.shape[2]}
    code = lanes_source(sample, "sample_lanes")
    if n_y:
        code += lanes_source(held_outputs, "outputs_lanes")
    code += driver_source()
    libraries = {}
    parallel = True
    for lanes in (1, LANES):
        defines = "".join(f"#define {name} {value}\n"
                          for name, value in {"LANES": lanes, **sizes}.items())
        built = build("#include <math.h>\n#include <stdlib.h>\n#include <string.h>\n" + defines + code,
                      "loop")
        parallel = parallel and built.parallel
        library = built.load()
        library.rollout.restype = None
        library.rollout.argtypes = ([ctypes.c_int] * 3 + [ctypes.c_void_p] * 6 + [ctypes.c_int]
                                    + [ctypes.c_void_p] * 2 + [ctypes.c_double]
                                    + [ctypes.c_void_p] * 11 + [ctypes.c_int] * 3
                                    + [ctypes.c_void_p])
        libraries[lanes] = library
    constants = {f.name: getattr(plant, f.name) for f in dataclasses.fields(plant)
                 if f.name not in fields}
    return CompiledLoop(libraries, loop.names, fields, loop.sample.size1_in(0),
                        (threads or default_threads()) if parallel else 1, constants)


def driver_source() -> str:
    """The hand-written C driver (``tuner/simulation/loop_driver.c``): runs the generated sample
    over blocks of ``LANES`` rows and over the samples, with failure freezing."""
    return resources.files("tuner.simulation").joinpath("loop_driver.c").read_text(encoding="utf-8")


def cache_folder() -> Path:
    """Where built libraries and their C sources live: ``$XDG_CACHE_HOME/tuner``
    (by default ``~/.cache/tuner``)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tuner"


@lru_cache(maxsize=1)
def cpu_model() -> str:
    """The CPU model: ``model name`` in /proc/cpuinfo, else ``platform.processor()``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                return value.strip()
    except OSError:
        pass
    return platform.processor()


@lru_cache(maxsize=None)
def compiler_version(cc: str) -> str:
    """The first line ``cc --version`` prints (empty if it prints nothing or fails)."""
    try:
        result = subprocess.run([cc, "--version"], capture_output=True, text=True)
    except OSError:
        return ""
    lines = (result.stdout or result.stderr).splitlines()
    return lines[0].strip() if lines else ""


def flags(optimisation: str, parallel: bool) -> tuple[str, ...]:
    """The compiler flags of a build: ``optimisation`` (e.g. ``-O3``), ``FLAGS`` and, if
    ``parallel``, ``-fopenmp``."""
    return (optimisation, *FLAGS, *(("-fopenmp",) if parallel else ()))


def cache_key(source: str, cc: str, build_flags: tuple[str, ...]) -> str:
    """16 hex digits of the SHA-256 of the CPU model, the compiler's version line, the
    flags and the source: a library built for another CPU (``-march=native``), by
    another compiler or with other flags is never loaded."""
    text = "\n".join([cpu_model(), compiler_version(cc), " ".join(build_flags), source])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def build(source: str, stem: str, optimisation: str = "-O3", parallel: bool = True) -> Library:
    """Compile C ``source`` into a shared library, or take it from the cache.

    The source is written to ``cache_folder() / f"{stem}_{key}.c"`` and the library
    built beside it as ``{stem}_{key}.so`` (``cache_key``), so the code that runs
    can be read. With ``parallel``, a build with ``-fopenmp`` that fails is tried
    once more without it (serial: the ``#pragma omp`` lines are then ignored). The
    outcome, failure included, is kept for the life of the process.

    Parameters
    ----------
    source
        A whole C translation unit.
    stem
        The files' name prefix (what they hold: ``loop``, ``nlp``).
    optimisation
        The optimisation flag.
    parallel
        Build with OpenMP if the compiler can.

    Raises
    ------
    CompileError
        If the compiler (``compiler()``) refuses the source.
    """
    outcome = _built(source, stem, optimisation, parallel, compiler(), cache_folder())
    if isinstance(outcome, CompileError):
        raise outcome
    return outcome


@lru_cache(maxsize=None)
def _built(source: str, stem: str, optimisation: str, parallel: bool, cc: str,
           cache: Path) -> Library | CompileError:
    if parallel:
        try:
            return _compile(source, stem, flags(optimisation, True), cc, cache, True)
        except CompileError:
            pass  # no OpenMP (Apple's clang): a serial build follows
    try:
        return _compile(source, stem, flags(optimisation, False), cc, cache, False)
    except CompileError as exc:
        return exc


def _compile(source: str, stem: str, build_flags: tuple[str, ...], cc: str, cache: Path,
             parallel: bool) -> Library:
    key = cache_key(source, cc, build_flags)
    target = cache / f"{stem}_{key}.so"
    c_file = target.with_suffix(".c")
    cache.mkdir(parents=True, exist_ok=True)
    if c_file.exists() and target.exists():
        return Library(target, c_file, parallel)
    # written under a private folder and renamed: a concurrent build finds whole files or none
    with tempfile.TemporaryDirectory(dir=cache, prefix=".build-") as folder:
        partial = Path(folder) / target.name
        partial.with_suffix(".c").write_text(source)
        os.replace(partial.with_suffix(".c"), c_file)  # kept even if the compiler refuses it
        if not target.exists():
            result = subprocess.run([cc, *build_flags, str(c_file), "-o", str(partial),
                                     "-lm"], capture_output=True, text=True)
            if result.returncode:
                raise CompileError(_first_error(result.stderr.replace(str(c_file), c_file.name),
                                                f"{cc} exited with status "
                                                f"{result.returncode}"))
            os.replace(partial, target)
    return Library(target, c_file, parallel)


def _first_error(stderr: str, otherwise: str) -> str:
    """The first line of ``stderr`` that holds ``error:`` (else its first line, else
    ``otherwise``), cut at 80 characters."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    line = next((l for l in lines if "error:" in l.lower()), lines[0] if lines else otherwise)
    return line if len(line) <= 80 else line[:77] + "..."


def warn_fallback(reason: str, instead: str) -> None:
    """Print ``WARNING`` on stderr, once per process for each reason and fallback."""
    line = WARNING.format(reason=reason, instead=instead)
    if line not in _warned:
        _warned.add(line)
        print(line, file=sys.stderr)


_warned: set[str] = set()


def obstacle(plant: Plant, controller: LoopController, varied: Iterable[str] = ()) -> str | None:
    """Why this closed loop cannot be compiled, or None if it can (``plant_obstacle`` too)."""
    if not compiler_available():
        return "'compiled' needs a C compiler (cc) on the PATH"
    if not controller.symbolic:
        return ("'compiled' needs every loop on the CasADi backend; fuzzy loops with tuned "
                "rule consequents, bisector or mean-of-maximum are not")
    reason = plant_obstacle(plant, varied)
    return None if reason is None else f"'compiled' cannot run this plant: {reason}"


def plant_obstacle(plant: Plant, varied: Iterable[str] = ()) -> str | None:
    """Why the plant cannot be compiled (the rules in ``tuner.plants.contract``), or None.

    ``varied`` names the plant fields that scenarios or plant variants give other values:
    a constant of the generated code (a field not in ``row_parameters``) may not be one.
    """
    if not fails_by_limits(plant):
        return (f"{type(plant).__name__}.failed is a test of its own, and the C code tests "
                "outside_limits (failed = outside_limits compiles)")
    baked = sorted(set(varied) - set(row_parameters(plant)))
    if baked:
        return (f"plant field {baked[0]!r} is a constant of the C code (no float, or in "
                "constant_fields), and the spec varies it")
    return None


def varied_fields(plant: Plant, overrides: Iterable[Mapping[str, Any]]) -> list[str]:
    """The plant fields that some of ``overrides`` (scenario parameters) set to another value."""
    return sorted({name for changes in overrides for name, value in changes.items()
                   if not _same(value, getattr(plant, name))})


def check_backend(backend: str, plant: Plant, controller: LoopController,
                  varied: Iterable[str] = ()) -> None:
    """Raise SpecError if ``simulation.backend: compiled`` cannot be had (``obstacle``)."""
    reason = obstacle(plant, controller, varied)
    if backend == "compiled" and reason is not None:
        raise SpecError("simulation.backend", reason)


def simulator(problem: LoopModel, backend: str) -> Callable[..., Trace]:
    """The simulation function for ``backend`` (``"auto"``, ``"numpy"`` or ``"compiled"``).

    ``auto`` compiles when nothing stands in the way (``obstacle``) and otherwise
    runs on NumPy, warning (``WARNING``) when the plant is what stands in the way
    (``plant_obstacle``); if the compiler then refuses the code, it warns and runs
    on NumPy. ``compiled`` was checked by ``check_backend`` when the
    problem was built.

    Raises
    ------
    SpecError
        At ``simulation.backend``, if ``backend`` is ``compiled`` and the compiler
        refuses the code.
    """
    if backend == "numpy":
        return simulate
    varied = varied_fields(problem.plant, [sc.params for sc in problem.scenarios])
    if obstacle(problem.plant, problem.controller, varied) is not None:
        reason = plant_obstacle(problem.plant, varied)
        if reason is not None:
            warn_fallback(reason, "simulating on numpy")
        return simulate
    try:
        return compile_loop(problem).simulate
    except CompileError as exc:
        if backend == "compiled":
            raise SpecError("simulation.backend", exc.reason if isinstance(exc, TraceError)
                            else f"the C compiler failed: {exc.reason}") from None
        warn_fallback(exc.reason, "simulating on numpy")
        return simulate
