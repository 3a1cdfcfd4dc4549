"""BVH reader and writer of our own: any channel order per joint, several ROOTs, End Sites, CRLF/tabs.

Euler angles are converted to quaternions on read (so wraps of 360 degrees vanish) and back on write,
each joint in its own channel order; rotations compose intrinsically in channel order (R = R1 R2 R3).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from chaoperform.bounds import FRAME_TIME
from chaoperform.errors import InputError
from chaoperform.motion.motion import Motion
from chaoperform.motion.quaternion import hemisphere_align, multiply
from chaoperform.motion.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Skeleton

KNOWN_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS


class _Tokens:
    """Whitespace tokens of the HIERARCHY part, each with its line number."""

    def __init__(self, path: str, lines: list[str]) -> None:
        self.path = path
        self.items = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.pos = 0

    def line(self) -> int:
        if self.pos < len(self.items):
            return self.items[self.pos][1]
        return self.items[-1][1] if self.items else 1

    def error(self, message: str) -> InputError:
        return InputError(self.path, f"line {self.line()}", message)

    def next(self, what: str) -> str:
        if self.pos >= len(self.items):
            raise self.error(f"file ends early: expected {what} (truncated hierarchy?)")
        tok = self.items[self.pos][0]
        self.pos += 1
        return tok

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None

    def expect(self, word: str) -> None:
        tok = self.next(repr(word))
        if tok != word:
            self.pos -= 1
            raise self.error(f"expected {word!r}, found {tok!r}")

    def number(self, what: str) -> float:
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            self.pos -= 1
            raise self.error(f"{what}: {tok!r} is not a number") from None
        if not math.isfinite(value):
            self.pos -= 1
            raise self.error(f"{what}: {tok!r} is not finite")
        return value


def _parse_joint(toks: _Tokens, name: str, parent: int, acc: dict) -> None:
    index = len(acc["names"])
    if name in acc["names"]:
        raise toks.error(f"joint name {name!r} appears twice")
    acc["names"].append(name)
    acc["parents"].append(parent)
    toks.expect("{")
    toks.expect("OFFSET")
    acc["offsets"].append([toks.number(f"{name} OFFSET") for _ in range(3)])
    channels: tuple[str, ...] = ()
    if toks.peek() == "CHANNELS":
        toks.next("CHANNELS")
        count = toks.number(f"{name} CHANNELS count")
        if count != int(count) or not 0 <= count <= 6:
            raise toks.error(f"{name}: channel count must be 0..6, found {count:g}")
        channels = tuple(toks.next(f"{name} channel name") for _ in range(int(count)))
        unknown = [c for c in channels if c not in KNOWN_CHANNELS]
        if unknown:
            raise toks.error(f"{name}: unknown channel name {unknown[0]!r} (expected one of {', '.join(KNOWN_CHANNELS)})")
        if len(set(channels)) != len(channels):
            raise toks.error(f"{name}: repeated channel")
    acc["channels"].append(channels)
    while True:
        tok = toks.next("JOINT, End Site or '}'")
        if tok == "}":
            return
        if tok == "JOINT":
            _parse_joint(toks, toks.next("joint name"), index, acc)
        elif tok == "End":
            toks.expect("Site")
            toks.expect("{")
            toks.expect("OFFSET")
            acc["end_sites"][index] = np.array([toks.number(f"{name} End Site OFFSET") for _ in range(3)])
            toks.expect("}")
        else:
            toks.pos -= 1
            raise toks.error(f"expected JOINT, End Site or '}}' in {name!r}, found {tok!r} (unbalanced braces?)")


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, None, "file not found") from None
    except OSError as err:
        raise InputError(path, None, f"cannot read: {err.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def read_bvh(path: str | Path) -> Motion:
    """Parse a BVH file into a Motion; any problem is an InputError naming the line."""
    path = Path(path)
    lines = _read_text(path).splitlines()
    motion_line = next((i for i, l in enumerate(lines) if l.strip().upper().startswith("MOTION")), None)
    toks = _Tokens(str(path), lines if motion_line is None else lines[:motion_line])
    if toks.peek() != "HIERARCHY":
        raise InputError(path, "line 1", "not a BVH file: it must start with HIERARCHY")
    toks.next("HIERARCHY")
    acc: dict = {"names": [], "parents": [], "offsets": [], "channels": [], "end_sites": {}}
    while toks.peek() is not None:
        toks.expect("ROOT")
        _parse_joint(toks, toks.next("root name"), -1, acc)
    if not acc["names"]:
        raise InputError(path, f"line {toks.line()}", "no ROOT joint in the hierarchy")
    if motion_line is None:
        raise InputError(path, f"line {len(lines)}", "no MOTION block")
    skeleton = Skeleton(
        names=tuple(acc["names"]),
        parents=tuple(acc["parents"]),
        offsets=np.array(acc["offsets"], dtype=float).reshape(-1, 3),
        channels=tuple(acc["channels"]),
        end_sites=acc["end_sites"],
    )
    values, frame_time = _read_motion_block(path, lines, motion_line, sum(len(c) for c in skeleton.channels))
    return _motion_from_channels(skeleton, values, frame_time, str(path))


def _header_value(path: Path, lines: list[str], n: int, label: str) -> str:
    if n >= len(lines):
        raise InputError(path, f"line {n + 1}", f"missing '{label}' line after MOTION")
    line = lines[n].strip()
    if not line.lower().startswith(label.lower()):
        raise InputError(path, f"line {n + 1}", f"expected '{label}', found {line[:40]!r}")
    return line[len(label):].strip()


def _read_motion_block(path: Path, lines: list[str], start: int, width: int) -> tuple[np.ndarray, float]:
    frames_text = _header_value(path, lines, start + 1, "Frames:")
    time_text = _header_value(path, lines, start + 2, "Frame Time:")
    try:
        n_frames = int(frames_text)
        frame_time = float(time_text)
    except ValueError:
        raise InputError(path, f"line {start + 2}", f"bad frame count or frame time: {frames_text!r}, {time_text!r}") from None
    if n_frames < 1:
        raise InputError(path, f"line {start + 2}", f"Frames must be at least 1, found {n_frames}")
    if FRAME_TIME.problem(frame_time) is not None:
        raise InputError(path, f"line {start + 3}", f"Frame Time {FRAME_TIME.problem(frame_time)}")
    rows = [(n + 1, l) for n, l in enumerate(lines[start + 3:], start=start + 3) if l.strip()]
    if len(rows) != n_frames:
        raise InputError(path, f"line {start + 2}", f"Frames says {n_frames} but the file has {len(rows)} frame rows")
    try:  # numpy's C parser; any problem is found and named row by row below
        values = np.loadtxt([line for _, line in rows], dtype=float, comments=None, ndmin=2)
    except ValueError:
        values = np.empty((0, 0))
    if values.shape == (n_frames, width) and np.isfinite(values).all():
        return values, frame_time
    values = np.empty((n_frames, width))
    for f, (lineno, line) in enumerate(rows):
        parts = line.split()
        if len(parts) != width:
            raise InputError(path, f"line {lineno}", f"frame {f} has {len(parts)} values, the hierarchy needs {width}")
        try:
            values[f] = [float(p) for p in parts]
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise InputError(path, f"line {lineno}", f"frame {f}: {bad!r} is not a number") from None
        if not np.all(np.isfinite(values[f])):
            raise InputError(path, f"line {lineno}", f"frame {f} contains NaN or infinity")
    return values, frame_time


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _intrinsic_euler(order: str, degrees: np.ndarray) -> np.ndarray:
    """Quaternions (F, 4) of intrinsic Euler angles (F, k) about ``order``'s axes: q = q1 q2 ... qk
    (what scipy's Rotation.from_euler computes for an upper-case order, without its import)."""
    half = np.radians(degrees) / 2.0
    out = None
    for k, axis in enumerate(order):
        q = np.zeros((len(degrees), 4))
        q[:, "XYZ".index(axis)] = np.sin(half[:, k])
        q[:, 3] = np.cos(half[:, k])
        out = q if out is None else multiply(out, q)
    return out


def _motion_from_channels(skeleton: Skeleton, values: np.ndarray, frame_time: float, source: str) -> Motion:
    n_frames, n_joints = len(values), len(skeleton)
    rotations = np.zeros((n_frames, n_joints, 4))
    rotations[..., 3] = 1.0
    translations = np.broadcast_to(skeleton.offsets, (n_frames, n_joints, 3)).copy()
    col = 0
    for j, chans in enumerate(skeleton.channels):
        block = values[:, col:col + len(chans)]
        col += len(chans)
        rot_cols = [k for k, c in enumerate(chans) if c in ROTATION_CHANNELS]
        if rot_cols:
            order = skeleton.rotation_order(j)
            rotations[:, j] = _intrinsic_euler(order, block[:, rot_cols])
        for k, c in enumerate(chans):
            if c in POSITION_CHANNELS:
                translations[:, j, POSITION_CHANNELS.index(c)] = block[:, k]
    root = skeleton.roots[0]
    extra = any(skeleton.has_positions(j) for j in range(n_joints) if j != root)
    return Motion(
        skeleton=skeleton,
        root_positions=translations[:, root].copy(),
        rotations=hemisphere_align(rotations),
        frame_time=frame_time,
        source=source,
        positions=translations if extra else None,
    )


def _channel_values(motion: Motion) -> np.ndarray:
    skel = motion.skeleton
    trans = motion.local_translations()
    cols = []
    for j, chans in enumerate(skel.channels):
        euler = None
        if skel.rotation_order(j):
            from scipy.spatial.transform import Rotation  # only writing needs it

            euler = Rotation.from_quat(motion.rotations[:, j]).as_euler(skel.rotation_order(j), degrees=True)
        r = 0
        for c in chans:
            if c in POSITION_CHANNELS:
                cols.append(trans[:, j, POSITION_CHANNELS.index(c)])
            else:
                cols.append(euler[:, r])
                r += 1
    return np.stack(cols, axis=1) if cols else np.zeros((len(motion), 0))


def _write_joint(out: list[str], skel: Skeleton, j: int, depth: int) -> None:
    pad = "\t" * depth
    kind = "ROOT" if skel.parents[j] < 0 else "JOINT"
    out.append(f"{pad}{kind} {skel.names[j]}")
    out.append(f"{pad}{{")
    out.append(f"{pad}\tOFFSET " + " ".join(f"{v:.9g}" for v in skel.offsets[j]))
    if skel.channels[j]:
        out.append(f"{pad}\tCHANNELS {len(skel.channels[j])} " + " ".join(skel.channels[j]))
    for c in skel.children(j):
        _write_joint(out, skel, c, depth + 1)
    if j in skel.end_sites:
        out += [f"{pad}\tEnd Site", f"{pad}\t{{",
                f"{pad}\t\tOFFSET " + " ".join(f"{v:.9g}" for v in skel.end_sites[j]), f"{pad}\t}}"]
    out.append(f"{pad}}}")


def write_bvh(motion: Motion, path: str | Path) -> None:
    """Write a playable BVH with the skeleton's own channel orders."""
    out = ["HIERARCHY"]
    for root in motion.skeleton.roots:
        _write_joint(out, motion.skeleton, root, 0)
    out += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {motion.frame_time:.9g}"]
    values = _channel_values(motion)
    out += [" ".join(f"{v:.9g}" for v in row) for row in values]
    Path(path).write_text("\n".join(out) + "\n")
