"""Fuzzy inference, batched over rows: Mamdani and zero-order Sugeno with two inputs.

Universes are normalised to ``[-1, 1]``; an input outside is clipped to it.

Membership functions
    Each set is a triangle ``(a, b, c)``, a trapezoid ``(a, b, c, d)`` or a Gaussian
    ``(mean, sigma)``. A set may be *open* to the left (membership 1 for every
    x at or below its peak) or to the right (a shoulder at the universe end).
Partitions
    ``n`` ordered sets from ordered centres ``c_0 < ... < c_{n-1}``: triangle i has
    its feet at the neighbouring centres; trapezoid i has the same feet and a flat
    top spanning ``plateau`` of the gap on each side; Gaussian i has mean ``c_i``
    and sigma ``width`` times the mean gap to its neighbours. The first set is open
    to the left and the last to the right. An explicit partition instead fixes
    every set's parameters and shoulder flags (as read from a MATLAB .fis file);
    the centroid of an explicit triangle output is exact when its sets are shaped
    like a derived partition, else computed on the grid.
Rules
    A table ``rules[i, j]``: the output set fired when input 1 is in set i and
    input 2 in set j, or -1 for no rule. Firing strength: ``min`` or ``product`` of
    the two memberships. With triangle partitions an input belongs to at most two
    neighbouring sets, so only those four rules are evaluated.
Mamdani
    Each output set is cut (``min`` implication) or scaled (``product``) by the
    largest strength among the rules that fire it and the sets are aggregated by
    ``max``. Centroid: over a triangle output partition, the exact centroid of the
    aggregate, in closed form (which scikit-fuzzy approaches as its grid is
    refined); otherwise the centroid of the piecewise-linear interpolant of the
    aggregate through ``resolution`` grid points over ``[-1, 1]``. Bisector: the
    first grid point where the running sum of the aggregate reaches half its total.
    Mean of maximum: the mean of the grid points within 1e-12 of the maximum. No
    rule fires: output 0.
Sugeno (zero order)
    ``sum_rules w * z[rules] / sum_rules w`` with output singletons ``z``;
    no rule fires: output 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SHAPES", "Partition", "RuleGroups", "FuzzySystem", "membership", "partition_parameters",
           "generated_rules"]

SHAPES = ("triangle", "trapezoid", "gaussian")
_TINY = 1e-12


def membership(shape: str, x: np.ndarray, params: tuple[np.ndarray, ...],
               open_left: np.ndarray, open_right: np.ndarray) -> np.ndarray:
    """Membership of ``x`` (R,) in n sets, ``(R, n)``.

    Parameters
    ----------
    shape
        ``triangle`` (a, b, c), ``trapezoid`` (a, b, c, d) or ``gaussian`` (mean, sigma).
    params
        The shape's parameters, each ``(n,)`` or ``(R, n)``, on the universe's scale.
    open_left, open_right
        ``(n,)`` booleans: the set is a shoulder on that side.
    """
    x = np.asarray(x, dtype=float)[:, None]
    if shape == "gaussian":
        mean, sigma = params
        mu = np.exp(-0.5 * ((x - mean) / np.maximum(sigma, _TINY)) ** 2)
        mu = np.where(open_left & (x <= mean), 1.0, mu)
        return np.where(open_right & (x >= mean), 1.0, mu)
    if shape == "triangle":
        a, b, c = params
        top_left, top_right = b, b
    else:
        a, top_left, top_right, c = params
    rise = np.where(open_left, 1.0, (x - a) / np.maximum(top_left - a, _TINY))
    fall = np.where(open_right, 1.0, (c - x) / np.maximum(c - top_right, _TINY))
    return np.clip(np.minimum(rise, fall), 0.0, 1.0)


def partition_parameters(shape: str, centres: np.ndarray, spread: np.ndarray | float
                         ) -> tuple[np.ndarray, ...]:
    """Shape parameters of an ordered partition from its centres ``(..., n)``.

    ``spread`` is the trapezoid's plateau fraction or the Gaussian's width factor
    (ignored for triangles). Returns arrays shaped like ``centres``.
    """
    gaps = np.diff(centres, axis=-1)
    left_gap = np.concatenate([gaps[..., :1], gaps], axis=-1)
    right_gap = np.concatenate([gaps, gaps[..., -1:]], axis=-1)
    a, c = centres - left_gap, centres + right_gap
    if shape == "triangle":
        return a, centres, c
    spread = np.asarray(spread, dtype=float)[..., None] if np.ndim(spread) else spread
    if shape == "trapezoid":
        return a, centres - spread * left_gap, centres + spread * right_gap, c
    return centres, spread * 0.5 * (left_gap + right_gap)


def generated_rules(n_first: int, n_second: int, n_out: int) -> np.ndarray:
    """The default table: output index ``clip(i + j - centre)``, the diagonal pattern.

    With ``i`` centred on input 1's middle set and ``j`` on input 2's, the output is
    the middle output set offset by ``(i - i0) + (j - j0)``, clipped to the sets.
    """
    i = np.arange(n_first)[:, None] - (n_first - 1) // 2
    j = np.arange(n_second)[None, :] - (n_second - 1) // 2
    return np.clip(i + j + (n_out - 1) // 2, 0, n_out - 1)


@dataclass(frozen=True, eq=False)
class RuleGroups:
    """A rule table grouped by consequent, for the max over the rules of each output set.

    Each row's cells are sorted by consequent, cells with no rule last, so one
    ``np.maximum.reduceat`` over the sorted strengths gives every output set's
    strength (strengths are >= 0 and a cell with no rule has strength 0, so a group
    that runs on over them is unchanged).

    Attributes
    ----------
    fired
        ``(R|1, n1 n2)`` True where a cell holds a rule.
    consequent
        ``(R|1, n1 n2)`` output set index per cell (0 where no rule).
    order
        ``(R|1, n1 n2)`` the cells sorted by consequent.
    starts
        Flat start indices of the non-empty groups (row-major over rows and sets).
    nonempty
        ``(R|1, n_out)`` True where some rule fires that output set.
    """

    fired: np.ndarray
    consequent: np.ndarray
    order: np.ndarray
    starts: np.ndarray
    nonempty: np.ndarray

    @classmethod
    def of(cls, table: np.ndarray, n_out: int) -> "RuleGroups":
        """Group a table ``(n1, n2)`` or ``(R, n1, n2)`` of consequents (-1: no rule)."""
        table = np.asarray(table)
        flat = table.reshape(-1 if table.ndim == 2 else table.shape[0], table.shape[-2] *
                             table.shape[-1]) if table.ndim == 3 else table.reshape(1, -1)
        key = np.where(flat >= 0, flat, n_out)
        order = np.argsort(key, axis=1, kind="stable")
        ranked = np.take_along_axis(key, order, axis=1)
        sets = np.arange(n_out)
        first = np.stack([np.searchsorted(row, sets) for row in ranked])
        count = np.stack([np.searchsorted(row, sets, side="right") for row in ranked]) - first
        nonempty = count > 0
        offsets = (np.arange(flat.shape[0]) * flat.shape[1])[:, None]
        return cls(flat >= 0, np.maximum(flat, 0), order, (first + offsets)[nonempty],
                   nonempty)

    def strength(self, w: np.ndarray) -> np.ndarray:
        """``(R, n_out)``: each output set's largest firing strength among ``w`` ``(R, n1 n2)``."""
        rows = w.shape[0]
        order = np.broadcast_to(self.order, w.shape)
        ranked = np.take_along_axis(w, order, axis=1)
        out = np.zeros((rows, self.nonempty.shape[1]))
        if self.order.shape[0] == 1:
            starts = self.starts  # one table for every row: group along the cells
            out[:, self.nonempty[0]] = np.maximum.reduceat(ranked, starts, axis=1)
        else:
            out[self.nonempty] = np.maximum.reduceat(ranked.ravel(), self.starts)
        return out


