"""Frequency responses and margins of the sampled PID loops, batched over candidates.

The loop is the one ``tuner.analysis.linear`` hands python-control, evaluated with
NumPy for K candidates at once: the plant linearised at ``stability.state`` and
sampled with a zero-order hold at the controller's ``dt`` (``x+ = Ad x + Bd u``,
``y = C x + D u``), the mixing, and each loop's discrete PID ``C_j(z)``
(``PIDLoop.parallel`` and ``PIDLoop.gain_factors``, the one account of what the loop
runs). On the unit circle ``z = exp(j w dt)``, with ``w`` in rad/s up to the Nyquist
frequency ``pi / dt``:

- ``P(z) = (C (z I - Ad)^-1 Bd + D) M``, ``(L, L)``: loop outputs to measurements;
- ``L_j = C_j G_j``, ``G_j = [(I + P Ct_j)^-1 P]_jj`` with ``Ct_j`` the controllers
  with loop j's left out: loop j broken at its output, every other loop closed;
- ``S_j = 1 / (1 + L_j)``, ``T_j = L_j / (1 + L_j)``;
- ``R_j = [(I + P C)^-1 P]_jj Cr_j``: the closed loop from loop j's reference to its
  measurement (``Cr_j``, ``PIDLoop.reference_transfer``: the setpoint weights ``b``,
  ``c`` act on the reference's path).

The quantities (python-control's definitions, ``stability_margins``, ``bandwidth``):

- ``gain_margin``: ``|20 log10 |L_j||`` at the phase crossover (``L_j`` real and
  negative) nearest 0 dB, dB: how far the loop gain may move, up or down, before the
  closed loop is unstable (python-control's ``gm`` is ``1 / |L_j|`` there: below 1, as
  for a loop around an unstable plant, the limit is a reduction); ``inf`` without a
  phase crossover;
- ``phase_margin``: ``angle(L_j) + 180`` (wrapped to [-180, 180)) at the gain crossover
  (``|L_j| = 1``) with the smallest ``|margin|``, degrees; ``inf`` without one;
- ``crossover``: the frequency of that gain crossover, rad/s (undefined without one);
- ``disk_margin``: the balanced (skew 0) disk margin ``alpha = 1 / max |S_j - 1/2|``;
- ``sensitivity_peak``, ``complementary_peak``: ``max |S_j|``, ``max |T_j|``;
- ``bandwidth``: the lowest frequency where ``|R_j|`` falls 3 dB (a factor
  ``10^(-3/20)``) below its zero-frequency gain, rad/s; ``inf`` if it never does;
  undefined for a loop whose zero-frequency gain is below ``DC_FLOOR`` (it does not
  follow a constant reference: a robot's tilt, held at 0 by its position loop).

Crossings are found on a logarithmic grid (``tuner.analysis.linear.frequency_grid``)
and refined by regula falsi on the response itself (exact at any ``w``); peaks by golden
section search about the grid's largest value. The margins describe a stable closed
loop only: a candidate whose sampled closed loop has a pole outside the unit circle
(spectral radius of the closed-loop matrix above ``1 + UNSTABLE_TOLERANCE``, the
stability screen's) gets NaN,
"undefined", for every quantity.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import scipy.linalg

from tuner.analysis.stability import UNSTABLE_TOLERANCE
from tuner.analysis.linear import (Linearisation, frequency_grid, linearise, operating_state,
                                   pid_loops)
from tuner.controllers.loops import mixing_name
from tuner.errors import SpecError
from tuner.controllers.pid import PIDLoop
from tuner.plants.contract import Plant
from tuner.simulation.loop_model import LoopModel

__all__ = ["QUANTITIES", "SampledPlant", "LoopResponses", "zoh_plants", "plants_of",
           "loop_quantities", "peak_frequencies"]

#: The quantities and their units, in the order of the spec's keys.
QUANTITIES = {"gain_margin": "dB", "phase_margin": "deg", "disk_margin": "alpha",
              "sensitivity_peak": "abs", "complementary_peak": "abs", "crossover": "rad/s",
              "bandwidth": "rad/s"}
#: The bandwidth's drop below the zero-frequency gain, dB.
BANDWIDTH_DROP = -3.0
#: Regula falsi steps on a crossing's grid cell (to about 1e-12 in log w), and
#: golden-section steps (each shrinking the bracket by 0.618) on a peak's two cells (to
#: about 1e-6 in log w, where a smooth peak's value is off by about 1e-12).
ROOT_STEPS = 10
GOLDEN = 20
#: Frequency (rad/s) times dt at which the zero-frequency gain is taken (z = 1 itself is a
#: pole of an integrating loop; the closed loop is smooth there).
DC = 1e-7
#: A zero-frequency gain below this does not follow a constant reference: no bandwidth.
DC_FLOOR = 1e-6


@dataclass(frozen=True)
class SampledPlant:
    """The ZOH-sampled linearisation of V plants, from their inputs to the loops'
    measurements: ``x+ = Ad x + Bd u``, ``y = C x + D u``.

    Attributes
    ----------
    Ad, Bd, C, D
        ``(V, n, n)``, ``(V, n, m)``, ``(V, L, n)``, ``(V, L, m)``.
    dt
        Sample time, s.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    def response(self, w: np.ndarray, plants: np.ndarray) -> np.ndarray:
        """``(N, F, L, m)`` response at ``z = exp(j w dt)``: ``w`` ``(N, F)`` rad/s on the
        plants ``plants`` ``(N,)`` (indices into V)."""
        z = np.exp(1j * np.asarray(w) * self.dt)
        n = self.Ad.shape[1]
        shifted = z[..., None, None] * np.eye(n) - self.Ad[plants][:, None]
        solved = np.linalg.solve(shifted, np.broadcast_to(
            self.Bd[plants][:, None], shifted.shape[:2] + self.Bd.shape[1:]))
        return self.C[plants][:, None] @ solved + self.D[plants][:, None]


