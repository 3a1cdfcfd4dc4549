"""Nearest generator of each point, in NumPy on a uniform grid: the same cells as SciPy's cKDTree, without
importing scipy.spatial (a third of a second, more than a 9 000-keyframe lookup takes).

The generators are binned into cubes of side w. A point's nearest generator is searched in the 3^d cubes
around the point's own; it is certain when its squared distance is below w² (any generator nearer than w
lies in those cubes), otherwise the point is compared with every generator. Squared distances are summed
coordinate by coordinate, in cKDTree's order, so they are the same numbers. Where the nearest is not
unique (two generators within a relative 1e-12 of the same distance) the points go to cKDTree itself, so
ties come out as cKDTree breaks them; so do queries of LARGE points or more, where cKDTree's threads win
and its import is paid back, and systems of more than MAX_GRID_DIMENSION coordinates.
"""

from __future__ import annotations

import itertools

import numpy as np

CHUNK = 8192  # points looked up at a time
PAIRS = 1 << 20  # point-cube or point-generator pairs at a time (bounds the arrays to tens of MB)
LARGE = 100_000  # points in one query from which cKDTree does it (threads)
MAX_GRID_DIMENSION = 4  # 3^d neighbouring cubes; above this cKDTree
PER_CUBE = 2.0  # generators per occupied cube the cube side aims at
TIE = 1e-12  # relative gap under which two squared distances count as a tie
SURE = 1.0 - 1e-9  # the grid's guarantee radius, w·SURE: a margin for the rounding of the binning