@dataclass(frozen=True)
class Partition:
    """The sets of one variable: shape, labels, and which sets are shoulders.

    By default the sets' shape parameters derive from centres and a spread given
    at evaluation (see ``partition_parameters``) and only the end sets are
    shoulders. An *explicit* partition (``Partition.explicit``) instead carries
    fixed parameters and shoulder flags per set and ignores the centres and
    spread it is given.

    Parameters
    ----------
    shape
        ``triangle``, ``trapezoid`` or ``gaussian``.
    labels
        Set names, in set order.
    params
        Explicit partitions: the shape's parameters, one tuple per parameter
        (``(a, b, c)``, ``(a, b, c, d)`` or ``(mean, sigma)``), each with one value
        per set, on the universe's scale; None otherwise.
    left, right
        Explicit partitions: per set, whether it is a shoulder on that side.
    """

    shape: str
    labels: tuple[str, ...]
    params: tuple[tuple[float, ...], ...] | None = None
    left: tuple[bool, ...] | None = None
    right: tuple[bool, ...] | None = None

    @classmethod
    def explicit(cls, shape: str, labels: tuple[str, ...],
                 params: tuple[tuple[float, ...], ...] | list,
                 left: tuple[bool, ...] | list, right: tuple[bool, ...] | list) -> Partition:
        """A partition with fixed shape parameters ``params[k][i]`` (parameter k, set i).

        Raises ValueError when the shape is unknown or the sizes do not match.
        """
        if shape not in SHAPES:
            raise ValueError(f"unknown shape {shape!r}; expected one of {', '.join(SHAPES)}")
        labels = tuple(labels)
        count = {"triangle": 3, "trapezoid": 4, "gaussian": 2}[shape]
        params = tuple(tuple(float(v) for v in row) for row in params)
        left, right = tuple(bool(v) for v in left), tuple(bool(v) for v in right)
        if len(params) != count or any(len(row) != len(labels) for row in params) \
                or len(left) != len(labels) or len(right) != len(labels):
            raise ValueError(f"a {shape} partition of {len(labels)} sets needs {count} "
                             f"parameter rows and shoulder flags of {len(labels)} values each")
        return cls(shape, labels, params, left, right)

    @property
    def is_explicit(self) -> bool:
        return self.params is not None

    @property
    def size(self) -> int:
        return len(self.labels)

    @property
    def open_left(self) -> np.ndarray:
        if self.left is not None:
            return np.array(self.left, dtype=bool)
        return np.arange(self.size) == 0

    @property
    def open_right(self) -> np.ndarray:
        if self.right is not None:
            return np.array(self.right, dtype=bool)
        return np.arange(self.size) == self.size - 1

    def parameters(self, centres: np.ndarray, spread: np.ndarray | float
                   ) -> tuple[np.ndarray, ...]:
        """Shape parameters: the explicit ones ``(n,)`` each, else derived from centres."""
        if self.params is not None:
            return tuple(np.array(row) for row in self.params)
        return partition_parameters(self.shape, centres, spread)

    def triangle_centres(self) -> np.ndarray | None:
        """Peaks ``(n,)`` of an explicit triangle partition shaped like a derived one.

        That is: increasing peaks, each foot at the neighbouring peak, the first
        set open to the left and the last to the right only, and the end peaks
        within ``[-1, 1]``. None when the partition is not explicit or not so shaped.
        """
        if self.params is None or self.shape != "triangle" or self.size < 2:
            return None
        a, b, c = (np.array(row) for row in self.params)
        ends = np.arange(self.size)
        if not (np.array_equal(self.open_left, ends == 0)
                and np.array_equal(self.open_right, ends == self.size - 1)
                and np.all(np.diff(b) > 0) and b[0] >= -1.0 and b[-1] <= 1.0
                and np.allclose(a[1:], b[:-1], rtol=0, atol=1e-12)
                and np.allclose(c[:-1], b[1:], rtol=0, atol=1e-12)):
            return None
        return b

    def triangle_peaks(self, centres: np.ndarray | None) -> np.ndarray | None:
        """Peaks ``(R|1, n)`` when this is a triangle partition (derived, or explicit
        and shaped like one), else None."""
        if self.shape != "triangle":
            return None
        peaks = self.triangle_centres() if self.is_explicit else centres
        return None if peaks is None else np.atleast_2d(peaks)

    def memberships(self, x: np.ndarray, centres: np.ndarray,
                    spread: np.ndarray | float) -> np.ndarray:
        """``(R, n)`` memberships of ``x`` (R,) for centres ``(n,)`` or ``(R, n)``.

        An explicit partition ignores ``centres`` and ``spread``.
        """
        params = self.parameters(centres, spread)
        return membership(self.shape, x, params, self.open_left, self.open_right)


