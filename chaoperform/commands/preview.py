"""Render a piece or a variation on a figure, offscreen, as the show would perform it.

The postures are retargeted to the figure, planned at the piece's tempo (or --tempo) at the control rate,
passed through the safety gate, and drawn from a fixed front camera. The file suffix picks the output:
.mp4 (video), .gif, or .png (a contact sheet of 12 moments). Postures that the smoother inserted to bridge
an abrupt transition (records: "inserted": true) are drawn in orange, so a choreographer can see them.
--side-by-side draws the original keyframe order on the left and the variation on the right (records only).
--viewer plays it in the interactive MuJoCo viewer instead (needs a display).

Rendering is headless (MUJOCO_GL=egl unless set) without shadows or reflections.

Examples:
  chaoperform preview data/cmu_salsa/60_02_scaled.bvh --figure marionette --out salsa.mp4
  chaoperform preview salsa.json --figure marionette --out salsa.png --side-by-side
  chaoperform preview salsa.json --figure marionette --out salsa.gif --width 160 --height 120 --fps 15
"""

from __future__ import annotations

import argparse

import numpy as np

from chaoperform.commands.check import configure_piece
from chaoperform.errors import InputError
from chaoperform.figure.control import perform
from chaoperform.figure.definition import load_figure
from chaoperform.figure.preview import FORMATS, has_display, render_angles, view_angles
from chaoperform.figure.sequence import load_keyframes


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("piece", metavar="SOURCE_OR_RECORD", help=".bvh / .poses.json piece or variation record .json")
    parser.add_argument("--figure", default="marionette", metavar="NAME", help="figure to perform it (marionette)")
    parser.add_argument("--out", metavar="FILE", help=f"output file: {', '.join(FORMATS)}")
    configure_piece(parser)
    parser.add_argument("--side-by-side", action="store_true", help="original | variation (records only)")
    parser.add_argument("--viewer", action="store_true", help="play in the interactive MuJoCo viewer (needs a display)")
    parser.add_argument("--width", type=int, default=320, metavar="PX", help="frame width (320)")
    parser.add_argument("--height", type=int, default=240, metavar="PX", help="frame height (240)")
    parser.add_argument("--fps", type=float, default=30.0, help="video frame rate (30)")


def performed(figure, angles: np.ndarray, tint: np.ndarray, tempo: float, rate: float,
              beats=None) -> tuple[np.ndarray, np.ndarray]:
    """Gated setpoints (N, n) of a keyframe sequence and, per setpoint, whether it heads for a tinted keyframe."""
    run = perform(figure, angles, tempo, rate, beats=beats)
    arrive = np.concatenate([[0.0], np.cumsum((np.ones(len(angles)) if beats is None else beats)[1:])]) * 60 / tempo
    heading = np.minimum(np.searchsorted(arrive, run.times - 1e-9), len(angles) - 1)
    return run.gated, tint[heading]


def run(args: argparse.Namespace) -> int:
    if not args.viewer and not args.out:
        raise InputError("--out", None, f"give an output file ({', '.join(FORMATS)}) or --viewer")
    if args.out and not args.out.lower().endswith(FORMATS):
        raise InputError(args.out, None, f"unknown format; use one of {', '.join(FORMATS)}")
    for name in ("width", "height", "fps"):
        if not getattr(args, name) > 0:
            raise InputError(f"--{name}", None, "must be positive")
    if args.viewer and not has_display():
        raise InputError("--viewer", None, "no display (DISPLAY is not set); render to a file with --out instead")
    figure = load_figure(args.figure)
    keys = load_keyframes(args.piece, figure, args.keyframes)
    if args.side_by_side and keys.original is None:
        raise InputError(args.piece, None, "--side-by-side needs a variation record (original | variation)")
    tempo = keys.tempo if args.tempo is None else args.tempo
    if not tempo > 0:
        raise InputError("--tempo", None, "must be a positive number of keyframes per minute")
    angles, tint = performed(figure, keys.angles, keys.inserted, tempo, args.rate, keys.beats)
    if args.viewer:
        view_angles(figure, angles, args.rate, tint)
        return 0
    compare = None
    if args.side_by_side:
        compare, _ = performed(figure, keys.original, np.zeros(len(keys.original), bool), tempo, args.rate)
    out = render_angles(figure, angles, args.out, tint, rate_hz=args.rate, fps=args.fps, width=args.width,
                        height=args.height, compare=compare)
    print(f"wrote {out} ({len(angles) / args.rate:.1f} s, {int(keys.inserted.sum())} inserted postures tinted)")
    return 0
