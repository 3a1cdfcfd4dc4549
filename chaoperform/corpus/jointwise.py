"""Joint-wise interpolation (the paper's proposed refinement): one Markov chain per joint, conditioned
on the parent's transition, bridges built joint by joint from the pelvis down.

Body tree: the skeleton re-rooted at the pelvis (any topology: joints above the pelvis hang from
it, further roots too). Joints carrying at least 2 % of the pelvis's weight in D (see posture.py)
are modelled; fingers, eyes and joints above the pelvis follow the nearest corpus frame. Per joint,
rotations are clustered on their own (a greedy cover of radius ``joint_threshold`` with a KD-tree
on the 4-D quaternions); successions are counted one keyframe period apart, like the whole-body
graph, holds included (a joint often rests while its parent moves). Tables, n = counts:

    pelvis:   P(s' | s) = n(s -> s') / n(s -> .)
    joint j:  P(s' | s, parent p_i -> p_j) = lam * n(s -> s' | p_i -> p_j) / n(s -> . | p_i -> p_j)
                                            + (1 - lam) * P(s' | s),   lam = n(s, p_i -> p_j) / (n(s, p_i -> p_j) + 1)
              (interpolated back-off: a context seen once counts half; unseen contexts use P(s' | s)),

each a distribution summing to 1. A bridge of L steps from posture A to B: the pelvis's most
probable L-step state path (Viterbi, exact endpoints), then each child's given its parent's chosen
transitions, root down. A joint shows keyframe A's own rotation until it leaves A's state and
keyframe B's once it has reached B's for good, its state's exemplar rotation (a real corpus frame)
in between; a step whose shown change exceeds the joint's largest one-beat change in the corpus is
excluded from the search. L runs from the least number of steps in which every joint can reach its
target (boolean powers of each joint's succession graph) upwards; its log-likelihood is the sum of
the log-probabilities used.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree
from scipy.sparse.csgraph import shortest_path

from chaoperform.corpus.graph import successions
from chaoperform.corpus.choices import DEFAULT_JOINT_THRESHOLD_DEG
from chaoperform.corpus.posture import find_pelvis
from chaoperform.motion.skeleton import Skeleton



MODELLED_FRACTION = 0.02
ANGLE_TOLERANCE = 1e-6  # rad: rounding slack on the one-beat bound


def modelled_joints(weights: np.ndarray) -> np.ndarray:
    """Boolean mask of the joints the joint-wise model carries."""
    return weights >= MODELLED_FRACTION * weights.max()


def body_tree(skeleton: Skeleton, modelled: np.ndarray) -> tuple[list[int], np.ndarray]:
    """Modelled joints in root-down order and each one's modelled body-tree parent (-1: the pelvis)."""
    n = len(skeleton)
    pelvis = find_pelvis(skeleton)
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for j, p in enumerate(skeleton.parents):
        if p >= 0:
            neighbours[j].append(p)
            neighbours[p].append(j)
    for r in skeleton.roots:  # further roots hang from the pelvis
        if r != pelvis and not _connected(skeleton, r, pelvis):
            neighbours[pelvis].append(r)
            neighbours[r].append(pelvis)
    parent = np.full(n, -1)
    up = np.full(n, -1)  # nearest modelled ancestor in the re-rooted tree
    order, seen, queue = [], {pelvis}, deque([pelvis])
    while queue:
        j = queue.popleft()
        if modelled[j]:
            order.append(j)
        for k in neighbours[j]:
            if k not in seen:
                seen.add(k)
                parent[k] = j
                up[k] = j if modelled[j] else up[j]
                queue.append(k)
    if not modelled[pelvis]:
        up[up == pelvis] = -1
    return order, up


def _connected(skeleton: Skeleton, a: int, b: int) -> bool:
    def root(j: int) -> int:
        while skeleton.parents[j] >= 0:
            j = skeleton.parents[j]
        return j
    return root(a) == root(b)


@dataclass
class JointTables:
    """Per-joint states and transition counts: the cacheable part of the joint-wise model.

    centers[j]: (S_j, 4) state quaternions (empty for unmodelled joints);
    rows (T, 6) int: joint, parent_from, parent_to, from, to, count (parent_* = -1 for the pelvis);
    leaders[j]: (S_j, 2) corpus file index and frame whose joint j is that state's quaternion.
    """

    order: list[int]
    up: np.ndarray
    centers: list[np.ndarray]
    rows: np.ndarray
    leaders: list[np.ndarray]


