"""Posture features and the weighted per-joint geodesic distance used to discretise a corpus.

A posture's features are one unit quaternion per joint: the local rotation of every joint, except the
pelvis, which carries its *world* rotation with the heading (yaw about the vertical Y axis) removed,
and the joints above the pelvis (e.g. Bandai's `joint_Root`), which are folded into it (identity).
So the same posture facing another way is the same symbol, as a choreographer would count it.

Distance between postures a and b, with per-joint geodesic angles theta_j = 2 acos|<a_j, b_j>|:

    D(a, b) = sqrt( sum_j w_j * (4 sin(theta_j / 4))^2 ),   sum_j w_j = 1

4 sin(theta/4) is the chord of theta on the unit-quaternion sphere (= theta to within 1 % up to 70 deg),
so D is a weighted RMS joint angle in radians that is sign-invariant (q and -q agree) and needs
only dot products: D^2 = 8 sum_j w_j (1 - |<a_j, b_j>|), vectorised over thousands of postures at once.

Weights: w_j is proportional to the total bone length hanging below joint j (its subtree: the
offsets of all descendants and end sites). Turning joint j by theta moves every point below it by
about distance * theta, so the pelvis and the hips count most, a wrist less, a finger or an eye
hardly at all. A leaf joint without an End Site, or with an empty one (Bandai's hands, head, toes), counts half its own
bone, the usual size of the segment it turns.
"""

from __future__ import annotations

import numpy as np

from chaoperform.motion.motion import Motion
from chaoperform.motion.quaternion import conjugate, multiply
from chaoperform.motion.skeleton import Skeleton

PELVIS_NAMES = ("hip", "Hips", "hips", "pelvis", "Pelvis", "HIP", "Hip", "root_pelvis")


def find_pelvis(skeleton: Skeleton) -> int:
    """The pelvis joint: a conventional name, else the first root that has children, else joint 0."""
    found = skeleton.find(*PELVIS_NAMES)
    if found is not None:
        return found
    return next((r for r in skeleton.roots if skeleton.children(r)), skeleton.roots[0])


def ancestors(skeleton: Skeleton, joint: int) -> list[int]:
    """Joints above ``joint``, root first."""
    chain = []
    p = skeleton.parents[joint]
    while p >= 0:
        chain.append(p)
        p = skeleton.parents[p]
    return chain[::-1]


def joint_weights(skeleton: Skeleton) -> np.ndarray:
    """Per-joint weights (sum 1): bone length of each joint's subtree; joints above the pelvis weigh 0."""
    n = len(skeleton)
    below = np.array([np.linalg.norm(skeleton.end_sites.get(j, np.zeros(3))) for j in range(n)])
    for j in range(n):
        if below[j] == 0.0 and not skeleton.children(j):
            below[j] = 0.5 * np.linalg.norm(skeleton.offsets[j])
    for j in range(n - 1, -1, -1):  # parents come before children: accumulate bottom-up
        p = skeleton.parents[j]
        if p >= 0:
            below[p] += below[j] + np.linalg.norm(skeleton.offsets[j])
    below[ancestors(skeleton, find_pelvis(skeleton))] = 0.0
    total = below.sum()
    return below / total if total > 0 else np.full(n, 1.0 / n)


def heading(q: np.ndarray) -> np.ndarray:
    """The twist of world rotations q (..., 4) about the vertical Y axis (yaw), as unit quaternions."""
    twist = np.zeros_like(q)
    twist[..., 1] = q[..., 1]
    twist[..., 3] = q[..., 3]
    norm = np.linalg.norm(twist, axis=-1, keepdims=True)
    flat = norm[..., 0] < 1e-9  # a half-turn about a horizontal axis has no defined yaw
    twist = np.where(flat[..., None], np.array([0.0, 0.0, 0.0, 1.0]), twist / np.where(flat[..., None], 1.0, norm))
    return twist


def chain_rotation(rotations: np.ndarray, chain: list[int]) -> np.ndarray:
    """Product of local rotations (..., J, 4) along ``chain`` (root first): the chain's world rotation."""
    out = np.zeros(rotations.shape[:-2] + (4,))
    out[..., 3] = 1.0
    for j in chain:
        out = multiply(out, rotations[..., j, :])
    return out