@dataclass(frozen=True)
class FuzzySystem:
    """A two-input, one-output fuzzy system on normalised universes.

    Parameters
    ----------
    kind
        ``mamdani`` or ``sugeno``.
    first, second
        Partitions of input 1 (the error) and input 2 (its rate).
    output
        Partition of the output (Mamdani); for Sugeno only its labels matter.
    and_method
        ``min`` or ``product``.
    implication
        ``min`` or ``product`` (Mamdani).
    defuzzification
        ``centroid``, ``bisector`` or ``mom`` (Mamdani).
    resolution
        Output grid points (Mamdani).
    """

    kind: str
    first: Partition
    second: Partition
    output: Partition
    and_method: str = "min"
    implication: str = "min"
    defuzzification: str = "centroid"
    resolution: int = 201

    @property
    def grid(self) -> np.ndarray:
        return np.linspace(-1.0, 1.0, self.resolution)

    def firing(self, mu_first: np.ndarray, mu_second: np.ndarray) -> np.ndarray:
        """Rule strengths ``(R, n1, n2)`` from memberships ``(R, n1)``, ``(R, n2)``."""
        if self.and_method == "product":
            return mu_first[:, :, None] * mu_second[:, None, :]
        return np.minimum(mu_first[:, :, None], mu_second[:, None, :])

    def infer(self, x_first: np.ndarray, x_second: np.ndarray, rules: np.ndarray,
              centres: tuple[np.ndarray, np.ndarray, np.ndarray],
              spreads: tuple, singletons: np.ndarray | None = None) -> np.ndarray:
        """Crisp output in ``[-1, 1]`` for each row, ``(R,)``.

        Parameters
        ----------
        x_first, x_second
            Normalised inputs ``(R,)`` (clipped to ``[-1, 1]`` here).
        rules
            Consequent indices ``(n1, n2)`` or ``(R, n1, n2)``, -1 for no rule, or
            the same grouped once by ``RuleGroups.of`` (faster when reused).
        centres
            Centres of input 1, input 2 and output sets, each ``(n,)`` or ``(R, n)``
            (ignored, and may be None, for an explicit partition).
        spreads
            Plateau fraction or width factor of each of the three partitions.
        singletons
            Sugeno output values ``(n_out,)`` or ``(R, n_out)``.
        """
        x1 = np.clip(x_first, -1.0, 1.0)
        x2 = np.clip(x_second, -1.0, 1.0)
        if not isinstance(rules, RuleGroups):
            rules = RuleGroups.of(rules, self.output.size)
        peaks = (self.first.triangle_peaks(centres[0]), self.second.triangle_peaks(centres[1]))
        if peaks[0] is not None and peaks[1] is not None:
            w, consequent = self._four_rules(x1, x2, rules, *peaks)
        else:
            w = self.firing(self.first.memberships(x1, centres[0], spreads[0]),
                            self.second.memberships(x2, centres[1], spreads[1]))
            w = np.where(rules.fired, w.reshape(w.shape[0], -1), 0.0)
            consequent = np.broadcast_to(rules.consequent, w.shape)
        rows = w.shape[0]
        if self.kind == "sugeno":
            z = np.broadcast_to(singletons, (rows, self.output.size))
            values = np.take_along_axis(z, consequent, axis=1)
            total = w.sum(axis=1)
            return np.where(total > 0, (w * values).sum(axis=1) / np.maximum(total, _TINY), 0.0)
        if w.shape[1] == 4:  # max per output set over the four cells, column by column
            strength = np.zeros((rows, self.output.size))
            index = np.arange(rows)
            for c in range(4):
                cell = consequent[:, c]
                strength[index, cell] = np.maximum(strength[index, cell], w[:, c])
        else:
            strength = rules.strength(w)  # (R, n_out)
        if self.output.shape == "triangle" and self.defuzzification == "centroid":
            peaks = (self.output.triangle_centres() if self.output.is_explicit
                     else centres[2])
            if peaks is not None:
                return _triangle_centroid(strength, np.atleast_2d(peaks), self.implication)
        grid = self.grid
        mu_out = self._output_grid(centres[2], spreads[2], grid)  # (R|1, n_out, G)
        if self.implication == "product":
            cut = strength[:, :, None] * mu_out
        else:
            cut = np.minimum(strength[:, :, None], mu_out)
        aggregate = cut.max(axis=1)  # (R, G)
        return self._defuzzify(aggregate, grid)

    def _four_rules(self, x1: np.ndarray, x2: np.ndarray, rules: RuleGroups,
                    peaks1: np.ndarray, peaks2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Strengths and consequents ``(R, 4)`` of the only rules that can fire.

        In a triangle partition an input lies between two neighbouring peaks and
        belongs to those two sets only (memberships ``1 - t`` and ``t``), so at most
        the four rules of those sets fire: 4 cells instead of ``n1 n2``. Cells with
        no rule get strength 0.
        """
        k1, t1 = _between(x1, peaks1)
        k2, t2 = _between(x2, peaks2)
        n2 = peaks2.shape[-1]
        cells = np.stack([k1 * n2 + k2, k1 * n2 + k2 + 1,
                          (k1 + 1) * n2 + k2, (k1 + 1) * n2 + k2 + 1], axis=1)
        mu1 = np.stack([1 - t1, 1 - t1, t1, t1], axis=1)
        mu2 = np.stack([1 - t2, t2, 1 - t2, t2], axis=1)
        w = mu1 * mu2 if self.and_method == "product" else np.minimum(mu1, mu2)
        fired, consequent = _gather(rules.fired, cells), _gather(rules.consequent, cells)
        return np.where(fired, w, 0.0), consequent

    def _output_grid(self, centres: np.ndarray, spread: np.ndarray | float,
                     grid: np.ndarray) -> np.ndarray:
        params = tuple(np.atleast_2d(p) for p in
                       self.output.parameters(np.atleast_2d(centres), spread))
        rows = params[0].shape[0]
        flat = [np.repeat(p, grid.size, axis=0) for p in params]
        mu = membership(self.output.shape, np.tile(grid, rows), tuple(flat),
                        self.output.open_left, self.output.open_right)
        return mu.reshape(rows, grid.size, -1).transpose(0, 2, 1)

    def _defuzzify(self, aggregate: np.ndarray, grid: np.ndarray) -> np.ndarray:
        total = aggregate.sum(axis=1)
        fired = total > 0
        if self.defuzzification == "centroid":
            y1, y2 = aggregate[:, :-1], aggregate[:, 1:]
            h = np.diff(grid)
            moment = (h / 6 * (grid[:-1] * (2 * y1 + y2) + grid[1:] * (y1 + 2 * y2))).sum(axis=1)
            area = (h / 2 * (y1 + y2)).sum(axis=1)
            value = moment / np.maximum(area, _TINY)
        elif self.defuzzification == "bisector":
            cumulative = np.cumsum(aggregate, axis=1)
            index = np.argmax(cumulative >= 0.5 * total[:, None], axis=1)
            value = grid[index]
        else:
            top = aggregate >= aggregate.max(axis=1, keepdims=True) - 1e-12
            value = (top * grid).sum(axis=1) / np.maximum(top.sum(axis=1), 1)
        return np.where(fired, value, 0.0)


def _between(x: np.ndarray, peaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index ``k`` of the left of the two peaks around ``x`` ``(R,)``, and the position
    ``t`` in ``[0, 1]`` between peaks k and k+1 (clipped beyond the end peaks)."""
    n = peaks.shape[-1]
    k = np.clip((peaks <= x[:, None]).sum(axis=1) - 1, 0, n - 2)[:, None]
    left, right = _gather(peaks, k)[:, 0], _gather(peaks, k + 1)[:, 0]
    return k[:, 0], np.clip((x - left) / (right - left), 0.0, 1.0)


def _gather(table: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``table[r, index[r, c]]`` for a table of one row shared by all, or one per row."""
    if table.shape[0] == 1:
        return table[0][index]
    return np.take_along_axis(table, index, axis=1)


def _triangle_centroid(strength: np.ndarray, centres: np.ndarray, implication: str
                       ) -> np.ndarray:
    """Exact centroid of the max-aggregate of cut (or scaled) triangle partition sets.

    Only neighbouring sets overlap, so on the gap between centres ``c_k`` and
    ``c_{k+1}`` (position ``t`` in ``[0, 1]``) the aggregate is ``max(f, g)`` with
    ``f = cut(a, 1 - t)``, ``g = cut(b, t)`` and ``a``, ``b`` the two sets'
    strengths; since ``max(f, g) = f + g - min(f, g)``, its area and moment are
    sums of closed-form integrals. Left of ``c_0`` and right of ``c_{n-1}`` the
    shoulders hold their strength up to the universe ends.
    """
    a, b = strength[:, :-1], strength[:, 1:]
    if implication == "product":
        cross = a / np.maximum(a + b, _TINY)  # where a (1 - t) = b t
        c2 = cross * cross
        c3 = c2 * cross
        area_t = 0.5 * (a + b) - 0.5 * (b * c2 + a * (1 - cross) * (1 - cross))
        moment_t = a / 6 + b / 3 - (b * c3 / 3 + a * (1 / 6 - c2 / 2 + c3 / 3))
    else:
        m = np.minimum(np.minimum(a, b), 0.5)  # min(f, g) = min(m, t, 1 - t)
        q = m - m * m  # its area (and twice its moment: it is symmetric about 1/2)
        s = 1 - a
        s3, b3 = s * s * s, b * b * b
        area_t = a + b - 0.5 * (a * a + b * b) - q
        moment_t = (1 - s3 - b3) / 6 + 0.5 * (b - q)
    gap = np.diff(centres, axis=-1)
    area = (gap * area_t).sum(axis=1)
    moment = (gap * (centres[:, :-1] * area_t + gap * moment_t)).sum(axis=1)
    first, last = centres[:, 0], centres[:, -1]
    left, right = strength[:, 0] * (first + 1.0), strength[:, -1] * (1.0 - last)
    area = area + left + right
    moment = moment + left * 0.5 * (first - 1.0) + right * 0.5 * (last + 1.0)
    return np.where(area > _TINY, moment / np.maximum(area, _TINY), 0.0)
