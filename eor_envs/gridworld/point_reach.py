"""Exact reachability from a finite set of start states (`ArrayStarts`, e.g. a dataset's states).

With per-axis steps |a_i| <= max_step, the states reachable at step t from a point p are the box
||s - p||_inf <= t * max_step, so from a set P they are the union of those boxes, nested in t, and a state is
edge-of-reach for k-step rollouts iff its Chebyshev distance to P lies in ((k-1) max_step, k max_step]
(Definition 1, with step 0 excluded as for the start box: see `core.edge_of_reach`).

Deciding "some p with ||s - p||_inf <= r" for 50,000 states against tens of thousands of points by brute force
is ~1e9 comparisons a step; `PointReach` answers it in O((n + |P|) log |P|). Points are cut into vertical strips
of width r and sorted by y within each. A state's x-window [x - r, x + r] meets only its own strip and the two
beside it:
- its own strip: every point there is within r in x, so any point in the y-window [y - r, y + r] will do;
- the strip to its left: some point in the y-window must have x' >= x - r, i.e. the window's largest x';
- the strip to its right: the window's smallest x' must be <= x + r.
The windows are found by binary search and their largest / smallest x' by sparse tables (O(1) per query,
O(|P| log |P|) memory). Every decision is the float64 test |s - p| <= r per axis, as brute force computes it:
searching ys for y -+ r rounds differently (by an ulp, e.g. for a state k unit steps from a non-dyadic start), so
each window end found by searchsorted is then moved by the test itself, a run of equal y' at a time (|y - y'| is
monotone in y' on each side of y, in floats too); and a state's own strip is checked on both sides, since a
point's floor(x / r) may round it into the strip from just beyond r. Tests check lattices (ties at exactly r) and
states k unit steps from their starts against brute force.
"""

from __future__ import annotations

import numpy as np