class NearestGenerator:
    """The nearest of N generators (shape (N, d)) to any point; exact, ties as cKDTree breaks them."""

    def __init__(self, generators: np.ndarray) -> None:
        self.generators = np.ascontiguousarray(generators, dtype=float)
        n, d = self.generators.shape
        self._tree = None
        self._grid = d <= MAX_GRID_DIMENSION and n > 1
        if not self._grid:
            return
        self._columns = self.generators.T.copy()  # (d, N): contiguous gathers per coordinate
        self._lo = self.generators.min(axis=0)
        self._w = _cube_side(self.generators - self._lo)
        coords = np.floor((self.generators - self._lo) / self._w).astype(np.int64) + 1
        self._shape = coords.max(axis=0) + 2  # one empty cube on each side
        ids = np.ravel_multi_index(coords.T, self._shape)
        self._order = np.argsort(ids, kind="stable")
        self._ids, self._starts, self._counts = _runs(ids[self._order])
        self._offsets: dict[int, np.ndarray] = {}

    def query(self, points: np.ndarray) -> np.ndarray:
        """Index of the nearest generator of each point: shape points.shape[:-1], int64."""
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, self.generators.shape[1])
        if not np.isfinite(flat).all():
            raise ValueError("points must be finite")
        if not self._grid or len(flat) >= LARGE:
            return self._kdtree_query(flat).reshape(points.shape[:-1])
        out = np.empty(len(flat), dtype=np.int64)
        for start in range(0, len(flat), CHUNK):
            _, index, ties = self._search(flat[start:start + CHUNK])
            if ties.any():
                index[ties] = self._kdtree_query(flat[start:start + CHUNK][ties])
            out[start:start + CHUNK] = index
        return out.reshape(points.shape[:-1])

    def spacing(self) -> np.ndarray:
        """Distance from each generator to its nearest other one (0 for a repeated point), shape (N,)."""
        if not self._grid:
            from scipy.spatial import cKDTree

            return cKDTree(self.generators).query(self.generators, k=2, workers=1)[0][:, 1]
        out = np.empty(len(self.generators))
        for start in range(0, len(self.generators), CHUNK):
            own = np.arange(start, min(start + CHUNK, len(self.generators)))
            out[own] = np.sqrt(self._search(self.generators[own], own)[0])
        return out

    # -- internals ----------------------------------------------------------------------------------
    def _search(self, points: np.ndarray, own: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Squared distance to the nearest generator (other than generator ``own[i]`` for point i), its index
        and whether another is as near, shape (M,) each. Searches the cubes within r = 1 of each point's,
        then r = 2, 4, ... for the points whose nearest is farther than r·w; once a block would have more
        cubes than there are generators, the points left are compared with every generator."""
        best = np.full(len(points), np.inf)
        index = np.zeros(len(points), dtype=np.int64)
        ties = np.zeros(len(points), dtype=bool)
        todo = np.arange(len(points))
        r = 1
        while len(todo):
            cubes = (2 * r + 1) ** len(self._shape)
            everything = cubes > len(self.generators)
            parts = np.array_split(todo, -(-len(todo) * min(cubes, len(self.generators)) // PAIRS))
            left = []
            for part in parts:
                row, gen, dist = self._every(points[part]) if everything else self._candidates(points[part], r)
                if own is not None:
                    dist[gen == own[part][row]] = np.inf
                nearest = _row_min(row, dist, len(part))
                near = dist <= nearest[row] * (1.0 + TIE)
                found = np.zeros(len(part), dtype=np.int64)
                found[row[near]] = gen[near]
                done = everything | (nearest < (r * self._w * SURE) ** 2)
                best[part[done]] = nearest[done]
                index[part[done]] = found[done]
                ties[part[done]] = (np.bincount(row[near], minlength=len(part)) > 1)[done]
                left.append(part[~done])
            todo = np.concatenate(left)
            r *= 2
        return best, index, ties

    def _every(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every generator as a candidate of every point, as ``_candidates`` gives them."""
        row = np.repeat(np.arange(len(points)), len(self.generators))
        gen = np.tile(np.arange(len(self.generators)), len(points))
        return row, gen, _squared(points, row, self._columns, gen)

    def _candidates(self, points: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every generator in the cubes within ``r`` cubes of each point's: (point row, generator index, squared
        distance) per candidate, the candidates of point 0 first, then of point 1, ..."""
        raw = np.floor((points - self._lo) / self._w)  # outside the grid: the padding cube nearest the point
        centre = np.ravel_multi_index((np.clip(raw, -1, self._shape - 2) + 1).astype(np.int64).T, self._shape)
        cubes = (centre[:, None] + self._neighbours(r)[None, :]).ravel()
        where = np.minimum(np.searchsorted(self._ids, cubes), len(self._ids) - 1)
        counts = np.where(self._ids[where] == cubes, self._counts[where], 0)
        ends = np.cumsum(counts)
        gen = self._order[np.repeat(self._starts[where] - (ends - counts), counts) + np.arange(ends[-1])]
        per_point = counts.reshape(len(points), -1).sum(axis=1)
        row = np.repeat(np.arange(len(points)), per_point)
        return row, gen, _squared(points, row, self._columns, gen)

    def _neighbours(self, r: int) -> np.ndarray:
        """Linear-index offsets of the (2r+1)^d cubes around a cube; beyond the grid's edge they fall on
        cubes that are empty or are skipped by the clipping (the padding absorbs r = 1)."""
        if r not in self._offsets:
            d = len(self._shape)
            steps = np.array(list(itertools.product(range(-r, r + 1), repeat=d)))
            strides = np.cumprod(np.append(1, self._shape[:0:-1]))[::-1]  # C order
            self._offsets[r] = steps @ strides
        return self._offsets[r]

    def _kdtree_query(self, points: np.ndarray) -> np.ndarray:
        if self._tree is None:
            from scipy.spatial import cKDTree  # only for ties, very large queries and many dimensions

            self._tree = cKDTree(self.generators)
        return np.asarray(self._tree.query(points, workers=-1 if len(points) >= LARGE else 1)[1], dtype=np.int64)


def _squared(points: np.ndarray, row: np.ndarray, columns: np.ndarray, gen: np.ndarray) -> np.ndarray:
    """|points[row] - generators[gen]|², summed coordinate by coordinate in order, as cKDTree sums them."""
    total = np.zeros(len(gen))
    for i, column in enumerate(columns):
        delta = points[row, i] - column[gen]
        total += delta * delta
    return total


def _row_min(row: np.ndarray, values: np.ndarray, rows: int) -> np.ndarray:
    """Minimum of ``values`` per row, ``row`` ascending (inf for a row without values), shape (rows,)."""
    out = np.full(rows, np.inf)
    if len(row):
        present, starts, _ = _runs(row)
        out[present] = np.minimum.reduceat(values, starts)
    return out


def _runs(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct values of sorted ``ids``, where each run of them starts and its length (np.unique's, without
    the numpy.ma import it makes)."""
    starts = np.flatnonzero(np.diff(ids, prepend=ids[0] - 1))
    return ids[starts], starts, np.diff(starts, append=len(ids))


def _cube_side(offsets: np.ndarray) -> float:
    """A cube side giving about PER_CUBE generators per occupied cube: halved from the extent until finer
    cubes would hold fewer. ``offsets``: generators minus their minimum, (N, d)."""
    extent = float(offsets.max())
    if not extent > 1e-300:     # one point, or a cloud so small its half-extent underflows: one cube
        return 1.0
    w = extent
    while w > extent * 1e-4:  # finer grids would not fit int64 indices in 4-D
        coords = np.floor(offsets / (w / 2)).astype(np.int64)
        occupied = len(_runs(np.sort(np.ravel_multi_index(coords.T, coords.max(axis=0) + 1)))[0])
        if len(offsets) / occupied < PER_CUBE:
            break
        w /= 2
    return w
