"""Load and save a Motion by file extension (.bvh or .poses.json)."""

from __future__ import annotations

from pathlib import Path

from chaoperform.errors import InputError
from chaoperform.motion.bvh import read_bvh, write_bvh
from chaoperform.motion.motion import Motion
from chaoperform.motion.poses import read_poses, write_poses


def _kind(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".bvh"):
        return "bvh"
    if name.endswith(".poses.json"):
        return "poses"
    raise InputError(path, None, "unknown motion format: use a .bvh or .poses.json file")


def load_motion(path: str | Path) -> Motion:
    path = Path(path)
    return read_bvh(path) if _kind(path) == "bvh" else read_poses(path)


def save_motion(motion: Motion, path: str | Path) -> None:
    path = Path(path)
    write_bvh(motion, path) if _kind(path) == "bvh" else write_poses(motion, path)