def zoh_plants(linearisations: list[Linearisation], dt: float) -> SampledPlant:
    """The plants ``linearisations`` (one per variant) sampled with a zero-order hold."""
    ads, bds = [], []
    for lin in linearisations:
        n, m = lin.B.shape
        block = np.zeros((n + m, n + m))
        block[:n, :n], block[:n, n:] = lin.A, lin.B
        held = scipy.linalg.expm(block * dt) if np.isfinite(block).all() else block
        ads.append(held[:n, :n])
        bds.append(held[:n, n:])
    return SampledPlant(np.array(ads), np.array(bds), np.array([l.C for l in linearisations]),
                        np.array([l.D for l in linearisations]), dt)


def plants_of(problem: LoopModel, plants: list[Plant] | None = None) -> SampledPlant:
    """``plants`` (default: the problem's) linearised at the operating state
    (``stability.state``) and sampled at the controller's dt.

    A plant that no input holds at rest there gets NaN matrices: every candidate's
    quantities on it are undefined. The nominal plant must have its operating point
    (SpecError otherwise).
    """
    x = operating_state(problem)
    linearisations = []
    for i, plant in enumerate(plants or [problem.plant]):
        try:
            linearisations.append(linearise(problem, x, plant))
        except SpecError:
            if i == 0:
                raise
            lin = linearisations[0]
            linearisations.append(dataclasses.replace(
                lin, A=np.full_like(lin.A, np.nan), B=np.full_like(lin.B, np.nan)))
    return zoh_plants(linearisations, problem.controller.dt)


def _polyval(coefficients: Any, z: np.ndarray) -> np.ndarray:
    """Horner's rule with coefficients ``(degree + 1,)`` or ``(degree + 1, N)`` (one per row
    of ``z``, ``(N, F)``)."""
    c = np.asarray(coefficients, dtype=float)
    c = c.reshape(c.shape[0], -1, 1)
    out = np.zeros_like(z) + c[0]
    for term in c[1:]:
        out = out * z + term
    return out


