"""Where an inserted corpus posture stands: its joints come from the corpus frame, its heading (yaw of
the pelvis) and floor position (pelvis x, z) are interpolated between the two framing keyframes, so
a bridge never makes the figure spin round or teleport; its pelvis height stays the corpus frame's."""

from __future__ import annotations

import numpy as np

from chaoperform.corpus.posture import ancestors, find_pelvis, heading
from chaoperform.motion.motion import Motion
from chaoperform.motion.quaternion import slerp


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two single quaternions (4,): the per-posture fast path of quaternion.multiply."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def inv(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vector v (3,) rotated by unit quaternion q (4,)."""
    return mul(mul(q, np.append(v, 0.0)), inv(q))[:3]


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Twist of one world rotation about the vertical Y axis (see posture.heading)."""
    n = np.hypot(q[1], q[3])
    return np.array([0.0, q[1] / n, 0.0, q[3] / n]) if n > 1e-9 else np.array([0.0, 0.0, 0.0, 1.0])


class Placement:
    """Heading and floor position of every source keyframe, and the placing of corpus postures between them."""

    def __init__(self, source: Motion, keyframe_frames: np.ndarray | list[int]) -> None:
        skel = source.skeleton
        self.pelvis = find_pelvis(skel)
        self.chain = ancestors(skel, self.pelvis) + [self.pelvis]
        keys = source.select(keyframe_frames)
        pos, rot = keys.world()
        self.yaw = heading(rot[:, self.pelvis])
        self.floor = pos[:, self.pelvis]

    def place(self, rot: np.ndarray, trans: np.ndarray, prev: int, nxt: int, frac: float,
              joints: np.ndarray | None = None, feats: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (J, 4) and translations (J, 3) of corpus posture (rot, trans) placed a fraction
        ``frac`` of the way from keyframe ``prev`` to ``nxt``. ``joints``/``feats``: joints whose posture
        features (local rotation; for the pelvis its heading-free world rotation) replace the frame's own."""
        rot = rot.copy()
        trans = trans.copy()
        if joints is not None:
            rot[joints] = feats[joints]
        above = np.array([0.0, 0.0, 0.0, 1.0])
        for j in self.chain[:-1]:
            above = mul(above, rot[j])
        if joints is not None and self.pelvis in joints:
            pelvis_feat = feats[self.pelvis]
        else:
            world = mul(above, rot[self.pelvis])
            pelvis_feat = mul(inv(yaw_of(world)), world)
        yaw = slerp(self.yaw[prev], self.yaw[nxt], frac)
        rot[self.pelvis] = mul(inv(above), mul(yaw, pelvis_feat))
        p, r = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        for j in self.chain:
            p = p + rotate(r, trans[j])
            r = mul(r, rot[j])
        target = self.floor[prev] + (self.floor[nxt] - self.floor[prev]) * frac
        trans[self.chain[0], [0, 2]] += target[[0, 2]] - p[[0, 2]]
        return rot, trans
