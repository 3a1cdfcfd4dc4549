"""Jog a figure's servos one at a time, slowly, from the keyboard, to find their limits and write them.

Torque comes on at the present positions (the goals are set to them first, so nothing moves), then every
goal goes through the MuJoCo safety gate and the bus worker, as in a show, with every servo's max speed
lowered to --speed: a step asks for a new angle of the selected servo and the gate walks it there.
Jogging ranges over the figure's own limits (an earlier calibration's narrower ones are set aside; its zero
offsets and signs are kept). "Limit here" takes the servo's present position once it has stopped (so a
mechanical stop short of the goal counts), and `w` writes the limits set into the calibration overlay
(beside the figure, or for a bundled figure in the user directory), keeping every other row. On quit each
servo does what the figure says for a stop: torque off, or hold. One servo moves at a time: selecting another
waits until the one stepped last has stopped.

Commands, from a terminal as single keys, otherwise one or more per stdin line (words):
  NAME or ID   select that servo (lines only)      n / p   select the next / previous servo
  +  / -       one step up / down (+++ is three)   l / u   set the lower / upper limit here
  w            write the limits set                q       quit (also at the end of input)
  h            this help

Examples:
  chaoperform jog marionette --port /dev/ttyUSB0
  printf 'r_el\\n+++\\nu\\n------\\nl\\nw\\nq\\n' | chaoperform jog marionette --port /dev/ttyUSB0
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace

import numpy as np
from rich.console import Console

from chaoperform.bounds import Bound
from chaoperform.buses import open_bus
from chaoperform.buses.base import BusError
from chaoperform.commands.calibrate import Lines, Rows, overlay, render
from chaoperform.figure.gate import SafeSetpoint, SafetyGate
from chaoperform.live.busworker import BusWorker

SPEED = Bound(0.0, 2.0, open_lo=True, unit="rad/s")
STEP = Bound(0.0, 0.5, open_lo=True, unit="rad")
RATE = Bound(10.0, 200.0, unit="Hz")
SETTLED_TICKS = 1          # a servo not moving more than this for STOPPED_S has stopped (short of its goal:
STOPPED_S = 0.25           # a mechanical stop, or holding a tick off it); at its goal it has arrived at once
COMMAND_TIMEOUT_S = 2.0    # torque on/off must be done within this
HELP = ("NAME/ID select, n/p next/previous, +/- step, l/u lower/upper limit here, w write limits, q quit, h help")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("figure", help="figure name (robots/NAME.toml) or path")
    parser.add_argument("--port", help="serial port (default: the figure's)")
    parser.add_argument("--baud", type=int, help="baud rate (default: the figure's)")
    parser.add_argument("--speed", type=SPEED.option, default=0.3,
                        help=f"jog speed, {SPEED.describe()} (default 0.3; never above a servo's max_speed)")
    parser.add_argument("--step", type=STEP.option, default=0.05, help=f"one step, {STEP.describe()} (default 0.05)")
    parser.add_argument("--rate", type=RATE.option, default=50.0, help=f"control rate, {RATE.describe()} (default 50)")


def jog_figure(calibrated, own, speed: float):
    """`calibrated` with the limits of `own` (the figure without its calibration) that the servos' ticks can
    reach, and every max speed at most `speed` (rad/s)."""
    servos = []
    for servo, mine in zip(calibrated.servos, own.servos):
        scale = servo.sign * servo.ticks_per_rev / (2 * math.pi)
        ends = sorted(((0 - servo.zero_offset) / scale, (servo.ticks_per_rev - 1 - servo.zero_offset) / scale))
        servos.append(replace(servo, lower=max(mine.lower, ends[0]), upper=min(mine.upper, ends[1]),
                              max_speed=min(servo.max_speed, speed)))
    return replace(calibrated, servos=tuple(servos))


class Jog:
    """The state of one jogging session: target angles, the selected servo, the limits set, a pending
    "limit here" waiting for the servo to stop."""

    def __init__(self, figure, gate: SafetyGate, worker: BusWorker, step: float, console: Console) -> None:
        self.figure, self.gate, self.worker, self.step, self.console = figure, gate, worker, step, console
        self.target = np.array(gate.last.angles)
        self.selected = 0
        self.found: dict[str, dict[str, float]] = {}
        self.unwritten = False
        self._limit: str | None = None     # "lower" / "upper" / "arrive" while waiting for the servo to stop
        self._moved = False                # the selected servo was stepped since it last stopped
        self._read: tuple[object, float] | None = None
        self._still: tuple[int, float] | None = None   # (ticks, since when) of the servo not moving

    def ready_for(self, word: str) -> bool:
        """False while a limit is being taken, and for a servo selection until the servo stepped last has
        stopped (one servo at a time)."""
        if self._limit is None and self._moved and self._selects(word):
            self._wait("arrive")
        return self._limit is None

    def _selects(self, word: str) -> bool:
        return word in ("n", "p") or word in self.figure.names or word.isascii() and word.isdigit()

    @property
    def servo(self):
        return self.figure.servos[self.selected]

    def do(self, word: str, write: Callable[[dict[str, dict[str, float]]], None]) -> bool:
        """Carry out one command word; False to quit."""
        names = self.figure.names
        if word in ("q", "quit"):
            return False
        if word in names or word.isascii() and word.isdigit() and int(word) in self.figure.ids:
            self.selected = names.index(word) if word in names else list(self.figure.ids).index(int(word))
            self._say()
        elif word in ("n", "p"):
            self.selected = (self.selected + (1 if word == "n" else -1)) % len(names)
            self._say()
        elif word and set(word) <= {"+", "-"} and len(set(word)) == 1:
            self._move(len(word) * (1 if word[0] == "+" else -1))
        elif word in ("l", "u"):
            self._wait("lower" if word == "l" else "upper")
        elif word == "w":
            write(self.found)
            self.unwritten = False
        elif word in ("h", "?", "help"):
            self.console.print(HELP)
        elif word:
            self.console.print(f"[yellow]{word!r}: not a command or servo ({HELP})[/yellow]")
        return True

    def _wait(self, kind: str) -> None:
        self._limit, self._read, self._still = kind, None, None

    def _say(self) -> None:
        s = self.servo
        self.console.print(f"{s.name} (id {s.id}): {self.target[self.selected]:+.3f} rad, "
                           f"range [{self.gate.lower[self.selected]:+.3f}, {self.gate.upper[self.selected]:+.3f}]")

    def _move(self, steps: int) -> None:
        i = self.selected
        wanted = self.target[i] + steps * self.step
        self.target[i] = min(max(wanted, self.gate.lower[i]), self.gate.upper[i])
        self._moved = True
        if self.target[i] != wanted:
            self.console.print(f"[yellow]{self.servo.name}: at the gate's limit[/yellow]")
        self._say()

    def follow(self, setpoint: SafeSetpoint, held: bool) -> None:
        """After each tick: a held (colliding) move stops where it is; a pending limit (or wait) is taken once
        the servo has arrived at the gate's setpoint, or has stopped short of it for STOPPED_S."""
        if held:
            self.target = np.array(setpoint.angles)
            self.console.print(f"[yellow]{self.servo.name}: the gate holds here (collision)[/yellow]")
        i = self.selected
        if self._limit is None or abs(setpoint.angles[i] - self.target[i]) > 1e-9:
            return
        if self._read is not None and self._read[0].is_set():
            sent = self._read[1]
            self._read = None
            if self.worker.states_time > sent:
                ticks = self.worker.states[int(self.servo.id)].position
                if self._still is None or abs(ticks - self._still[0]) > SETTLED_TICKS:
                    self._still = (ticks, sent)
                goal = int(self.figure.to_ticks(setpoint.angles)[i])
                if ticks == goal or sent - self._still[1] >= STOPPED_S:
                    self._take(ticks)
                    return
        if self._read is None:
            self._read = (self.worker.command("read"), time.perf_counter())

    def _take(self, ticks: int) -> None:
        s, kind = self.servo, self._limit
        self._limit, self._moved = None, False
        if kind == "arrive":
            return
        angle = round((ticks - s.zero_offset) / (s.sign * s.ticks_per_rev / (2 * math.pi)), 4)
        row = self.found.setdefault(s.name, {})
        other = row.get("upper" if kind == "lower" else "lower")
        if other is not None and (angle >= other if kind == "lower" else angle <= other):
            self.console.print(f"[red]{s.name}: {kind} {angle:+.4f} rad would not be "
                               f"{'below' if kind == 'lower' else 'above'} the {other:+.4f} set; not taken[/red]")
            return
        row[kind] = angle
        self.unwritten = True
        self.console.print(f"{s.name}: {kind} limit {angle:+.4f} rad ({ticks} ticks)")


