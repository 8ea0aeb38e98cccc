"""The batched simulation as compiled C: CasADi generates the sample, a small driver loops it.

The closed-loop sample of ``tuner.rollout`` (the same plant and controller
formulas the NumPy simulation runs) is generated as C by CasADi's
``CodeGenerator``. A driver of a few dozen lines (``DRIVER`` below) runs it over
every row and sample with OpenMP threads over rows and keeps the NumPy
simulation's bookkeeping: a row whose state leaves the plant's ``state_limits``
or stops being finite is frozen at its last good state with its inputs held, and
its failure time recorded. Rows are independent, so the result does not depend
on the number of threads.

The plant's numeric parameters are inputs of the generated code, so one compiled
library serves every scenario override and every sampled plant variant. The
library is built once per closed-loop structure with the system C compiler and
cached under ``$XDG_CACHE_HOME/tuner`` (by default ``~/.cache/tuner``), keyed by
a hash of its source.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import numpy as np

from plants.contract import has_outputs
from tuner.errors import SpecError
from tuner.simulate import Schedule, Trace, simulate

__all__ = ["CompiledLoop", "check_backend", "compiler_available", "compile_loop", "obstacle",
           "simulator"]

#: Loops the generated ``sample`` over rows (OpenMP) and samples, with failure freezing.
DRIVER = r"""
#include <math.h>
#include <stdlib.h>
#include <string.h>

