"""The bus worker: a thread that owns all bus traffic during a show, fed with gated setpoints only.

The control loop hands over the latest `SafeSetpoint` (a one-slot mailbox: the loop never blocks on the
wire) and queues commands (torque on/off, a state read); the worker writes the goals in one sync write,
reads servo state every few ticks, and reports. Anything that is not a SafeSetpoint is refused with a
TypeError: the gate is the only road to the bus. Bus errors are kept for the loop, which takes the stop
path: a port lost or a hardware error at once, timeouts and corrupt replies after `max_retries` in a row.
If no fresh setpoint arrives for `stale_timeout` while running, the worker writes nothing more (the servos
hold their last goal) and reports a stale hold until setpoints resume.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from chaoperform.buses.base import Bus, BusError, HardwareError, PortLost, ServoState
from chaoperform.figure.gate import SafeSetpoint


@dataclass(frozen=True)
class Written:
    """Bookkeeping of one goal write: the tick it belongs to and when it went out (perf_counter s)."""

    tick: int
    sent: float


class BusWorker:
    def __init__(self, bus: Bus, figure, state_every: int = 5, stale_timeout: float = 0.5,
                 max_retries: int = 3, on_written: Callable[[Written], None] | None = None) -> None:
        self.bus = bus
        self.figure = figure
        self.ids = [int(i) for i in figure.ids]
        self.state_every = max(1, int(state_every))
        self.stale_timeout = float(stale_timeout)
        self.max_retries = max_retries
        self.on_written = on_written
        self._slot: tuple[SafeSetpoint, int] | None = None
        self._commands: deque[tuple[str, object, threading.Event]] = deque()
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._running = True
        self.states: dict[int, ServoState] = {}
        self.states_time = 0.0
        self.fault: BusError | None = None
        self.errors = 0          # bus errors seen (retried or not)
        self.superseded = 0      # setpoints replaced in the mailbox before they were written
        self.writes = 0
        self.stale = False
        self.stale_events = 0
        self.resting = True      # no setpoints expected (before the first one, and once the show has stopped)
        self._last_fresh = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="bus", daemon=True)

    # --- control-loop side -------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def submit(self, setpoint: SafeSetpoint, tick: int) -> None:
        """The goals for this tick (replacing an unwritten older one, which is counted as superseded)."""
        if not isinstance(setpoint, SafeSetpoint):
            raise TypeError(f"the bus takes only SafeSetpoints from the safety gate, not {type(setpoint).__name__}")
        with self._lock:
            if self._slot is not None:
                self.superseded += 1
            self._slot = (setpoint, tick)
        self.resting = False
        self._wake.set()

    def command(self, kind: str, arg: object = None) -> threading.Event:
        """Queue, in order: "goals" (arg: a SafeSetpoint), "torque_on" / "torque_off" (arg: ids) or "read".

        The event is set once it is done. Everything runs in the order given: a setpoint still in the
        mailbox is written before the command.
        """
        if kind == "goals" and not isinstance(arg, SafeSetpoint):
            raise TypeError(f"the bus takes only SafeSetpoints from the safety gate, not {type(arg).__name__}")
        done = threading.Event()
        with self._lock:
            if self._slot is not None:
                self._commands.append(("goals", self._slot[0], threading.Event()))
                self._slot = None
            self._commands.append((kind, arg, done))
        self._wake.set()
        return done

    def close(self, timeout: float = 2.0) -> None:
        self._running = False
        self._wake.set()
        self._thread.join(timeout)

    # --- worker thread -----------------------------------------------------------------------------
    def _run(self) -> None:
        failures = {"write": 0, "read": 0, "command": 0}     # consecutive failures per kind of transaction
        since_read = 0
        stage = "command"
        while self._running:
            self._wake.wait(self.stale_timeout)
            self._wake.clear()
            try:
                stage = "command"
                while self._commands:
                    kind, arg, done = self._commands[0]
                    try:
                        self._do(kind, arg)
                    finally:
                        self._commands.popleft()
                        done.set()
                with self._lock:
                    slot, self._slot = self._slot, None
                failures["command"] = 0
                if slot is not None:
                    stage = "write"
                    self._write(*slot)
                    failures["write"] = 0
                    since_read += 1
                    if since_read >= self.state_every:
                        since_read = 0
                        stage = "read"
                        self._read()
                        failures["read"] = 0
                elif self._running and not self.resting and time.perf_counter() - self._last_fresh > self.stale_timeout:
                    if not self.stale:
                        self.stale = True
                        self.stale_events += 1
            except (PortLost, HardwareError) as err:
                self.errors += 1
                self.fault = self.fault or err
            except BusError as err:
                self.errors += 1
                failures[stage] += 1
                if failures[stage] >= self.max_retries:
                    self.fault = self.fault or err

    def _do(self, kind: str, arg: object) -> None:
        if kind == "goals":
            self.bus.write_goals(arg.goals(self.figure))
        elif kind == "torque_on":
            self.bus.set_torque(arg or self.ids, True)
        elif kind == "torque_off":
            self.bus.set_torque(arg or self.ids, False)
        elif kind == "read":
            self._read()
        else:
            raise ValueError(f"unknown bus command {kind!r}")

    def _write(self, setpoint: SafeSetpoint, tick: int) -> None:
        sent = time.perf_counter()
        self.bus.write_goals(setpoint.goals(self.figure))
        self.writes += 1
        self._last_fresh = time.perf_counter()
        self.stale = False
        if self.on_written is not None:
            self.on_written(Written(tick, sent))

    def _read(self) -> None:
        states = self.bus.read_state(self.ids)
        self.states = states
        self.states_time = time.perf_counter()