@contextmanager
def _commands() -> Iterator[Lines]:
    """Single keys from a terminal (cbreak mode, restored afterwards), else stdin lines."""
    if not sys.stdin.isatty():
        yield Lines.of_stdin()
        return
    import termios
    import tty

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    tty.setcbreak(fd)
    try:
        yield Lines(sys.stdin, keys=True)
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def _session(figure, bus, rate: float, step: float, lines: Lines, write, console: Console) -> Jog:
    """Arm at the present positions, jog until quit, then torque off or hold per servo; the session's state."""
    ids = [int(i) for i in figure.ids]
    gate = SafetyGate(figure, rate_hz=rate)
    worker = BusWorker(bus, figure, rate_hz=rate)
    states = bus.read_state(ids)
    t0 = time.monotonic()
    worker.start()
    worker.command("goals", gate.reset(figure.from_ticks(np.array([states[i].position for i in ids])), 0.0))
    jog = Jog(figure, gate, worker, step, console)
    try:
        if not worker.command("torque_on", ids).wait(COMMAND_TIMEOUT_S) or worker.fault:
            raise worker.fault or BusError("torque on was not done in time")
        console.print(f"torque on at the present positions, jog speed {max(figure.max_speed):g} rad/s. {HELP}")
        jog._say()
        words: deque[str] = deque()
        tick = 0
        while True:
            if not words:
                try:
                    words.extend((lines.poll() or "").split())
                except EOFError:
                    words.append("q")
            if words and jog.ready_for(words[0]) and not jog.do(words.popleft(), write):
                break
            setpoint, intervention = gate.filter(jog.target, time.monotonic() - t0)
            worker.submit(setpoint, tick)
            jog.follow(setpoint, intervention is not None and intervention.kind == "collision")
            if worker.fault:
                raise worker.fault
            tick += 1
            time.sleep(max(0.0, t0 + tick / rate - time.monotonic()))
    finally:
        off = [int(s.id) for s in figure.servos if s.on_stop == "torque_off"]
        if off and not worker.fault:
            worker.command("torque_off", off).wait(COMMAND_TIMEOUT_S)
        worker.close()
        console.print(f"torque off: {len(off)} servo(s); holding: {len(ids) - len(off)}")
    return jog


def run(args: argparse.Namespace) -> int:
    from chaoperform.figure.definition import load_figure

    calibrated = load_figure(args.figure)
    console = Console(stderr=True)
    with overlay(args.figure) as (own, path, earlier, save):
        figure = jog_figure(calibrated, own, args.speed)

        def write(found: dict[str, dict[str, float]]) -> None:
            rows: Rows = {name: dict(row) for name, row in earlier.get("servo", {}).items()}
            for name, limits in found.items():
                rows.setdefault(name, {}).update(limits)
            save(render(figure, "jog", f"limits jogged on {args.port or figure.bus.port}", rows,
                        earlier.get("measured", {})))
            console.print(f"limits written to {path}")

        try:
            with open_bus(None, figure, args.port, args.baud) as bus, _commands() as lines:
                jog = _session(figure, bus, args.rate, args.step, lines, write, console)
        except BusError as err:
            print(f"chaoperform jog: {type(err).__name__}: {err}", file=sys.stderr)
            return 1
    if jog.unwritten:
        console.print("[yellow]limits set but not written (w writes them)[/yellow]")
    return 0