def cover(q: np.ndarray, threshold_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy cover of unit quaternions (F, 4): leader frames in time order, each taking every frame
    still unassigned within ``threshold_deg``; then each frame labelled with its nearest leader."""
    radius = 2.0 * np.sin(np.radians(threshold_deg) / 4.0)  # chord |q_a - q_b| of that angle
    tree = cKDTree(q)
    free = np.ones(len(q), dtype=bool)
    leaders: list[int] = []
    i = 0
    while i < len(q):
        leaders.append(i)
        near = tree.query_ball_point(np.stack([q[i], -q[i]]), radius)
        free[np.concatenate([np.asarray(n, dtype=np.int64) for n in near])] = False
        rest = np.flatnonzero(free[i:])
        i = i + int(rest[0]) if rest.size else len(q)
    ex = np.array(leaders, dtype=np.int64)
    _, idx = cKDTree(np.concatenate([q[ex], -q[ex]])).query(q)
    return ex, idx % len(ex)


def fit_tables(feats: np.ndarray, weights: np.ndarray, skeleton: Skeleton, bounds: list[tuple[int, int]],
               steps: list[int], threshold_deg: float = DEFAULT_JOINT_THRESHOLD_DEG) -> JointTables:
    order, up = body_tree(skeleton, modelled_joints(weights))
    labels = np.full(feats.shape[:2], -1, dtype=np.int64)
    centers: list[np.ndarray] = [np.zeros((0, 4)) for _ in range(len(skeleton))]
    leaders: list[np.ndarray] = [np.zeros((0, 2), np.int64) for _ in range(len(skeleton))]
    starts = np.array([b[0] for b in bounds])
    for j in order:
        ex, labels[:, j] = cover(feats[:, j], threshold_deg)
        centers[j] = feats[ex, j]
        file = np.searchsorted(starts, ex, side="right") - 1
        leaders[j] = np.column_stack([file, ex - starts[file]])
    rows = []
    for j in order:
        src, dst, _ = successions(labels[:, j], bounds, steps)
        if up[j] >= 0:
            psrc, pdst, _ = successions(labels[:, up[j]], bounds, steps)
        else:
            psrc = pdst = np.full(len(src), -1)
        n, m = len(centers[j]), (len(centers[up[j]]) if up[j] >= 0 else 0) + 1
        key = (((psrc + 1) * m + (pdst + 1)) * n + src) * n + dst
        uniq, cnt = np.unique(key, return_counts=True)
        rest, dst_u = np.divmod(uniq, n)
        rest, src_u = np.divmod(rest, n)
        pi, pj = np.divmod(rest, m)
        rows.append(np.column_stack([np.full(len(uniq), j), pi - 1, pj - 1, src_u, dst_u, cnt]))
    return JointTables(order, up, centers, np.concatenate(rows).astype(np.int64), leaders)


START, END = -1, -2  # JointBridge.source codes: the joint shows keyframe A's (B's) own rotation


@dataclass
class JointBridge:
    """states (L + 1, J): state per step and joint (-1 unmodelled), endpoints included; feats (L + 1, J, 4):
    the rotation each modelled joint shows; source (L + 1, J): the state whose exemplar it shows, or START/END."""

    states: np.ndarray
    feats: np.ndarray
    source: np.ndarray
    log_likelihood: float


class JointModel:
    """Normalised tables and the bridge search over them."""

    def __init__(self, tables: JointTables) -> None:
        self.tables = tables
        self.order, self.up = tables.order, tables.up
        self.base: dict[int, np.ndarray] = {}          # joint -> (S, S) log P(s' | s), -inf unseen
        self.cond: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}  # (j, pi, pj) -> states, (k, S) log P
        self.hops: dict[int, np.ndarray] = {}
        self.reach: dict[int, list[np.ndarray]] = {}   # joint -> [A^0, A^1, ...] exact-length reachability
        rows = tables.rows
        for j in self.order:
            n = len(tables.centers[j])
            mine = rows[rows[:, 0] == j]
            counts = np.zeros((n, n))
            np.add.at(counts, (mine[:, 3], mine[:, 4]), mine[:, 5])
            self.base[j] = _log_normalise(counts)
            self.hops[j] = shortest_path(coo_matrix(counts).tocsr(), unweighted=True)
            self.reach[j] = [np.eye(n, dtype=bool)]
            if self.up[j] < 0:
                continue
            base_p = np.exp(self.base[j])
            ctx_key = mine[:, 1] * (1 << 20) + mine[:, 2]
            order = np.argsort(ctx_key, kind="stable")
            keys, starts = np.unique(ctx_key[order], return_index=True)
            for sel in np.split(mine[order], starts[1:]):
                states, inv = np.unique(sel[:, 3], return_inverse=True)
                table = np.zeros((len(states), n))
                np.add.at(table, (inv, sel[:, 4]), sel[:, 5])
                seen = table.sum(axis=1, keepdims=True)
                lam = seen / (seen + 1.0)
                mixed = lam * table / seen + (1.0 - lam) * base_p[states]
                with np.errstate(divide="ignore"):
                    self.cond[(j, int(sel[0, 1]), int(sel[0, 2]))] = (states, np.log(mixed))

    def distributions(self):
        """Every table row as (joint, context or None, state, probabilities): for checking they sum to 1."""
        for j, table in self.base.items():
            for s, row in enumerate(table):
                if np.isfinite(row).any():
                    yield j, None, s, np.exp(row)
        for (j, pi, pj), (states, table) in self.cond.items():
            for s, row in zip(states, table):
                yield j, (pi, pj), int(s), np.exp(row)

    def assign(self, feats: np.ndarray) -> np.ndarray:
        """State per joint (J,) of one posture's features (nearest center; -1 unmodelled)."""
        out = np.full(len(feats), -1)
        for j in self.order:
            out[j] = int(np.argmax(np.abs(self.tables.centers[j] @ feats[j])))
        return out

    def _reachable(self, j: int, steps: int) -> np.ndarray:
        powers = self.reach[j]
        adjacency = np.isfinite(self.base[j]).astype(np.int32)
        while len(powers) <= steps:
            powers.append((powers[-1].astype(np.int32) @ adjacency) > 0)
        return powers[steps]

    def bridges(self, a: np.ndarray, b: np.ndarray, max_steps: int, start: np.ndarray, end: np.ndarray,
                limit: np.ndarray) -> Iterator[JointBridge]:
        """Most probable per-joint paths from states a to b (each (J,)), shortest first, L <= max_steps.

        start, end: (J, 4) features of the two keyframes; limit (J,): each joint's largest one-beat change (rad)."""
        need = max(self.hops[j][a[j], b[j]] for j in self.order)
        if not need <= max_steps:  # some joint cannot get there (inf) or not in time
            return
        for steps in range(max(1, int(need)), max_steps + 1):
            if all(self._reachable(j, steps)[a[j], b[j]] for j in self.order):
                found = self._bridge(a, b, steps, start, end, limit)
                if found is not None:
                    yield found

    def _bridge(self, a: np.ndarray, b: np.ndarray, steps: int, start: np.ndarray, end: np.ndarray,
                limit: np.ndarray) -> JointBridge | None:
        out = np.full((steps + 1, len(a)), -1)
        feats = np.repeat(start[None], steps + 1, axis=0)
        source = np.full((steps + 1, len(a)), START)
        total = 0.0
        for j in self.order:
            d = self.hops[j]
            cand = np.flatnonzero(d[a[j]] + d[:, b[j]] <= steps)
            parent = out[:, self.up[j]] if self.up[j] >= 0 else None
            mask = self._within_limit(j, cand, int(a[j]), int(b[j]), start[j], end[j], limit[j])
            out[:, j], score = self._viterbi(j, cand, int(a[j]), int(b[j]), steps, parent, mask)
            if not np.isfinite(score):
                return None
            total += score
            feats[:, j], source[:, j] = self._shown(j, out[:, j], start[j], end[j])
        return JointBridge(out, feats, source, total)

    def _within_limit(self, j: int, cand: np.ndarray, a: int, b: int, start: np.ndarray, end: np.ndarray,
                      limit: float) -> np.ndarray:
        """(C, C) bool: a step between candidate states whose shown change stays within ``limit``."""
        c = self.tables.centers[j][cand]
        shown_from, shown_to = c.copy(), c.copy()
        shown_from[cand == a] = start  # leaving A's state, the joint shows keyframe A's rotation
        shown_to[cand == b] = end      # arriving in B's state, keyframe B's
        ok = 2.0 * np.arccos(np.clip(np.abs(shown_from @ shown_to.T), 0.0, 1.0)) <= limit + ANGLE_TOLERANCE
        ok[cand == a, cand == a] = True  # holding A's rotation changes nothing
        return ok

    def _shown(self, j: int, path: np.ndarray, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (L + 1, 4) joint j shows along its state path, and its source per step."""
        feats = self.tables.centers[j][path]
        source = path.copy()
        left = np.flatnonzero(path != path[0])
        first_move = left[0] if left.size else len(path)
        feats[:first_move], source[:first_move] = start, START
        stay = np.flatnonzero(path != path[-1])
        arrived = stay[-1] + 1 if stay.size else 0
        arrival = min(max(arrived, first_move), len(path) - 1)
        feats[arrival:], source[arrival:] = end, END
        return feats, source

    def _viterbi(self, j: int, cand: np.ndarray, a: int, b: int, steps: int, parent: np.ndarray | None,
                 mask: np.ndarray):
        pos = np.full(len(self.base[j]), -1)
        pos[cand] = np.arange(len(cand))
        base = self.base[j][np.ix_(cand, cand)]
        score = np.full(len(cand), -np.inf)
        score[pos[a]] = 0.0
        back = np.zeros((steps, len(cand)), dtype=np.int64)
        cols = np.arange(len(cand))
        for t in range(steps):
            trans = base
            if parent is not None:
                hit = self.cond.get((j, int(parent[t]), int(parent[t + 1])))
                if hit is not None:
                    rows = pos[hit[0]]
                    keep = rows >= 0
                    if keep.any():
                        trans = base.copy()
                        trans[rows[keep]] = hit[1][keep][:, cand]
            total = score[:, None] + np.where(mask, trans, -np.inf)
            back[t] = np.argmax(total, axis=0)
            score = total[back[t], cols]
        path = [pos[b]]
        for t in range(steps - 1, -1, -1):
            path.append(int(back[t, path[-1]]))
        return cand[np.array(path[::-1])], float(score[pos[b]])


def _log_normalise(counts: np.ndarray) -> np.ndarray:
    total = counts.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(counts > 0, np.log(counts) - np.log(np.where(total > 0, total, 1.0)), -np.inf)
