"""Check a piece or a variation on a servo figure: joint limits and self-collision, before and after the gate.

The postures are retargeted to the figure (SOURCE: its keyframes; RECORD: a variation record from
`chaoperform vary`, bridged postures included) and checked in the figure's MuJoCo model: joint limits with
the figure's safety margin, and pairs of body parts closer than its clearance. Then they are performed
offline as the show would: the planner makes 100 Hz setpoints at the piece's tempo and the safety gate
filters every one. The report counts violations per keyframe, per setpoint before the gate, and per
setpoint after it (always zero: that is the gate's promise), with the worst joints and body-part pairs
and the gate's interventions. --json prints the same as one JSON document.

Examples:
  chaoperform check marionette data/cmu_salsa/60_02_scaled.bvh --keyframes 4
  chaoperform check marionette salsa.json --json > salsa_check.json
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np

from chaoperform import bounds
from chaoperform.errors import InputError
from chaoperform.figure.control import perform
from chaoperform.figure.definition import load_figure
from chaoperform.figure.gate import SafetyGate, SequenceCheck
from chaoperform.figure.planner import plan
from chaoperform.figure.sequence import load_keyframes

LISTED = 3  # worst joints / pairs shown per table


def configure_piece(parser: argparse.ArgumentParser) -> None:
    """Options shared with `preview`: which postures, how fast."""
    parser.add_argument("--keyframes", default="all", metavar="all|auto|HZ",
                        help="for a source piece: every frame (default), pauses, or a rate in Hz")
    parser.add_argument("--tempo", type=bounds.TEMPO.option, metavar="KPM",
                        help="keyframes per minute (default: the piece's own pace)")
    parser.add_argument("--rate", type=bounds.CONTROL_RATE.option, default=100.0, metavar="HZ",
                        help="control rate (100; 10 to 1000)")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("figure", metavar="FIGURE", help="figure name (robots/NAME.toml) or path to its TOML")
    parser.add_argument("piece", metavar="SOURCE_OR_RECORD", help=".bvh / .poses.json piece or variation record .json")
    configure_piece(parser)
    parser.add_argument("--frames", type=bounds.LISTED.option, default=10, metavar="N", help="violating keyframes to list (10)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def _stage(check: SequenceCheck, names: tuple[str, ...], gate: SafetyGate, angles: np.ndarray) -> dict:
    """Summary of one checked sequence: frame counts, worst joints and pairs."""
    excess = np.maximum(gate.lower - angles, angles - gate.upper)
    joints = Counter()
    worst_joint: dict[str, float] = {}
    for f, j in zip(*np.nonzero(check.limit & ~check.invalid[:, None])):
        joints[names[j]] += 1
        worst_joint[names[j]] = max(worst_joint.get(names[j], 0.0), float(excess[f, j]))
    pairs = Counter()
    closest: dict[str, float] = {}
    for contacts in check.contacts:
        for pair in {f"{c.geom1}-{c.geom2}" for c in contacts}:
            pairs[pair] += 1
        for c in contacts:
            key = f"{c.geom1}-{c.geom2}"
            closest[key] = min(closest.get(key, np.inf), c.dist)
    return {
        "frames": int(len(angles)),
        "invalid_frames": int(check.invalid.sum()),
        "limit_frames": int(check.limit_frames.sum()),
        "collision_frames": int(check.collision_frames.sum()),
        "ok_frames": int(check.ok_frames.sum()),
        "joints": [{"joint": n, "frames": c, "worst_excess_rad": worst_joint[n]} for n, c in joints.most_common()],
        "pairs": [{"pair": p, "frames": c, "closest_m": closest[p]} for p, c in pairs.most_common()],
    }


def check_setpoints(beats: np.ndarray, tempo: float, rate: float) -> None:
    """Refuse an offline performance of more than bounds.MAX_SETPOINTS setpoints (duration x rate)."""
    seconds = float(np.sum(beats[1:])) * 60.0 / tempo
    if seconds * rate > bounds.MAX_SETPOINTS:
        raise InputError("--tempo", None, f"{len(beats)} keyframes at {tempo:g}/min last {seconds:.0f} s: "
                         f"{seconds * rate:.3g} setpoints at {rate:g} Hz, at most {bounds.MAX_SETPOINTS} "
                         "(raise --tempo, lower --rate, or pick fewer --keyframes)")


def report(figure, piece: str, keyframes: str = "all", tempo: float | None = None, rate: float = 100.0) -> dict:
    """The check as a dict (what --json prints)."""
    keys = load_keyframes(piece, figure, keyframes)
    tempo = keys.tempo if tempo is None else tempo
    check_setpoints(keys.beats, tempo, rate)
    gate = SafetyGate(figure, rate_hz=rate)
    run = perform(figure, keys.angles, tempo, rate, beats=keys.beats)
    _, planned = plan(figure, keys.angles, tempo, rate, beats=keys.beats)  # the planner alone, no gate
    names = gate.names
    before = gate.check_sequence(keys.angles)
    violating = []
    for i in np.flatnonzero(~before.ok_frames):
        violating.append({
            "keyframe": int(i), "inserted": bool(keys.inserted[i]),
            "joints": [names[j] for j in np.flatnonzero(before.limit[i])],
            "contacts": [[c.geom1, c.geom2, c.dist] for c in before.contacts[i]],
        })
    return {
        "figure": figure.name, "piece": piece, "keyframes": len(keys), "inserted": int(keys.inserted.sum()),
        "tempo_kpm": tempo, "rate_hz": rate, "duration_s": float(run.times[-1]),
        "margin_rad": figure.safety.joint_margin, "clearance_m": figure.safety.clearance,
        "stages": {
            "keyframes": _stage(before, names, gate, keys.angles),
            "planned": _stage(gate.check_sequence(planned), names, gate, planned),
            "gated": _stage(SafetyGate(figure, rate_hz=rate).check_sequence(run.gated), names, gate, run.gated),
        },
        "interventions": dict(Counter(i.kind for i in run.interventions)),
        "violating_keyframes": violating,
    }


def _distance(d: float) -> str:
    return f"{abs(d) * 1000:.1f} mm {'apart' if d >= 0 else 'deep'}"


def _print(rep: dict, frames: int) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    stages = rep["stages"]
    console.print(f"[bold]{rep['piece']}[/] on [bold]{rep['figure']}[/]: {rep['keyframes']} keyframes "
                  f"({rep['inserted']} inserted) at {rep['tempo_kpm']:.1f}/min, {rep['duration_s']:.1f} s at "
                  f"{rep['rate_hz']:g} Hz; margin {rep['margin_rad']:g} rad, clearance {rep['clearance_m'] * 1000:g} mm")
    table = Table(title="violations")
    table.add_column("")
    for title in ("keyframes", "setpoints before gate", "setpoints after gate"):
        table.add_column(title, justify="right")
    for key, label in (("frames", "checked"), ("limit_frames", "outside limits"),
                       ("collision_frames", "too close / colliding"), ("invalid_frames", "not a number"),
                       ("ok_frames", "safe")):
        table.add_row(label, *(str(stages[s][key]) for s in ("keyframes", "planned", "gated")))
    console.print(table)
    worst = Table(title="worst before the gate (keyframes)")
    for col in ("joint / pair", "keyframes", "worst"):
        worst.add_column(col)
    for row in stages["keyframes"]["joints"][:LISTED]:
        worst.add_row(row["joint"], str(row["frames"]), f"{np.degrees(row['worst_excess_rad']):.1f}° over")
    for row in stages["keyframes"]["pairs"][:LISTED]:
        worst.add_row(row["pair"], str(row["frames"]), _distance(row["closest_m"]))
    if worst.row_count:
        console.print(worst)
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(rep["interventions"].items())) or "none"
    console.print(f"gate interventions: {kinds}")
    shown = rep["violating_keyframes"][:frames]
    if shown:
        listing = Table(title=f"violating keyframes ({len(shown)} of {len(rep['violating_keyframes'])})")
        for col in ("keyframe", "inserted", "outside limits", "closest pairs"):
            listing.add_column(col)
        for v in shown:
            pairs = ", ".join(f"{a}-{b} {_distance(d)}" for a, b, d in v["contacts"][:LISTED])
            listing.add_row(str(v["keyframe"]), "yes" if v["inserted"] else "", ", ".join(v["joints"]), pairs)
        console.print(listing)


def run(args: argparse.Namespace) -> int:
    figure = load_figure(args.figure)
    rep = report(figure, args.piece, args.keyframes, args.tempo, args.rate)
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        _print(rep, args.frames)
    return 1 if rep["stages"]["gated"]["ok_frames"] != rep["stages"]["gated"]["frames"] else 0
