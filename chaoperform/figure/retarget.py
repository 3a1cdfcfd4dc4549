"""Retargeting: local joint quaternions of a source skeleton -> servo angles of a figure, analytically.

Per figure group (robots/NAME.toml [[group]]): the rotation of the group's child segment relative to its
parent segment is composed from the listed source joints, and brought into the figure's zero-pose link axes
with the skeleton family's rest frames (robots/skeletons/FAMILY.toml):

    R = A_parent^T · q_first · ... · q_last · A_child      (A: figure link axes in the joint's local frame)

One-servo groups take the swing-twist angle about the servo axis. Two- and three-servo groups take Euler
angles in servo order (proper sequences such as YXY drop the twist about the child bone). Each Euler group
has two solutions; the retargeter keeps the one nearest its previous output (limit violations penalised,
smaller dropped twist breaking ties), holds the first angle near the gimbal singularity and blends back
outside it (group `singular`, rad of |sin| or |cos| of the middle angle), and clamps every servo to its limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chaoperform.errors import InputError
from chaoperform.figure.definition import EULER_LETTERS, SKELETONS_DIR, Figure, read_toml
from chaoperform.motion.motion import Motion
from chaoperform.motion.skeleton import Skeleton

AXIS_NAMES = ("x", "y", "z")
LIMIT_PENALTY = 10.0  # cost per radian outside a limit, against radians of travel from the previous output
TWIST_WEIGHT = 0.25  # cost per radian of dropped twist: breaks near-ties between the two Euler solutions


@dataclass(frozen=True)
class SkeletonFamily:
    """A family of source skeletons recognised by joint names, with per-joint rest frames."""

    name: str
    path: Path
    identify: tuple[str, ...]
    default_frame: np.ndarray | None
    frames: dict[str, np.ndarray]

    def matches(self, skeleton: Skeleton) -> bool:
        return all(n in skeleton.names for n in self.identify)

    def frame(self, joint: str) -> np.ndarray:
        """3x3 matrix whose columns are the figure's x, y, z axes in the joint's local frame."""
        if joint in self.frames:
            return self.frames[joint]
        if self.default_frame is None:
            raise InputError(self.path, f"frames.{joint}", "no rest frame for this joint and no [default_frame]")
        return self.default_frame


def _frame(path: Path, where: str, table: object) -> np.ndarray:
    if not isinstance(table, dict) or len(table) != 2 or set(table) - set(AXIS_NAMES):
        raise InputError(path, where, "give exactly two of x, y, z as local vectors (the first is kept exactly)")
    (k1, v1), (k2, v2) = table.items()
    vectors = []
    for key, value in ((k1, v1), (k2, v2)):
        ok = isinstance(value, list) and len(value) == 3 and all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in value)
        if not ok or np.linalg.norm(value) < 1e-9:
            raise InputError(path, f"{where}.{key}", "expected a non-zero vector of 3 finite numbers")
        vectors.append(np.asarray(value, dtype=float))
    first = vectors[0] / np.linalg.norm(vectors[0])
    second = vectors[1] - first * (first @ vectors[1])
    if np.linalg.norm(second) < 1e-6:
        raise InputError(path, f"{where}.{k2}", f"parallel to {k1}")
    second /= np.linalg.norm(second)
    i1, i2 = AXIS_NAMES.index(k1), AXIS_NAMES.index(k2)
    i3 = 3 - i1 - i2
    columns = np.zeros((3, 3))
    columns[:, i1], columns[:, i2] = first, second
    # right-handed: x = y cross z, y = z cross x, z = x cross y
    columns[:, i3] = np.cross(columns[:, (i3 + 1) % 3], columns[:, (i3 + 2) % 3])
    return columns


def load_family(path: Path) -> SkeletonFamily:
    data = read_toml(path)
    extra = set(data) - {"name", "description", "identify", "default_frame", "frames"}
    if extra:
        raise InputError(path, sorted(extra)[0], "unknown key")
    identify = data.get("identify")
    if not isinstance(identify, list) or not identify or not all(isinstance(n, str) for n in identify):
        raise InputError(path, "identify", "expected a list of joint names that identify the family")
    default = _frame(path, "default_frame", data["default_frame"]) if "default_frame" in data else None
    frames_table = data.get("frames", {})
    if not isinstance(frames_table, dict):
        raise InputError(path, "frames", "expected a table of joint frames")
    frames = {joint: _frame(path, f"frames.{joint}", t) for joint, t in frames_table.items()}
    return SkeletonFamily(str(data.get("name", path.stem)), path, tuple(identify), default, frames)


def load_families(directory: Path = SKELETONS_DIR) -> dict[str, SkeletonFamily]:
    return {p.stem: load_family(p) for p in sorted(directory.glob("*.toml"))}


def _matrix_to_quat(m: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(m).as_quat()


def _quadratic_form() -> np.ndarray:
    """T (16, 9) with R(q).ravel() = (q q^T).ravel() @ T for unit quaternions q = [x, y, z, w]."""
    def matrix(q: np.ndarray) -> np.ndarray:
        x, y, z, w = q
        return np.array([
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]]).ravel()

    eye = np.eye(4)
    t = np.zeros((4, 4, 9))
    for p in range(4):
        t[p, p] = matrix(eye[p])
        for q in range(p + 1, 4):
            t[p, q] = t[q, p] = (matrix(eye[p] + eye[q]) - matrix(eye[p]) - matrix(eye[q])) / 2
    return t.reshape(16, 9)


QUADRATIC = _quadratic_form()


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4), scalar last."""
    outer = (q[..., :, None] * q[..., None, :]).reshape(q.shape[:-1] + (16,))
    return (outer @ QUADRATIC).reshape(q.shape[:-1] + (3, 3))


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the rotation matrix about a unit axis by an angle."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...a,...a->...", a, b)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Retargeter:
    """Maps postures of one source skeleton to a figure's servo angles (servo order), with continuity state.

    Built once at load time: raises InputError when the skeleton's family is unknown or the figure's mapping
    for it names joints the skeleton lacks.
    """

    def __init__(self, figure: Figure, skeleton: Skeleton, source: str = "skeleton",
                 families: dict[str, SkeletonFamily] | None = None) -> None:
        self.figure, self.skeleton = figure, skeleton
        families = load_families() if families is None else families
        self.family = self._choose_family(figure, skeleton, source, families)
        self._compile()
        self.previous = np.array(figure.safe_pose, dtype=float)

    @staticmethod
    def _choose_family(figure: Figure, skeleton: Skeleton, source: str,
                       families: dict[str, SkeletonFamily]) -> SkeletonFamily:
        matching = [f for f in families.values() if f.matches(skeleton)]
        if not matching:
            known = "; ".join(f"{f.name}: {', '.join(f.identify)}" for f in families.values())
            raise InputError(source, None, f"skeleton not recognised (joints {', '.join(skeleton.names[:6])}, ...); "
                                           f"known families: {known}")
        mapped = [f for f in matching if all(f.name in g.sources for g in figure.groups)]
        if not mapped:
            raise InputError(figure.path, "group", f"no mapping for skeleton family {matching[0].name!r}: "
                                                   f"add source.{matching[0].name} = [...] to every [[group]]")
        family = mapped[0]
        missing = [j for g in figure.groups for j in g.sources[family.name] if j not in skeleton.names]
        if missing:
            raise InputError(source, None, f"joints {missing} that {figure.name}'s {family.name} mapping needs "
                                           "are not in this skeleton")
        return family

    def _compile(self) -> None:
        sk, fam, fig = self.skeleton, self.family, self.figure
        chains, parent_frames, child_frames = [], [], []
        used: dict[str, int] = {}
        for g, group in enumerate(fig.groups):
            joints = group.sources[fam.name]
            idx = [sk.index(j) for j in joints]
            for a, b in zip(idx, idx[1:]):
                if sk.parents[b] != a:
                    raise InputError(fig.path, f"group[{g}].source.{fam.name}",
                                     f"{sk.names[b]!r} is not a child of {sk.names[a]!r}; list a parent-first chain")
            for j in joints:
                if j in used:
                    raise InputError(fig.path, f"group[{g}].source.{fam.name}",
                                     f"joint {j!r} is already used by group[{used[j]}]")
                used[j] = g
            parent = sk.parents[idx[0]]
            root_frame = fam.default_frame if fam.default_frame is not None else np.eye(3)
            parent_frames.append(fam.frame(sk.names[parent]) if parent >= 0 else root_frame)
            child_frames.append(fam.frame(joints[-1]))
            chains.append(idx)
        length = max(len(c) for c in chains)
        identity = len(sk)  # index of an appended identity quaternion
        self._chains = np.array([c + [identity] * (length - len(c)) for c in chains])
        self._parent_frames = np.array(parent_frames)
        self._parent_t = np.swapaxes(self._parent_frames, -1, -2)
        self._child_frames = np.array(child_frames)

        n_groups = len(fig.groups)
        self._slots = np.full((n_groups, 3), -1)
        self._signs = np.zeros((n_groups, 3))
        self._lo = np.full((n_groups, 3), -np.inf)
        self._hi = np.full((n_groups, 3), np.inf)
        basis = np.zeros((n_groups, 3, 3))  # rows e_i, e_j, e_m: the sequence's axes (twist: e_i = servo axis)
        proper = np.zeros(n_groups, dtype=bool)
        self._euler = np.array([len(g.servos) > 1 for g in fig.groups])
        self._dropped = np.array([len(g.servos) == 2 for g in fig.groups])
        self._threshold = np.array([g.singular for g in fig.groups])
        lower, upper = fig.lower, fig.upper
        for g, group in enumerate(fig.groups):
            for k, s in enumerate(group.servos):
                axis = fig.axes[s]
                self._slots[g, k] = s
                self._lo[g, k], self._hi[g, k] = lower[s], upper[s]
                self._signs[g, k] = np.sign(axis[np.argmax(np.abs(axis))]) if group.euler else 1.0
            if group.euler:
                basis[g] = np.eye(3)[[EULER_LETTERS.index(c) for c in group.euler]]
                proper[g] = group.euler[0] == group.euler[2]
            else:
                basis[g, 0] = fig.axes[group.servos[0]]
        self._used = self._slots >= 0
        self._proper = proper
        self._tait_bryan = (self._euler & ~proper).astype(float)
        self._flip = self._euler.astype(float)
        self._twist_cost = (TWIST_WEIGHT * self._dropped)[:, None]
        self._flat_slots = self._slots[self._used]
        self._linear, self._offset, self._scale = self._extraction(basis, proper)
        self._e_i, self._e_j, self._e_m = basis[:, 0], basis[:, 1], basis[:, 2]
        self._skew_i = np.cross(self._e_i[:, None, :], -np.eye(3)[None])  # skew_i @ x = e_i x x
        self._i_cross_j = np.cross(self._e_i, self._e_j)
        self._j_cross_m = np.cross(self._e_j, self._e_m)

    def _extraction(self, basis: np.ndarray, proper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear map W (G, 9, 7), offset and first-angle scale: entries of R -> the closed-form Euler terms.

        Slots [S1, S2, A1, A2, C1, C2, B]: s = hypot(S1, S2); a = scale * atan2(A1, A2); c = atan2(C1, C2);
        b = atan2(s, B) for proper sequences, atan2(B, s) for Tait-Bryan. One-servo groups put the twist
        2 atan2(vee(R - R^T) . axis, 1 + trace R) into a.
        """
        n_groups = len(basis)
        linear = np.zeros((n_groups, 9, 7))
        offset = np.zeros((n_groups, 7))
        scale = np.ones(n_groups)

        def put(g: int, slot: int, row: int, col: int, coefficient: float = 1.0) -> None:
            linear[g, 3 * row + col, slot] += coefficient

        for g in range(n_groups):
            if not self._euler[g]:
                axis = basis[g, 0]
                for k, (r, c) in enumerate(((2, 1), (0, 2), (1, 0))):
                    put(g, 2, r, c, axis[k])
                    put(g, 2, c, r, -axis[k])
                for k in range(3):
                    put(g, 3, k, k)
                offset[g, 3], scale[g] = 1.0, 2.0
                continue
            i, j = (int(np.argmax(basis[g, n])) for n in (0, 1))
            k = 3 - i - j
            eps = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
            if proper[g]:
                terms = [(i, j, 1), (i, k, 1), (j, i, 1), (k, i, -eps), (i, j, 1), (i, k, eps), (i, i, 1)]
            else:
                terms = [(i, i, 1), (i, j, 1), (j, k, -eps), (k, k, 1), (i, j, -eps), (i, i, 1), (i, k, eps)]
            for slot, (r, c, coefficient) in enumerate(terms):
                put(g, slot, r, c, coefficient)
        return linear, offset, scale

    def reset(self, angles: np.ndarray | None = None) -> None:
        """Restart continuity from the given angles (servo order), by default from the figure's safe pose."""
        self.previous = np.array(self.figure.safe_pose if angles is None else angles, dtype=float)

    def relative(self, rotations: np.ndarray) -> np.ndarray:
        """Group rotation matrices (..., G, 3, 3) in figure link axes from local joint quaternions (..., J, 4)."""
        rotations = np.asarray(rotations, dtype=float)
        pad = np.zeros(rotations.shape[:-2] + (1, 4))
        pad[..., 3] = 1.0
        chain = _quat_to_matrix(np.concatenate([rotations, pad], axis=-2)[..., self._chains, :])
        m = self._parent_t @ chain[..., 0, :, :]
        for k in range(1, chain.shape[-3]):
            m = m @ chain[..., k, :, :]
        return m @ self._child_frames

    def _candidates(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both Euler solutions (..., G, 2, 3) and the singularity measure (..., G) of each group.

        The second solution is (a + pi, -b, c + pi) for proper sequences, (a + pi, pi - b, c + pi) for
        Tait-Bryan ones; one-servo groups repeat their twist angle.
        """
        e = (m.reshape(m.shape[:-2] + (1, 9)) @ self._linear)[..., 0, :] + self._offset
        s = np.hypot(e[..., 0], e[..., 1])
        a = self._scale * np.arctan2(e[..., 2], e[..., 3])
        b = np.arctan2(np.where(self._proper, s, e[..., 6]), np.where(self._proper, e[..., 6], s))
        c = np.arctan2(e[..., 4], e[..., 5])
        out = np.empty(a.shape + (2, 3))
        out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = a, b, c
        out[..., 1, 0] = a - self._flip * np.copysign(math.pi, a)
        out[..., 1, 1] = self._tait_bryan * np.copysign(math.pi, b) - b
        out[..., 1, 2] = c - np.copysign(math.pi, c)
        return out, s

    def _given_first(self, m: np.ndarray, a: np.ndarray) -> np.ndarray:
        """(a, b, c) with R = R_i(a) R_j(b) R_m(c) closest to m (..., G, 3, 3) for first angles a (..., G, K)."""
        cos, sin = np.cos(a)[..., None], np.sin(a)[..., None]
        d = np.einsum("...gab,gb->...ga", m, self._e_m)[..., None, :]  # R e_m
        i_cross_d = np.einsum("gab,...gb->...ga", self._skew_i, d[..., 0, :])[..., None, :]
        e_i = self._e_i[:, None, :]
        v = d * cos - i_cross_d * sin + e_i * (_dot(e_i, d)[..., None] * (1 - cos))  # R_i(-a) R e_m
        w = self._e_j[:, None, :] * cos + self._i_cross_j[:, None, :] * sin  # R_i(a) e_j
        u = np.einsum("...gba,...gkb->...gka", m, w)  # R^T R_i(a) e_j
        j_cross_m = self._j_cross_m[:, None, :]
        b = np.arctan2(_dot(v, j_cross_m), _dot(v, self._e_m[:, None, :]))
        c = np.arctan2(_dot(u, j_cross_m), _dot(u, self._e_j[:, None, :]))
        return np.stack([a, b, c], axis=-1)

    def _select(self, m: np.ndarray, angles: np.ndarray, singular: np.ndarray) -> np.ndarray:
        """One frame: pick a solution per group, blend near singularities, clamp; returns servo angles."""
        prev = self.previous[self._slots]  # padding slots have sign 0 and cost the same for both solutions
        values = angles * self._signs[:, None, :]  # (G, 2, 3)
        clipped = np.minimum(np.maximum(values, self._lo[:, None]), self._hi[:, None])
        cost = (np.abs(clipped - prev[:, None]) + LIMIT_PENALTY * np.abs(values - clipped)).sum(-1)
        cost += self._twist_cost * np.abs(angles[..., 2])
        chosen = np.where((cost[:, 1] < cost[:, 0])[:, None], angles[:, 1], angles[:, 0])
        weight = np.minimum(np.maximum(singular / self._threshold - 1.0, 0.0), 1.0)
        blend = weight < self._euler  # Euler groups inside the blend zone
        if np.count_nonzero(blend):
            # near the gimbal pole the first angle is undefined: hold the previous one, blend back outside,
            # and solve the other angles exactly for it
            a_prev = prev[:, 0] * self._signs[:, 0]
            a = a_prev + weight * _wrap(chosen[:, 0] - a_prev)
            chosen = np.where(blend[:, None], self._given_first(m, _wrap(a)[:, None])[:, 0], chosen)
        out = self.previous.copy()
        out[self._flat_slots] = np.minimum(np.maximum(chosen * self._signs, self._lo), self._hi)[self._used]
        self.previous = out
        return out.copy()

    def retarget(self, rotations: np.ndarray) -> np.ndarray:
        """Servo angles (rad, servo order) for one posture's local joint quaternions (J, 4)."""
        rotations = np.asarray(rotations, dtype=float)
        if rotations.shape != (len(self.skeleton), 4) or not np.all(np.isfinite(rotations)):
            raise ValueError(f"expected {len(self.skeleton)} finite quaternions, got shape {rotations.shape}")
        m = self.relative(rotations)
        angles, singular = self._candidates(m)
        return self._select(m, angles, singular)

    def retarget_motion(self, motion: Motion, start: np.ndarray | None = None) -> np.ndarray:
        """Servo angles (F, n) for every frame of a Motion in order, continuing from `start` (the safe pose)."""
        if not motion.skeleton.same_topology(self.skeleton):
            raise InputError(motion.source, None, "this motion's skeleton differs from the retargeter's")
        if not np.all(np.isfinite(motion.rotations)):
            bad = int(np.argwhere(~np.isfinite(motion.rotations))[0][0])
            raise InputError(motion.source, f"frame {bad}", "posture contains NaN or infinite values")
        self.reset(start)
        m = self.relative(motion.rotations)
        angles, singular = self._candidates(m)
        return np.array([self._select(m[f], angles[f], singular[f]) for f in range(len(motion))])

    def pose(self, angles: np.ndarray, rotations: np.ndarray | None = None) -> np.ndarray:
        """The inverse map: local joint quaternions (J, 4) that make the figure take `angles` (servo order).

        Joints outside every group keep `rotations` (identity by default); within a group's chain all but the
        last joint keep theirs too and the last joint carries the rest.
        """
        q = np.zeros((len(self.skeleton), 4))
        q[:, 3] = 1.0
        if rotations is not None:
            q[:] = rotations
        for g, group in enumerate(self.figure.groups):
            rel = np.eye(3)
            for s in group.servos:
                rel = rel @ _axis_rotation(self.figure.axes[s], float(angles[s]))
            chain = [j for j in self._chains[g] if j < len(self.skeleton)]
            before = np.eye(3)
            for j in chain[:-1]:
                before = before @ _quat_to_matrix(q[j])
            target = self._parent_frames[g] @ rel @ self._child_frames[g].T
            q[chain[-1]] = _matrix_to_quat(before.T @ target)
        return q