int rollout(int rows, int n_samples, int n_threads,
            int nz, int nx, int np_, int nq, int nr, int nd, int nu,
            const double* z0, const double* p, const double* q,
            const double* r, const double* d, const long* scenario, int n_scenarios,
            const double* low, const double* high, double dt,
            double* xs, double* us, double* failed_at) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  sample_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  int error = 0;
  #pragma omp parallel for num_threads(n_threads) schedule(static)
  for (int row = 0; row < rows; ++row) {
    casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
    double* w = malloc(sizeof(double) * (sz_w + 1));
    double* z = malloc(sizeof(double) * 2 * nz);
    double* u = malloc(sizeof(double) * nu);
    double* z_next = z + nz;
    const double* arg[5];
    double* res[2];
    memcpy(z, z0 + (size_t)row * nz, sizeof(double) * nz);
    long s = scenario[row];
    double* x_out = xs + (size_t)row * (n_samples + 1) * nx;
    double* u_out = us + (size_t)row * (n_samples + 1) * nu;
    failed_at[row] = INFINITY;
    for (int k = 0; k <= n_samples; ++k) {
      arg[0] = z;
      arg[1] = p + (size_t)row * np_;
      arg[2] = r + ((size_t)k * n_scenarios + s) * nr;
      arg[3] = d + ((size_t)(k < n_samples ? k : 0) * n_scenarios + s) * nd;
      arg[4] = q + (size_t)row * nq;
      res[0] = z_next;
      res[1] = u;
      if (sample(arg, res, iw, w, 0)) { error = 1; }
      memcpy(x_out + (size_t)k * nx, z, sizeof(double) * nx);
      memcpy(u_out + (size_t)k * nu, u, sizeof(double) * nu);
      if (k == n_samples) break;
      int dead = 0;
      for (int i = 0; i < nx; ++i) {
        double v = z_next[i];
        if (!isfinite(v) || v <= low[i] || v >= high[i]) dead = 1;
      }
      if (dead) {
        failed_at[row] = (k + 1) * dt;
        for (int j = k + 1; j <= n_samples; ++j) {
          memcpy(x_out + (size_t)j * nx, z, sizeof(double) * nx);
          memcpy(u_out + (size_t)j * nu, u, sizeof(double) * nu);
        }
        break;
      }
      memcpy(z, z_next, sizeof(double) * nz);
    }
    free(iw); free(w); free(z); free(u);
  }
  return error;
}
"""

FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fPIC", "-shared", "-fopenmp")


def compiler_available() -> bool:
    """True when a C compiler (``$CC``, else ``cc``) is on the PATH."""
    return shutil.which(os.environ.get("CC", "cc")) is not None


def _numeric_fields(plant: Any) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(plant)
                 if isinstance(getattr(plant, f.name), (int, float, np.ndarray))
                 and not isinstance(getattr(plant, f.name), bool))


@dataclass(frozen=True)
class CompiledLoop:
    """A compiled closed loop: ``simulate`` runs R rows like ``tuner.simulate.simulate``.

    Attributes
    ----------
    library
        The loaded shared library with its ``rollout`` entry point.
    names
        Controller parameter names, in the order the library reads them.
    plant_fields
        Plant parameters the library reads per row, in order.
    n_z
        Closed-loop state size (plant state then controller state).
    """

    library: Any
    names: tuple[str, ...]
    plant_fields: tuple[str, ...]
    n_z: int
    threads: int

    def simulate(self, plant: Any, controller: Any, params: dict[str, Any], x0: np.ndarray,
                 measured: np.ndarray, schedule: Schedule) -> Trace:
        """Same arguments and result as ``tuner.simulate.simulate`` (NumPy backend)."""
        from tuner.ops import NUMPY

        rows = schedule.rows
        n_rows, n_x = x0.shape
        n_samples = schedule.t.size - 1
        p = np.ascontiguousarray(np.stack(
            [np.broadcast_to(np.asarray(params[n], dtype=float), (n_rows,)) for n in self.names],
            axis=1))
        q = np.ascontiguousarray(np.stack(
            [np.broadcast_to(np.asarray(getattr(plant, n), dtype=float), (n_rows,))
             for n in self.plant_fields], axis=1)) if self.plant_fields else np.zeros((n_rows, 1))
        s0 = controller.initial_state(x0[:, measured], schedule.references[0][rows], NUMPY)
        z0 = np.ascontiguousarray(np.concatenate([x0, np.reshape(s0, (n_rows, -1))], axis=1))
        references = np.ascontiguousarray(schedule.references)             # (N+1, S, L)
        # (N, substeps, S, nd) -> (N, S, substeps, nd): one sample's (nd, substeps) column-major
        disturbances = np.ascontiguousarray(schedule.disturbances.transpose(0, 2, 1, 3))
        low = np.full(n_x, -np.inf)
        high = np.full(n_x, np.inf)
        for name, (a, b) in plant.state_limits.items():
            i = plant.state_names.index(name)
            low[i], high[i] = a, b
        n_u = len(plant.input_names)
        xs = np.empty((n_rows, n_samples + 1, n_x))
        us = np.empty((n_rows, n_samples + 1, n_u))
        failed_at = np.empty(n_rows)
        scenario = np.ascontiguousarray(rows, dtype=np.int_)
        n_d = disturbances.shape[2] * disturbances.shape[3]
        status = self.library.rollout(
            n_rows, n_samples, self.threads, self.n_z, n_x, len(self.names), q.shape[1],
            references.shape[2], n_d, n_u, _ptr(z0), _ptr(p), _ptr(q), _ptr(references),
            _ptr(disturbances), scenario.ctypes.data_as(ctypes.c_void_p), references.shape[1],
            _ptr(low), _ptr(high), ctypes.c_double(controller.dt), _ptr(xs), _ptr(us),
            _ptr(failed_at))
        if status:
            raise RuntimeError("the compiled closed loop reported an evaluation error")
        rs = schedule.references.transpose(1, 0, 2)[rows]
        return Trace(schedule.t, xs, us, rs, failed_at)


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    assert a.flags.c_contiguous and a.dtype == np.float64
    return a.ctypes.data_as(ctypes.c_void_p)


def compile_loop(problem: Any, threads: int | None = None) -> CompiledLoop:
    """Generate, compile (or take from the cache) and load the closed loop of ``problem``."""
    import casadi as ca

    from tuner.rollout import closed_loop

    fields = _numeric_fields(problem.plant)
    symbols = ca.SX.sym("q", max(len(fields), 1))
    symbolic_plant = dataclasses.replace(
        problem.plant, **{name: symbols[i] for i, name in enumerate(fields)})
    loop = closed_loop(problem, symbolic_plant, symbols)
    inputs = loop.sample.sx_in()
    sample = ca.Function("sample", inputs, loop.sample.call(inputs)[:2])  # z_next, u
    generator = ca.CodeGenerator("sample.c", {"with_header": False, "casadi_int": "long long int"})
    generator.add(sample)
    source = generator.dump() + DRIVER
    library = _build(source)
    library.rollout.restype = ctypes.c_int
    library.rollout.argtypes = ([ctypes.c_int] * 10 + [ctypes.c_void_p] * 6 + [ctypes.c_int]
                                + [ctypes.c_void_p] * 2 + [ctypes.c_double]
                                + [ctypes.c_void_p] * 3)
    return CompiledLoop(library, loop.names, fields, loop.sample.size1_in(0),
                        threads or os.cpu_count() or 1)


@lru_cache(maxsize=None)
def _build(source: str) -> ctypes.CDLL:
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "tuner"
    cache.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256((source + " ".join(FLAGS)).encode()).hexdigest()[:16]
    target = cache / f"loop_{digest}.so"
    if not target.exists():
        with tempfile.TemporaryDirectory() as tmp:
            c_file = Path(tmp) / "loop.c"
            c_file.write_text(source)
            built = Path(tmp) / target.name
            compiler = os.environ.get("CC", "cc")
            result = subprocess.run([compiler, *FLAGS, str(c_file), "-o", str(built), "-lm"],
                                    capture_output=True, text=True)
            if result.returncode:
                raise RuntimeError(f"compiling the closed loop failed: {result.stderr.strip()}")
            os.replace(built, target)  # atomic: a concurrent build finds a whole file or none
    return ctypes.CDLL(str(target))


def obstacle(plant: Any, controller: Any) -> str | None:
    """Why this closed loop cannot be compiled, or None if it can."""
    if not compiler_available():
        return "'compiled' needs a C compiler (cc) on the PATH"
    if not controller.symbolic:
        return ("'compiled' needs every loop on the CasADi backend; fuzzy loops with tuned "
                "rule consequents, bisector or mean-of-maximum are not")
    if has_outputs(plant) or type(plant).__module__.split(".")[0] != "plants":
        return ("'compiled' runs the shipped plants whose outputs are their states and "
                "whose failure is their state_limits; this plant runs on numpy")
    return None


def check_backend(backend: str, plant: Any, controller: Any) -> None:
    """Raise SpecError if ``simulation.backend: compiled`` cannot be had."""
    reason = obstacle(plant, controller)
    if backend == "compiled" and reason is not None:
        raise SpecError("simulation.backend", reason)


def simulator(problem: Any, backend: str) -> Callable[..., Trace]:
    """The simulation function for ``backend`` (``"auto"``, ``"numpy"`` or ``"compiled"``).

    ``auto`` compiles when nothing stands in the way (``obstacle``) and otherwise
    runs on NumPy; ``compiled`` was checked by ``check_backend`` when the problem
    was built.
    """
    if backend == "numpy" or obstacle(problem.plant, problem.controller) is not None:
        return simulate
    return compile_loop(problem).simulate
