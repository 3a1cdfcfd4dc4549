"""Calibrate a figure's servos: zero offsets, directions and ranges, stored beside the figure.

1. Torque goes OFF on every servo: the figure goes limp, so support it (a marionette hangs from its stand).
2. Pose the figure at its zero pose (every joint at angle 0 of its MJCF model, e.g. the marionette's T-pose)
   and press Enter: each servo's present position becomes its zero_offset.
3. Move every joint through its whole range, slowly, and press Enter when done. A live table shows each
   servo's ticks and the extremes reached. Joints left unmoved keep the figure's limits.
4. Directions: the figure's signs are kept, --flip NAME inverts one, and --detect-direction asks you to move
   each joint a little in its positive direction and reads the sign from that.
The result, robots/NAME.calibration.toml (zero_offset, sign, lower, upper per servo, plus the raw ticks
measured), is applied by every command that loads the figure. Limits only ever narrow: the stored range is
the measured one within the figure's own limits (an earlier calibration is set aside while measuring, so a
new one can widen what an old one narrowed; servos not named by --servos keep their earlier rows). The file
is checked by loading the figure before it is kept; on any failure the earlier file is put back.

Input comes from stdin, one line per step, so a calibration can also be scripted.

Examples:
  chaoperform calibrate marionette --port /dev/ttyUSB0
  chaoperform calibrate marionette --port /dev/ttyUSB0 --servos r_el,l_el --detect-direction
"""

from __future__ import annotations

import argparse
import math
import queue
import sys
import threading
import time
import tomllib
import weakref
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from rich.console import Console
from rich.live import Live
from rich.table import Table

from chaoperform.buses import open_bus
from chaoperform.buses.base import BusError, BusTimeout, PortLost
from chaoperform.errors import InputError

UNMOVED_RAD = 0.05        # a joint that moved less than this keeps the figure's limits
DIRECTION_TICKS = 20      # the least movement that tells a direction


@dataclass
class Measure:
    name: str
    id: int
    sign: int
    ticks_per_rev: int
    zero: int = 0
    low: int = 0
    high: int = 0

    def see(self, ticks: int) -> None:
        self.low, self.high = min(self.low, ticks), max(self.high, ticks)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("figure", help="figure name (robots/NAME.toml) or path")
    parser.add_argument("--port", help="serial port (default: the figure's)")
    parser.add_argument("--baud", type=int, help="baud rate (default: the figure's)")
    parser.add_argument("--servos", help="calibrate only these servos (comma-separated names); others are kept")
    parser.add_argument("--flip", action="append", default=[], metavar="NAME",
                        help="invert this servo's direction (repeatable)")
    parser.add_argument("--detect-direction", action="store_true",
                        help="ask for a small positive move of each joint and take the sign from it")
    parser.add_argument("--rate", type=float, default=20.0, help="position reads per second while measuring")
    parser.add_argument("--yes", action="store_true", help="do not ask before switching the torque off")


class Lines:
    """stdin lines, read on a thread so the measuring loop can poll for Enter; one reader per stdin object."""

    _readers: "weakref.WeakKeyDictionary[object, Lines]" = weakref.WeakKeyDictionary()

    def __init__(self, stream) -> None:
        self._lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    @classmethod
    def of_stdin(cls) -> "Lines":
        if sys.stdin not in cls._readers:
            cls._readers[sys.stdin] = cls(sys.stdin)
        return cls._readers[sys.stdin]

    def _read(self, stream) -> None:
        for line in stream:
            self._lines.put(line)
        self._lines.put(None)

    def wait(self, prompt: str, console: Console) -> str:
        console.print(prompt)
        line = self._lines.get()
        if line is None:
            raise InputError("stdin", None, "input ended before the calibration was finished")
        return line.strip()

    def pending(self) -> bool:
        try:
            line = self._lines.get_nowait()
        except queue.Empty:
            return False
        if line is None:
            raise InputError("stdin", None, "input ended before the calibration was finished")
        return True


def _answers(bus, servo_id: int) -> bool:
    try:
        bus.ping(servo_id)
    except BusTimeout:
        return False
    return True


def _positions(bus, ids: list[int]) -> dict[int, int]:
    return {i: s.position for i, s in bus.read_state(ids).items()}


def _table(measures: list[Measure], present: dict[int, int]) -> Table:
    table = Table(title="move every joint through its range, then press Enter")
    for column in ("servo", "id", "ticks", "min", "max", "range (deg)"):
        table.add_column(column, justify="right")
    for m in measures:
        span = (m.high - m.low) * 360.0 / m.ticks_per_rev
        table.add_row(m.name, str(m.id), str(present.get(m.id, "-")), str(m.low), str(m.high), f"{span:.0f}")
    return table


def _measure_ranges(bus, measures: list[Measure], lines: Lines, rate: float, console: Console) -> None:
    ids = [m.id for m in measures]
    by_id = {m.id: m for m in measures}
    present: dict[int, int] = {}
    misses = 0
    with Live(_table(measures, present), console=console, refresh_per_second=8) as live:
        while not lines.pending():
            try:
                present = _positions(bus, ids)
            except PortLost:
                raise
            except BusError:
                misses += 1
                continue
            for servo_id, ticks in present.items():
                by_id[servo_id].see(ticks)
            live.update(_table(measures, present))
            time.sleep(1.0 / rate)
    if misses:
        console.print(f"[yellow]{misses} read(s) failed while measuring and were skipped[/yellow]")


