"""A smoothed (and edited) variation as motion: keyframes and inserted corpus postures in record order,
one keyframe period apart, slerped between. Discarded insertions are left out; a transition that
fell back to "hold" holds the posture before it for one extra period."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from chaoperform.errors import InputError
from chaoperform.motion.motion import Motion, interpolate
from chaoperform.motion.quaternion import hemisphere_align


def playable(record: dict) -> list[dict]:
    """The posture entries a performance plays, in order (discarded insertions dropped)."""
    return [p for p in record["postures"] if p.get("status") != "discarded"]


def posture_arrays(entry: dict, source: Motion, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (J, 4) and translations (J, 3) of an inserted entry's stored posture."""
    skel = source.skeleton
    posture = entry.get("posture")
    if not isinstance(posture, dict) or not isinstance(posture.get("rotations"), dict):
        raise InputError(where, "posture", "an inserted posture needs its stored posture (re-run smooth or edit replace)")
    missing = [n for n in skel.names if n not in posture["rotations"]]
    if missing:
        raise InputError(where, "posture.rotations", f"missing joints {', '.join(missing[:6])}")
    rot = np.array([posture["rotations"][n] for n in skel.names], dtype=float)
    trans = np.array(source.local_translations()[0], copy=True)
    if "translations" in posture:
        trans = np.array([posture["translations"].get(n, trans[j]) for j, n in enumerate(skel.names)], dtype=float)
    trans[skel.roots[0]] = posture["root"]
    return rot, trans


def key_motion(source: Motion, record: dict) -> Motion:
    """One posture per played entry (plus holds), as a Motion on the source skeleton."""
    frames = np.asarray(record["source"]["keyframe_frames"])
    all_trans = source.local_translations()
    rots, trans = [], []
    for n, entry in enumerate(playable(record)):
        if entry.get("source_index") is not None:
            f = frames[entry["source_index"]]
            r, t = source.rotations[f], all_trans[f]
        else:
            r, t = posture_arrays(entry, source, f"postures[{n}]")
        if entry.get("abrupt", {}).get("fallback") == "hold" and rots:
            rots.append(rots[-1])
            trans.append(trans[-1])
        rots.append(r)
        trans.append(t)
    trans_arr = np.array(trans)
    root = source.skeleton.roots[0]
    return replace(source, rotations=hemisphere_align(np.array(rots)), root_positions=trans_arr[:, root].copy(),
                   positions=trans_arr if source.positions is not None else None)


def render(source: Motion, record: dict) -> Motion:
    """The played sequence at the source frame rate, each step one median keyframe spacing."""
    frames = np.asarray(record["source"]["keyframe_frames"])
    steps = max(1, int(round(float(np.median(np.diff(frames))))))
    keys = key_motion(source, record)
    return interpolate(keys, np.arange(len(keys)), steps)
