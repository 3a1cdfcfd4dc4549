"""Joint-wise interpolation (the paper's proposed refinement): one Markov chain per joint, conditioned
on the parent's transition, bridges built joint by joint from the pelvis down.

Body tree: the skeleton re-rooted at the pelvis (any topology: joints above the pelvis hang from
it, further roots too); joints that weigh nothing in D (see posture.py) are not modelled and keep
the rotation of the nearest corpus frame. Per joint, its rotations are clustered on their own
(leader clustering, ``joint_threshold``); successions are counted one keyframe period apart, like
the whole-body graph, holds included (a joint often rests while its parent moves). Tables:

    pelvis:        P(s' | s)                        = c(s -> s') / c(s -> .)
    joint j:       P(s' | s, parent p_i -> p_j)      = c(s -> s' while parent p_i -> p_j) / c(s -> . | p_i -> p_j)
                   backing off to P(s' | s) when (s, p_i -> p_j) was never seen,

each a distribution summing to 1. A bridge of L steps from posture A to B: the pelvis's most
probable L-step state path (Viterbi, exact endpoints), then each child's given its parent's chosen
transitions, root down; L grows from the largest per-joint hop distance until every joint reaches
its target. Its log-likelihood is the sum of the log-probabilities used.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from chaoperform.corpus.discretise.cluster import leader
from chaoperform.corpus.graph import successions
from chaoperform.corpus.posture import find_pelvis
from chaoperform.motion.skeleton import Skeleton

DEFAULT_JOINT_THRESHOLD_DEG = 15.0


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
    rows (T, 6) int: joint, parent_from, parent_to, from, to, count (parent_* = -1 for the pelvis).
    """

    order: list[int]
    up: np.ndarray
    centers: list[np.ndarray]
    rows: np.ndarray


def fit_tables(feats: np.ndarray, weights: np.ndarray, skeleton: Skeleton, bounds: list[tuple[int, int]],
               steps: list[int], threshold_deg: float = DEFAULT_JOINT_THRESHOLD_DEG) -> JointTables:
    modelled = weights > 0
    order, up = body_tree(skeleton, modelled)
    labels = np.full(feats.shape[:2], -1, dtype=np.int64)
    centers: list[np.ndarray] = [np.zeros((0, 4)) for _ in range(len(skeleton))]
    one = np.ones(1)
    for j in order:
        ex, labels[:, j] = leader(feats[:, j:j + 1], one, np.radians(threshold_deg))
        centers[j] = feats[ex, j]
    rows = []
    for j in order:
        src, dst, _ = successions(labels[:, j], bounds, steps)
        if up[j] >= 0:
            psrc, pdst, _ = successions(labels[:, up[j]], bounds, steps)
        else:
            psrc = pdst = np.full(len(src), -1)
        key = np.stack([psrc, pdst, src, dst], axis=1)
        uniq, cnt = np.unique(key, axis=0, return_counts=True)
        rows.append(np.column_stack([np.full(len(uniq), j), uniq, cnt]))
    return JointTables(order, up, centers, np.concatenate(rows).astype(np.int64))


@dataclass
class JointBridge:
    states: np.ndarray  # (L + 1, J) state per step and joint (-1 unmodelled), endpoints included
    log_likelihood: float


class JointModel:
    """Normalised tables and the bridge search over them."""

    def __init__(self, tables: JointTables) -> None:
        self.tables = tables
        self.order, self.up = tables.order, tables.up
        self.base: dict[int, np.ndarray] = {}          # joint -> (S, S) log P(s' | s), -inf unseen
        self.cond: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}  # (j, pi, pj) -> rows, (k, S) log P
        self.hops: dict[int, np.ndarray] = {}
        rows = tables.rows
        for j in self.order:
            n = len(tables.centers[j])
            mine = rows[rows[:, 0] == j]
            base = np.zeros((n, n))
            np.add.at(base, (mine[:, 3], mine[:, 4]), mine[:, 5])
            self.base[j] = _log_normalise(base)
            self.hops[j] = shortest_path(coo_matrix((np.ones(len(mine)), (mine[:, 3], mine[:, 4])), shape=(n, n)).tocsr(),
                                         unweighted=True)
            if self.up[j] < 0:
                continue
            ctx_key = mine[:, 1] * (1 << 20) + mine[:, 2]
            for key in np.unique(ctx_key):
                sel = mine[ctx_key == key]
                states = np.unique(sel[:, 3])
                table = np.zeros((len(states), n))
                np.add.at(table, (np.searchsorted(states, sel[:, 3]), sel[:, 4]), sel[:, 5])
                self.cond[(j, int(sel[0, 1]), int(sel[0, 2]))] = (states, _log_normalise(table))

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

    def bridge(self, a: np.ndarray, b: np.ndarray, max_steps: int) -> JointBridge | None:
        """Most probable per-joint paths from states a to b (each (J,)), in L <= max_steps steps; None if none."""
        need = max(1, int(max(self.hops[j][a[j], b[j]] for j in self.order)))
        for steps in range(need, max_steps + 1):
            found = self._bridge(a, b, steps)
            if found is not None:
                return found
        return None

    def _bridge(self, a: np.ndarray, b: np.ndarray, steps: int) -> JointBridge | None:
        out = np.full((steps + 1, len(a)), -1)
        total = 0.0
        for j in self.order:
            d = self.hops[j]
            cand = np.flatnonzero(d[a[j]] + d[:, b[j]] <= steps)
            if a[j] not in cand or b[j] not in cand:
                return None
            parent = out[:, self.up[j]] if self.up[j] >= 0 else None
            path, score = self._viterbi(j, cand, int(a[j]), int(b[j]), steps, parent)
            if path is None:
                return None
            out[:, j] = path
            total += score
        return JointBridge(out, total)

    def _viterbi(self, j: int, cand: np.ndarray, a: int, b: int, steps: int, parent: np.ndarray | None):
        pos = {int(s): i for i, s in enumerate(cand)}
        base = self.base[j][np.ix_(cand, cand)]
        score = np.full(len(cand), -np.inf)
        score[pos[a]] = 0.0
        back = np.zeros((steps, len(cand)), dtype=np.int64)
        for t in range(steps):
            trans = base
            if parent is not None:
                hit = self.cond.get((j, int(parent[t]), int(parent[t + 1])))
                if hit is not None:
                    states, table = hit
                    keep = np.isin(states, cand)
                    if keep.any():
                        trans = base.copy()
                        trans[[pos[int(s)] for s in states[keep]]] = table[keep][:, cand]
            total = score[:, None] + trans
            back[t] = np.argmax(total, axis=0)
            score = total[back[t], np.arange(len(cand))]
        if not np.isfinite(score[pos[b]]):
            return None, 0.0
        path = [pos[b]]
        for t in range(steps - 1, -1, -1):
            path.append(int(back[t, path[-1]]))
        return cand[np.array(path[::-1])], float(score[pos[b]])


def _log_normalise(counts: np.ndarray) -> np.ndarray:
    total = counts.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(counts > 0, np.log(counts) - np.log(np.where(total > 0, total, 1.0)), -np.inf)