def _detect_directions(bus, measures: list[Measure], lines: Lines, console: Console) -> None:
    for m in measures:
        lines.wait(f"Move [bold]{m.name}[/bold] (id {m.id}) a little in its positive direction, hold it, "
                   "press Enter.", console)
        delta = _positions(bus, [m.id])[m.id] - m.zero
        if abs(delta) < DIRECTION_TICKS:
            console.print(f"[yellow]{m.name}: moved only {delta} ticks; keeping sign {m.sign:+d}[/yellow]")
            continue
        m.sign = 1 if delta > 0 else -1


def _rows(figure, measures: list[Measure]) -> dict[str, dict[str, object]]:
    """Calibration rows for the measured servos: zero_offset, sign, lower, upper."""
    rows = {}
    for m in measures:
        servo = figure.servos[figure.index(m.name)]
        scale = 2 * math.pi / m.ticks_per_rev * m.sign
        ends = sorted(((m.low - m.zero) * scale, (m.high - m.zero) * scale))
        lower, upper = servo.lower, servo.upper
        if ends[1] - ends[0] >= UNMOVED_RAD and max(ends[0], lower) < min(ends[1], upper):
            lower, upper = max(ends[0], lower), min(ends[1], upper)
        rows[m.name] = {"zero_offset": m.zero, "sign": m.sign, "lower": round(lower, 4), "upper": round(upper, 4)}
    return rows


def _toml(figure, port: str, rows: dict[str, dict[str, object]], measures: list[Measure],
          kept: dict[str, dict[str, object]]) -> str:
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    out = [f"# Calibration of figure {figure.name!r}, written by `chaoperform calibrate` on {stamp}.",
           "# zero_offset: ticks at angle 0; sign: +1 when ticks grow with the angle; lower/upper: rad",
           "# (the measured range within the figure's own limits). [measured]: raw ticks seen.",
           f'comment = "measured on {port}"', ""]
    for name, row in {**kept, **rows}.items():
        out.append(f"[servo.{name}]")
        out += [f"{key} = {value}" for key, value in row.items()]
        out.append("")
    for m in measures:
        out += [f"[measured.{m.name}]", f"zero_ticks = {m.zero}", f"min_ticks = {m.low}", f"max_ticks = {m.high}", ""]
    return "\n".join(out)


def _uncalibrated(name_or_path: str) -> tuple[object, Path, str | None]:
    """The figure with its own values (limits and signs not narrowed by an earlier calibration), the
    calibration path and that earlier calibration's text, which is set aside meanwhile."""
    from chaoperform.figure.definition import figure_path, load_figure

    toml = figure_path(name_or_path)
    path = toml.with_name(f"{toml.stem}.calibration.toml")
    previous = path.read_text() if path.exists() else None
    if previous is not None:
        path.unlink()
    try:
        return load_figure(toml), path, previous
    except BaseException:
        _restore(path, previous)
        raise


def _restore(path: Path, previous: str | None) -> None:
    if previous is None:
        path.unlink(missing_ok=True)
    else:
        path.write_text(previous)


def _save(figure, path: Path, text: str) -> None:
    """Write the calibration beside the figure; InputError if the figure does not load with it."""
    from chaoperform.figure.definition import load_figure

    path.write_text(text)
    load_figure(figure.path)


def _calibrate(args: argparse.Namespace, figure, kept: dict[str, dict[str, object]]) -> str | None:
    """Measure on the bus; the calibration file's text, or None when cancelled."""
    names = [n.strip() for n in args.servos.split(",")] if args.servos else list(figure.names)
    for name in names + args.flip:
        if name not in figure.names:
            raise InputError(figure.path, "servo", f"no servo {name!r}; the figure has {', '.join(figure.names)}")
    console = Console(stderr=True)
    lines = Lines.of_stdin()
    measures = [Measure(s.name, s.id, -s.sign if s.name in args.flip else s.sign, s.ticks_per_rev)
                for s in figure.servos if s.name in names]
    ids = [m.id for m in measures]
    with open_bus(None, figure, args.port, args.baud) as bus:
        missing = [servo_id for servo_id in ids if not _answers(bus, servo_id)]
        if missing:
            raise InputError(figure.path, "servo.id", f"servo id(s) {missing} do not answer on the bus")
        if not args.yes and lines.wait(f"Torque goes OFF on {len(ids)} servo(s): support the figure. "
                                       "Continue? [y/N]", console).lower() not in ("y", "yes"):
            console.print("calibration cancelled")
            return None
        bus.set_torque(ids, False)
        lines.wait("Pose the figure at its zero pose, then press Enter.", console)
        zero = _positions(bus, ids)
        for m in measures:
            m.zero = m.low = m.high = zero[m.id]
        _measure_ranges(bus, measures, lines, args.rate, console)
        if args.detect_direction:
            _detect_directions(bus, measures, lines, console)
    kept = {k: v for k, v in kept.items() if k not in names}
    return _toml(figure, args.port or figure.bus.port, _rows(figure, measures), measures, kept)


def run(args: argparse.Namespace) -> int:
    figure, path, previous = _uncalibrated(args.figure)
    kept = dict(tomllib.loads(previous).get("servo", {})) if previous else {}
    saved = False
    try:
        text = _calibrate(args, figure, kept)
        if text is None:
            return 1
        _save(figure, path, text)
        saved = True
    except BusError as err:
        print(f"chaoperform calibrate: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    finally:
        if not saved:
            _restore(path, previous)
    Console(stderr=True).print(f"calibration written to {path}")
    return 0