@dataclass(frozen=True)
class LoopResponses:
    """N candidate loops, each on one of the V plants of ``plant``.

    Attributes
    ----------
    plant
        The sampled plants.
    plants
        ``(N,)`` the plant of each candidate.
    loops
        The controller's PID loops.
    mixing
        ``(N, m, L)`` weight of each loop's output in each plant input.
    gains
        ``(N, L, 6)`` each loop's parallel ``kp``, ``ki``, ``kd``, ``tf`` (``PIDLoop.parallel``)
        and setpoint weights ``b``, ``c``.
    """

    plant: SampledPlant
    plants: np.ndarray
    loops: tuple[PIDLoop, ...]
    mixing: np.ndarray
    gains: np.ndarray

    @classmethod
    def of(cls, problem: LoopModel, values: dict[str, Any], plant: SampledPlant,
           plants: np.ndarray) -> LoopResponses:
        """The candidates ``values`` (name -> scalar or ``(N,)``) of ``problem``'s PID loops."""
        loops = pid_loops(problem)
        controller = problem.controller
        n = len(plants)
        full = {k: np.broadcast_to(np.asarray(v, dtype=float), (n,)) for k, v in values.items()}
        mixing = np.zeros((n, len(controller.inputs), len(loops)))
        names = [loop.name for loop in loops]
        for a, loop_name in controller.mixing:
            mixing[:, controller.inputs.index(a), names.index(loop_name)] = full[
                mixing_name(a, loop_name)]
        gains = np.stack([np.stack(np.broadcast_arrays(*loop.parallel(full), *loop.weights(full)),
                                   axis=-1) for loop in loops], axis=1)
        return cls(plant, np.asarray(plants), loops, mixing, gains.astype(float))

    def take(self, rows: np.ndarray) -> LoopResponses:
        """The candidates ``rows``."""
        return dataclasses.replace(self, plants=self.plants[rows], mixing=self.mixing[rows],
                                   gains=self.gains[rows])

    # --- responses at z = exp(j w dt), w (N, F) -------------------------------------------
    def controllers(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(N, F, L)`` each loop's ``C_j`` (feedback path) and ``Cr_j`` (reference path)."""
        z = np.exp(1j * w * self.plant.dt)
        feedback, reference = [], []
        for j, loop in enumerate(self.loops):
            kp, ki, kd, tf, b, c = self.gains[:, j].T
            factors = loop.gain_factors(tf)
            terms = {g: _polyval(num, z) / _polyval(den, z) for g, (num, den) in factors.items()}
            fb = kp[:, None] * terms["kp"] + ki[:, None] * terms["ki"] + kd[:, None] * terms["kd"]
            ref = (b * kp)[:, None] * terms["kp"] + ki[:, None] * terms["ki"] + (
                c * kd)[:, None] * terms["kd"]
            feedback.append(fb)
            reference.append(ref)
        return np.stack(feedback, axis=-1), np.stack(reference, axis=-1)

    def _plant(self, w: np.ndarray, grid: np.ndarray | None) -> np.ndarray:
        """``(N, F, L, L)`` ``P`` at ``w``: on a shared ``grid`` each plant once."""
        if grid is None:
            raw = self.plant.response(w, self.plants)
        else:
            unique, index = np.unique(self.plants, return_inverse=True)
            raw = self.plant.response(np.broadcast_to(grid, (unique.size, grid.size)),
                                      unique)[index]
        return raw @ self.mixing[:, None]

    def responses(self, w: np.ndarray, grid: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """``(N, F, L)`` ``L_j``, ``S_j``, ``T_j`` and ``R_j`` at ``w`` ``(N, F)`` rad/s."""
        p = self._plant(w, grid)
        c, cr = self.controllers(w)
        size = len(self.loops)
        eye = np.eye(size)
        open_loop = np.empty(c.shape, dtype=complex)
        for j in range(size):
            others = c.copy()
            others[..., j] = 0.0
            closed = np.linalg.solve(eye + p * others[..., None, :], p)
            open_loop[..., j] = c[..., j] * closed[..., j, j]
        closed = np.linalg.solve(eye + p * c[..., None, :], p)
        reference = np.diagonal(closed, axis1=-2, axis2=-1) * cr
        return {"L": open_loop, "S": 1.0 / (1.0 + open_loop), "T": open_loop / (1.0 + open_loop),
                "R": reference}

    # --- stability -------------------------------------------------------------------------
    def radii(self) -> np.ndarray:
        """``(N,)`` spectral radius of each candidate's sampled closed loop (``inf`` where
        it is not finite)."""
        closed = self._closed(self.mixing)
        radius = np.full(closed.shape[0], np.inf)
        finite = np.all(np.isfinite(closed), axis=(1, 2))
        if finite.any():
            radius[finite] = np.abs(np.linalg.eigvals(closed[finite])).max(axis=1)
        return radius

    def open_loop_unstable(self) -> np.ndarray:
        """``(N, L)`` poles of each ``L_j`` outside the unit circle (by more than
        ``UNSTABLE_TOLERANCE``): the eigenvalues of the closed loop with loop j's output
        cut (its controller's own poles lie on or inside the circle)."""
        out = np.zeros(self.gains.shape[:2], dtype=int)
        for j in range(out.shape[1]):
            cut = self.mixing.copy()
            cut[:, :, j] = 0.0
            eig = np.abs(np.linalg.eigvals(self._closed(cut)))
            out[:, j] = (eig > 1.0 + UNSTABLE_TOLERANCE).sum(axis=1)
        return out

    def _closed(self, mixing: np.ndarray) -> np.ndarray:
        """``(N, n + 2L, n + 2L)`` each candidate's sampled closed-loop matrix, the loops'
        outputs reaching the plant through ``mixing`` ``(N, m, L)``.

        Per loop, states ``s`` (the sum of earlier errors) and ``f`` (the derivative's
        filter): ``s+ = s + e``, ``f+ = a f + e``, output ``ki dt s + kd g (a - 1) f + (kp
        + kd g) e`` with ``g = 1 / (tf + dt)``, ``a = tf g``: ``PIDLoop.transfer`` in state
        space, with ``e = -y``.
        """
        pl, dt = self.plant, self.plant.dt
        ad, bd, cy, dy = (m[self.plants] for m in (pl.Ad, pl.Bd, pl.C, pl.D))
        kp, ki, kd, tf = (self.gains[..., i] for i in range(4))
        g = 1.0 / (tf + dt)
        a = tf * g
        n_rows, size = kp.shape
        ac = np.zeros((n_rows, 2 * size, 2 * size))
        cc = np.zeros((n_rows, size, 2 * size))
        bc = np.zeros((2 * size, size))
        for j in range(size):
            ac[:, 2 * j, 2 * j] = 1.0
            ac[:, 2 * j + 1, 2 * j + 1] = a[:, j]
            bc[2 * j, j] = bc[2 * j + 1, j] = 1.0
            cc[:, j, 2 * j] = ki[:, j] * dt
            cc[:, j, 2 * j + 1] = kd[:, j] * g[:, j] * (a[:, j] - 1.0)
        dc = kp + kd * g
        dm = dy @ mixing
        # v = Cc xc - Dc (Cy x + D M v)  ->  v = H (Cc xc - Dc Cy x)
        h = np.linalg.inv(np.eye(size) + dc[:, :, None] * dm)
        v_x = -h @ (dc[:, :, None] * cy)
        v_c = h @ cc
        bm = bd @ mixing
        top = np.concatenate([ad + bm @ v_x, bm @ v_c], axis=2)
        y_x, y_c = cy + dm @ v_x, dm @ v_c
        bottom = np.concatenate([-bc @ y_x, ac - bc @ y_c], axis=2)
        return np.concatenate([top, bottom], axis=1)


def _root(function: Callable[[np.ndarray], np.ndarray], low: np.ndarray,
            high: np.ndarray) -> np.ndarray:
    """Roots of ``function`` (vectorised, ``(N,)``) bracketed in ``[low, high]``: regula
    falsi in log w with the Illinois rule (the end that stays has its value halved), which
    keeps the bracket and converges superlinearly."""
    a, b = np.log(low), np.log(high)
    fa, fb = function(low), function(high)
    c = a
    for _ in range(ROOT_STEPS):
        with np.errstate(all="ignore"):
            c = np.where(fb != fa, b - fb * (b - a) / (fb - fa), 0.5 * (a + b))
        c = np.where(np.isfinite(c) & (c >= np.minimum(a, b)) & (c <= np.maximum(a, b)), c,
                     0.5 * (a + b))
        fc = function(np.exp(c))
        same = np.sign(fc) == np.sign(fb)   # c replaces b; a stays, its value halved
        fa = np.where(same, 0.5 * fa, fb)
        a = np.where(same, a, b)
        b, fb = c, fc
    return np.exp(c)


def _golden(function: Callable[[np.ndarray], np.ndarray], low: np.ndarray,
            high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(w, value)`` of the largest value of ``function`` on ``[low, high]`` (``(N,)``
    each), by golden section in log w; the ends count too."""
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = np.log(low), np.log(high)
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = function(np.exp(c)), function(np.exp(d))
    for _ in range(GOLDEN):
        left = fc > fd   # the maximum lies in [a, d]: d becomes c; else in [c, b]
        a, b = np.where(left, a, c), np.where(left, d, b)
        probe = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
        value = function(np.exp(probe))
        c, d = np.where(left, probe, d), np.where(left, c, probe)
        fc, fd = np.where(left, value, fd), np.where(left, fc, value)
    w = np.exp(0.5 * (a + b))
    best, value = w, function(w)
    for end in (low, high):
        at = function(end)
        best, value = np.where(at > value, end, best), np.maximum(value, at)
    return best, value


def _select(rows: np.ndarray, score: np.ndarray, values: np.ndarray, n: int,
            missing: float) -> np.ndarray:
    """``(n,)`` per row the entry of ``values`` whose ``score`` is smallest among the entries
    of that row (``rows``), ``missing`` where a row has none."""
    out = np.full(n, missing)
    order = np.lexsort((score, rows))     # by row, then by score
    rows, values = rows[order], values[order]
    first = np.ones(rows.size, dtype=bool)
    first[1:] = rows[1:] != rows[:-1]
    out[rows[first]] = values[first]
    return out


#: The functions of the response whose roots and peaks are refined, by name.
_ROOTS: dict[str, Callable[[dict[str, np.ndarray], np.ndarray], np.ndarray]] = {
    "phase": lambda r, level: r["L"].imag,                 # L real: a phase crossover
    "gain": lambda r, level: np.abs(r["L"]) - 1.0,         # |L| = 1: a gain crossover
    "bandwidth": lambda r, level: np.abs(r["R"]) - level,  # |R| at the 3 dB level
}
_PEAKS: dict[str, Callable[[dict[str, np.ndarray]], np.ndarray]] = {
    "disk": lambda r: np.abs(r["S"] - 0.5),
    "sensitivity_peak": lambda r: np.abs(r["S"]),
    "complementary_peak": lambda r: np.abs(r["T"]),
}


@dataclass(frozen=True)
class _Points:
    """Points to refine: candidate ``rows``, loop ``loops``, what ``kinds`` (indices into a
    table of functions) and, for a root, the ``levels`` it is at; ``(P,)`` each."""

    rows: np.ndarray
    loops: np.ndarray
    kinds: np.ndarray
    levels: np.ndarray

    def at(self, responses: LoopResponses, w: np.ndarray) -> dict[str, np.ndarray]:
        """``(P,)`` each response of each point's loop at ``w`` ``(P,)``."""
        with np.errstate(all="ignore"):
            found = responses.take(self.rows).responses(w[:, None])
        index = np.arange(self.rows.size)
        return {name: value[index, 0, self.loops] for name, value in found.items()}

    def evaluate(self, responses: LoopResponses, w: np.ndarray,
                 table: list[Callable[..., np.ndarray]], *extra: np.ndarray) -> np.ndarray:
        """``(P,)`` each point's function of the responses at ``w``."""
        found = self.at(responses, w)
        out = np.empty(w.shape)
        for k, function in enumerate(table):
            mine = self.kinds == k
            if mine.any():
                out[mine] = function({n: v[mine] for n, v in found.items()},
                                     *(e[mine] for e in extra))
        return out


def loop_quantities(responses: LoopResponses, points: int = 1000) -> dict[str, np.ndarray]:
    """``QUANTITIES`` -> ``(N, L)`` values of every loop (NaN where the closed loop is
    unstable), in the units of ``QUANTITIES``; and ``phase_crossover``, the frequency of
    the gain margin's phase crossover, rad/s (NaN without one).

    ``points``: the grid's size (``frequency_grid``); crossings and peaks are refined
    off it (every loop's and every kind's together, in one batch per step), so the values
    do not depend on it unless two crossings share a cell.
    """
    grid = frequency_grid(responses.plant.dt, points)
    n, size = responses.gains.shape[:2]
    out = {name: np.full((n, size), np.nan) for name in (*QUANTITIES, "phase_crossover")}
    with np.errstate(all="ignore"):
        stable = responses.radii() <= 1.0 + UNSTABLE_TOLERANCE
    if not stable.any():
        return out
    rows_stable = np.flatnonzero(stable)
    sub = responses.take(rows_stable)
    m = rows_stable.size
    with np.errstate(all="ignore"):
        on_grid = sub.responses(np.broadcast_to(grid, (m, grid.size)), grid)
        dc = np.abs(sub.responses(np.full((m, 1), DC / responses.plant.dt))["R"][:, 0])
    level = dc * 10 ** (BANDWIDTH_DROP / 20)                         # (m, L)

    # crossings: sign changes between grid points, refined all at once
    loop = on_grid["L"]                                              # (m, F, L)
    tables = {"phase": (loop.imag, (loop.real[:, :-1] < 0) | (loop.real[:, 1:] < 0)),
              "gain": (np.abs(loop) - 1.0, np.ones(loop.real[:, 1:].shape, dtype=bool))}
    found = []
    for k, (kind, (values, keep)) in enumerate(tables.items()):
        change = (np.sign(values[:, :-1]) != np.sign(values[:, 1:])) & keep
        rows, cells, loops = np.nonzero(change)
        found.append((rows, cells, loops, np.full(rows.size, k), np.zeros(rows.size)))
    below = np.abs(on_grid["R"]) < level[:, None, :]                 # (m, F, L)
    first = np.argmax(below, axis=1)                                 # (m, L)
    dropped = below.any(axis=1)
    rows, loops = np.nonzero(dropped & (first > 0))
    found.append((rows, first[rows, loops] - 1, loops, np.full(rows.size, 2),
                  level[rows, loops]))
    rows, cells, loops, kinds, levels = (np.concatenate(parts) for parts in zip(*found))
    crossings = _Points(rows, loops, kinds, levels)
    roots = list(_ROOTS.values())
    w = _root(lambda w: crossings.evaluate(sub, w, roots, levels), grid[cells],
                grid[cells + 1])
    value = crossings.at(sub, w)["L"]
    phase = (kinds == 0) & (value.real <= 0)
    with np.errstate(divide="ignore"):
        gm = np.abs(20.0 * np.log10(np.abs(value)))
    pm = np.remainder(np.angle(value, deg=True), 360.0) - 180.0
    gain = kinds == 1
    for j in range(size):
        mine = loops == j
        out["gain_margin"][rows_stable, j] = _select(rows[mine & phase], gm[mine & phase],
                                                     gm[mine & phase], m, np.inf)
        out["phase_margin"][rows_stable, j] = _select(rows[mine & gain], np.abs(pm[mine & gain]),
                                                      pm[mine & gain], m, np.inf)
        out["crossover"][rows_stable, j] = _select(rows[mine & gain], np.abs(pm[mine & gain]),
                                                   w[mine & gain], m, np.nan)
        out["phase_crossover"][rows_stable, j] = _select(
            rows[mine & phase], gm[mine & phase], w[mine & phase], m, np.nan)
    bandwidth = np.full((m, size), np.inf)
    bandwidth[dropped & (first == 0)] = grid[0]
    bandwidth[rows[kinds == 2], loops[kinds == 2]] = w[kinds == 2]
    bandwidth[~(dc >= DC_FLOOR)] = np.nan
    out["bandwidth"][rows_stable] = bandwidth

    # peaks: golden section about each grid maximum, all at once
    peaks = list(_PEAKS.values())
    rows, loops = (a.ravel() for a in np.meshgrid(np.arange(m), np.arange(size),
                                                  indexing="ij"))
    parts = []
    for k, function in enumerate(peaks):
        i = np.argmax(function(on_grid), axis=1)[rows, loops]
        parts.append((rows, loops, np.full(rows.size, k), i))
    rows, loops, kinds, i = (np.concatenate(p) for p in zip(*parts))
    points = _Points(rows, loops, kinds, np.zeros(rows.size))
    _, value = _golden(lambda w: points.evaluate(sub, w, peaks),
                       grid[np.maximum(i - 1, 0)], grid[np.minimum(i + 1, grid.size - 1)])
    for k, name in enumerate(_PEAKS):
        mine = kinds == k
        target = np.zeros((m, size))
        target[rows[mine], loops[mine]] = value[mine]
        if name == "disk":
            out["disk_margin"][rows_stable] = 1.0 / target
        else:
            out[name][rows_stable] = target
    return out


def peak_frequencies(responses: LoopResponses, points: int = 5000) -> np.ndarray:
    """``(N, L, 3)`` where each loop's ``|S_j|``, ``|T_j|`` and ``|S_j - 1/2|`` (the disk
    margin's) peak on a grid of ``points`` (``frequency_grid``), rad/s: the frequencies a
    smooth form on a coarser grid should hold its bounds at too."""
    grid = frequency_grid(responses.plant.dt, points)
    n = responses.gains.shape[0]
    with np.errstate(all="ignore"):
        on_grid = responses.responses(np.broadcast_to(grid, (n, grid.size)), grid)
        curves = np.stack([np.abs(on_grid["S"]), np.abs(on_grid["T"]),
                           np.abs(on_grid["S"] - 0.5)], axis=-1)     # (N, F, L, 3)
    return grid[np.argmax(np.nan_to_num(curves, nan=-np.inf), axis=1)]