class _SparseTable:
    """Range max (or min) over [a, b) of a fixed array in O(1): level l holds the reduction of each 2^l run."""

    def __init__(self, values: np.ndarray, op):
        self.op, self.levels = op, [values]
        width = 1
        while 2 * width <= len(values):
            prev = self.levels[-1]
            self.levels.append(op(prev[:-width], prev[width:]))
            width *= 2

    def query(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Reduction over [a, b) per pair; needs b > a."""
        level = np.floor(np.log2(b - a)).astype(np.int64)
        out = np.empty(len(a))
        for lv in np.unique(level):
            m = level == lv
            table = self.levels[lv]
            out[m] = self.op(table[a[m]], table[b[m] - (1 << lv)])
        return out


class _Strips:
    """The points cut into strips of width r (by floor(x / r)), sorted by (strip, y)."""

    def __init__(self, points: np.ndarray, r: float):
        self.r = r
        strip = np.floor(points[:, 0] / r).astype(np.int64)
        order = np.lexsort((points[:, 1], strip))
        self.strip, self.y, self.x = strip[order], points[order, 1], points[order, 0]
        self.ids, self.starts = np.unique(self.strip, return_index=True)
        self.ends = np.append(self.starts[1:], len(self.strip))
        self.xmax, self.xmin = _SparseTable(self.x, np.maximum), _SparseTable(self.x, np.minimum)

    def within(self, states: np.ndarray) -> np.ndarray:
        """[n] bool: some point p with ||s - p||_inf <= r."""
        r, out = self.r, np.zeros(len(states), dtype=bool)
        sx, sy = states[:, 0], states[:, 1]
        home = np.floor(sx / r).astype(np.int64)
        order = np.argsort(home, kind="stable")  # the states of strips j-1..j+1 are one slice of this order
        home_sorted = home[order]
        for j, lo, hi in zip(self.ids, self.starts, self.ends, strict=True):
            first, last = np.searchsorted(home_sorted, j - 1, "left"), np.searchsorted(home_sorted, j + 1, "right")
            q = order[first:last]
            q = q[~out[q]]  # already known to be within r
            if not len(q):
                continue
            a, b = self._y_window(lo, hi, sy[q])
            hit = b > a  # some point of strip j lies in the y-window
            side = home[q] - j  # +1: strip j is on the state's left; -1: on its right; 0: its own
            left, right, own = hit & (side == 1), hit & (side == -1), hit & (side == 0)
            found = np.zeros(len(q), dtype=bool)
            found[left] = sx[q[left]] - self.xmax.query(a[left], b[left]) <= r
            found[right] = self.xmin.query(a[right], b[right]) - sx[q[right]] <= r
            # own strip: its points lie within r in x but for floor's rounding at the strip's edges
            lowest, highest = self.xmin.query(a[own], b[own]), self.xmax.query(a[own], b[own])
            x = sx[q[own]]
            found[own] = (np.abs(x - lowest) <= r) | (np.abs(x - highest) <= r)
            for i in np.flatnonzero(own)[~found[own]]:  # both extremes beyond r (rare): the window's points
                found[i] = (np.abs(sx[q[i]] - self.x[a[i]:b[i]]) <= r).any()
            out[q[found]] = True
        return out

    def _y_window(self, lo: int, hi: int, sy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[a, b): strip lo:hi's points with |sy - y'| <= r in float64, per state. searchsorted on sy -+ r puts
        each end within an ulp's worth of points of the right place; the test itself then moves it (over a run
        of equal y' at a time, so duplicates cost one step), which only the few states at a tie need."""
        ys, r = self.y[lo:hi], self.r

        def inside(i, rows):
            return np.abs(sy[rows] - ys[i]) <= r

        ends = []
        for edge, side, at_inside in ((sy - r, "left", True), (sy + r, "right", False)):
            at = np.searchsorted(ys, edge, side=side)  # lower end: the first inside; upper end: the first outside
            for back in (True, False):
                rows = np.arange(len(sy))
                while len(rows):
                    i = at[rows] - 1 if back else at[rows]
                    ok = (i >= 0) & (i < len(ys))
                    rows, i = rows[ok], i[ok]
                    # the point before the end is on the end's side, or the point at it is not: move past its run
                    wrong = inside(i, rows) == at_inside if back else inside(i, rows) != at_inside
                    rows, i = rows[wrong], i[wrong]
                    at[rows] = np.searchsorted(ys, ys[i], side="left" if back else "right")
            ends.append(lo + at)
        return ends[0], ends[1]


class PointReach:
    """Which states are reachable from a finite set of start points, and which are edge-of-reach."""

    def __init__(self, points, max_step: float = 1.0):
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or not len(points) or not np.isfinite(points).all():
            raise ValueError(f"start points must be a non-empty finite [n, 2] array, got shape {points.shape}")
        self.points = np.unique(points + 0.0, axis=0)  # (+ 0.0 turns -0.0 into 0.0, so they count once)
        self.max_step = float(max_step)
        self._strips: dict[float, _Strips] = {}

    def within(self, states: np.ndarray, r: float) -> np.ndarray:
        """[n] bool: some start point p with ||s - p||_inf <= r (r = 0: s is a start point)."""
        states = np.asarray(states, dtype=np.float64)
        if r == 0:
            return _rows_in(states + 0.0, self.points)
        if r not in self._strips:
            self._strips[r] = _Strips(self.points, r)
        return self._strips[r].within(states)

    def reachable_at(self, states: np.ndarray, t: int) -> np.ndarray:
        """[n] bool: reachable at step t (t >= 0) from some start point."""
        if t < 0:
            raise ValueError(f"step t must be >= 0, got {t}")
        return self.within(states, t * self.max_step)

    def edge_of_reach(self, states: np.ndarray, k: int) -> np.ndarray:
        """[n] bool: reachable at step k and at no step 0..k-1 (see `core.edge_of_reach`)."""
        if k < 1:
            raise ValueError(f"rollout length k must be >= 1, got {k}")
        return self.reachable_at(states, k) & ~self.reachable_at(states, k - 1)


def _rows_in(states: np.ndarray, points: np.ndarray) -> np.ndarray:
    """[n] bool: the row equals one of `points`' rows (compared exactly, as complex numbers x + iy)."""

    def keys(a):
        c = np.empty(len(a), dtype=np.complex128)
        c.real, c.imag = a[:, 0], a[:, 1]
        return c

    return np.isin(keys(states), keys(points))