def features(motion: Motion) -> np.ndarray:
    """(F, J, 4) posture features: local rotations, pelvis world rotation without heading, ancestors identity."""
    skel = motion.skeleton
    pelvis = find_pelvis(skel)
    above = ancestors(skel, pelvis)
    out = np.array(motion.rotations, dtype=float, copy=True)
    world = chain_rotation(out, above + [pelvis])
    out[:, pelvis] = multiply(conjugate(heading(world)), world)
    out[:, above] = [0.0, 0.0, 0.0, 1.0]
    return out


def distance_sq(a: np.ndarray, b: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Squared distance D^2 between postures a (..., J, 4) and b (..., J, 4), broadcasting."""
    dots = np.abs(np.einsum("...jk,...jk->...j", a, b))
    return 8.0 * ((1.0 - np.minimum(dots, 1.0)) @ weights)


def distance(a: np.ndarray, b: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """D(a, b) in radians (weighted RMS joint angle, chordal form)."""
    return np.sqrt(distance_sq(a, b, weights))


EXACT_BUDGET = 20_000_000  # query x center x joint products done exactly; beyond, shortlist first
SHORTLIST = 4


def _exact_sq(queries: np.ndarray, centers: np.ndarray, weights: np.ndarray, chunk: int) -> np.ndarray:
    out = np.empty((len(queries), len(centers)))
    rows = max(1, chunk // max(1, len(centers)))
    for start in range(0, len(queries), rows):
        dots = np.abs(np.einsum("qjk,sjk->qsj", queries[start:start + rows], centers, optimize=True))
        out[start:start + rows] = 8.0 * ((1.0 - np.minimum(dots, 1.0)) @ weights)
    return out


def _canonical(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Quaternions flipped per joint into the hemisphere of a per-joint reference (J, 4)."""
    return q * np.where(np.einsum("...jk,jk->...j", q, reference) < 0, -1.0, 1.0)[..., None]


def nearest(queries: np.ndarray, centers: np.ndarray, weights: np.ndarray, hint: np.ndarray | None = None,
            chunk: int = 262_144) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest center (S, J, 4) to each query (Q, J, 4) by D, and that distance.

    Small problems are solved exactly. Large ones (corpus frames against thousands of states) take a
    shortlist from one matrix product on sign-canonicalised, sqrt(w)-scaled quaternions (equal to D/2
    whenever the signs agree), add ``hint`` (a known good center per query), and rank that exactly.
    """
    q_n, s_n, j_n = len(queries), len(centers), centers.shape[1] if centers.ndim == 3 else 0
    if q_n * s_n * j_n <= EXACT_BUDGET or s_n <= SHORTLIST:
        d2 = _exact_sq(queries, centers, weights, chunk)
        idx = np.argmin(d2, axis=1)
        return idx, np.sqrt(d2[np.arange(q_n), idx])
    # reference per joint: the principal axis of the centers' quaternions
    reference = np.array([np.linalg.eigh(centers[:, j].T @ centers[:, j])[1][:, -1] for j in range(j_n)])
    scale = np.sqrt(weights)[:, None]
    emb_c = (_canonical(centers, reference) * scale).reshape(s_n, -1)
    idx = np.empty(q_n, dtype=np.int64)
    dist = np.empty(q_n)
    rows = max(1, chunk // s_n)
    for start in range(0, q_n, rows):
        block = queries[start:start + rows]
        score = (_canonical(block, reference) * scale).reshape(len(block), -1) @ emb_c.T
        short = np.argpartition(-score, SHORTLIST - 1, axis=1)[:, :SHORTLIST]
        if hint is not None:
            short = np.column_stack([short, hint[start:start + rows]])
        d2 = distance_sq(centers[short], block[:, None], weights)
        pick = np.argmin(d2, axis=1)
        idx[start:start + len(block)] = short[np.arange(len(block)), pick]
        dist[start:start + len(block)] = np.sqrt(d2[np.arange(len(block)), pick])
    return idx, dist
