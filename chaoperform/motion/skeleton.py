"""Skeleton: joints of any topology (human, insect, snake) with parents, offsets and BVH channels."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
DEFAULT_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
DEFAULT_JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Joints in parent-before-child order; parents[i] == -1 marks a root."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for i, p in enumerate(self.parents):
            if p >= i:
                raise ValueError(f"joint {self.names[i]!r}: parent must come before the child")
        if len(set(self.names)) != len(self.names):
            raise ValueError("joint names must be unique")

    def __len__(self) -> int:
        return len(self.names)

    @property
    def roots(self) -> list[int]:
        return [i for i, p in enumerate(self.parents) if p < 0]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def find(self, *candidates: str) -> int | None:
        """Index of the first candidate name present (case-sensitive), else None."""
        for name in candidates:
            if name in self.names:
                return self.names.index(name)
        return None

    def children(self, i: int) -> list[int]:
        return [j for j, p in enumerate(self.parents) if p == i]

    def rotation_order(self, i: int) -> str:
        """Intrinsic Euler order of joint i's rotation channels, e.g. 'ZXY' ('' when it has none)."""
        return "".join(c[0] for c in self.channels[i] if c in ROTATION_CHANNELS)

    def has_positions(self, i: int) -> bool:
        return any(c in POSITION_CHANNELS for c in self.channels[i])

    def same_topology(self, other: "Skeleton") -> bool:
        return self.names == other.names and self.parents == other.parents
