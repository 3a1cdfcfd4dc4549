"""Motion: a skeleton, one posture per frame (root position + local joint quaternions), and a frame time."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from chaoperform.motion.quaternion import hemisphere_align, slerp
from chaoperform.motion.skeleton import Skeleton


@dataclass(eq=False)
class Motion:
    """Postures over time. rotations: (F, J, 4) local unit quaternions xyzw, hemisphere-aligned over time.

    root_positions: (F, 3) translation of the first root. positions: (F, J, 3) local translations of every
    joint when the source carried position channels on other joints (Bandai), else None (offsets apply).
    """

    skeleton: Skeleton
    root_positions: np.ndarray
    rotations: np.ndarray
    frame_time: float
    source: str = ""
    positions: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.rotations)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def select(self, frames: np.ndarray | list[int]) -> "Motion":
        """The postures at the given frame indices, in that order (time base unchanged)."""
        idx = np.asarray(frames, dtype=int)
        return replace(
            self,
            root_positions=self.root_positions[idx],
            rotations=hemisphere_align(self.rotations[idx]),
            positions=None if self.positions is None else self.positions[idx],
        )

    def local_translations(self) -> np.ndarray:
        """(F, J, 3): per-joint translation relative to the parent, roots included."""
        if self.positions is not None:
            return self.positions
        t = np.broadcast_to(self.skeleton.offsets, (len(self), len(self.skeleton), 3)).copy()
        t[:, self.skeleton.roots[0]] = self.root_positions
        return t

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: world joint positions (F, J, 3) and world rotations (F, J, 4)."""
        from scipy.spatial.transform import Rotation  # a third of a second to import: only when used

        trans = self.local_translations()
        pos = np.zeros_like(trans)
        rots: list[Rotation] = []
        for j, p in enumerate(self.skeleton.parents):
            local = Rotation.from_quat(self.rotations[:, j])
            if p < 0:
                pos[:, j] = trans[:, j]
                rots.append(local)
            else:
                pos[:, j] = pos[:, p] + rots[p].apply(trans[:, j])
                rots.append(rots[p] * local)
        return pos, np.stack([r.as_quat() for r in rots], axis=1)


def interpolate(motion: Motion, frames: list[int] | np.ndarray, steps_per_key: int) -> Motion:
    """Play the postures at `frames` in order, `steps_per_key` output frames apart, slerping between them."""
    keys = motion.select(frames)
    n = len(keys)
    if n == 1 or steps_per_key <= 1:
        return keys
    t = np.arange((n - 1) * steps_per_key + 1) / steps_per_key
    k0 = np.minimum(np.floor(t).astype(int), n - 2)
    u = t - k0
    rot = slerp(keys.rotations[k0], keys.rotations[k0 + 1], u[:, None])

    def lerp(a: np.ndarray) -> np.ndarray:
        return a[k0] + (a[k0 + 1] - a[k0]) * u.reshape(-1, *([1] * (a.ndim - 1)))

    return replace(
        keys,
        rotations=hemisphere_align(rot),
        root_positions=lerp(keys.root_positions),
        positions=None if keys.positions is None else lerp(keys.positions),
    )
