"""A smoothed (and edited) variation as motion: keyframes and inserted corpus postures in record order,
one keyframe period apart, slerped between. Discarded postures are left out. A transition that fell
back to "hold" keeps its beat: the posture before it is held for the first half, the move takes the
second half (a fallback never stretches the piece)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from chaoperform.errors import InputError
from chaoperform.motion.motion import Motion
from chaoperform.motion.quaternion import hemisphere_align, slerp
from chaoperform.record import Posture, Record

Resolver = Callable[[Posture, str], "tuple[np.ndarray, np.ndarray]"]


@dataclass
class Played:
    """The postures a performance plays: rotations (K, J, 4), translations (K, J, 3), beats (K,) from the
    previous posture (the first is unused) and inserted (K,) (corpus postures, and holds after them)."""

    rotations: np.ndarray
    translations: np.ndarray
    beats: np.ndarray
    inserted: np.ndarray


def posture_arrays(entry: Posture, source: Motion, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (J, 4) and translations (J, 3) of an inserted entry's stored posture."""
    skel = source.skeleton
    posture = entry.posture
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


def played(source: Motion, record: Record, resolve: Resolver | None = None) -> Played:
    """The played postures of ``record`` on ``source``'s skeleton. ``resolve(entry, where)`` gives an
    inserted entry without a stored posture (default: an error naming the entry)."""
    frames = np.asarray(record.source.keyframe_frames)
    all_trans = source.local_translations()
    rots, trans, beats, inserted = [], [], [], []
    for n, entry in enumerate(record.playable_postures()):
        where = f"postures[{n}]"
        if entry.source_index is not None:
            f = frames[entry.source_index]
            r, t = source.rotations[f], all_trans[f]
        elif entry.posture is not None or resolve is None:
            r, t = posture_arrays(entry, source, where)
        else:
            r, t = resolve(entry, where)
        beat = 1.0
        if entry.holds and rots:
            rots.append(rots[-1])
            trans.append(trans[-1])
            inserted.append(inserted[-1])
            beats.append(0.5)
            beat = 0.5
        rots.append(r)
        trans.append(t)
        beats.append(beat)
        inserted.append(not entry.is_keyframe)
    return Played(hemisphere_align(np.array(rots)), np.array(trans), np.array(beats), np.array(inserted))


def render(source: Motion, record: Record) -> Motion:
    """The played sequence at the source frame rate, one beat = one median keyframe spacing."""
    frames = np.asarray(record.source.keyframe_frames)
    steps = max(1, int(round(float(np.median(np.diff(frames))))))
    keys = played(source, record)
    times = np.concatenate([[0.0], np.cumsum(keys.beats[1:])])
    t = np.arange(int(round(times[-1] * steps)) + 1) / steps
    k0 = np.clip(np.searchsorted(times, t, side="right") - 1, 0, max(len(times) - 2, 0))
    k1 = np.minimum(k0 + 1, len(times) - 1)
    span = np.where(k1 > k0, times[k1] - times[k0], 1.0)
    u = np.clip((t - times[k0]) / span, 0.0, 1.0)
    rot = slerp(keys.rotations[k0], keys.rotations[k1], u[:, None])
    trans = keys.translations[k0] + (keys.translations[k1] - keys.translations[k0]) * u[:, None, None]
    root = source.skeleton.roots[0]
    return replace(source, rotations=hemisphere_align(rot), root_positions=trans[:, root].copy(),
                   positions=trans if source.positions is not None else None)
