"""The bus worker under bus faults: drop, corruption and a stalled bus, Dynamixel and Feetech.

A real motion (the CMU salsa lead, retargeted to the figure, played at twice its speed so it reaches the
servos' speed limits) is gated at 100 Hz and fed to a BusWorker on the real vendor SDK over the pty
emulator (in this process). Numbers come from the emulator's own record (chaoperform.buses.emulators.audit):
goal writes per second per servo, the largest step between two goal writes to one servo as a multiple of one
tick at max speed, steps beyond max speed x (elapsed + one tick), and the longest gap between two goal
writes; from the worker: lost state reads and a fault, if any.

    python -m bench.bus_faults            # every row, SECONDS each
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
from rich.console import Console
from rich.table import Table

from chaoperform.buses import open_bus
from chaoperform.buses.emulators.audit import GoalAudit, audit_goals
from chaoperform.buses.emulators.dynamixel import dynamixel_bus
from chaoperform.buses.emulators.feetech import feetech_bus
from chaoperform.buses.emulators.pty import EmulatedBus, Fault
from chaoperform.figure.definition import load_figure
from chaoperform.figure.gate import SafeSetpoint, SafetyGate
from chaoperform.figure.retarget import Retargeter
from chaoperform.live.busworker import BusWorker
from chaoperform.motion.io import load_motion
from tests.conftest import CMU_LEAD

RATE_HZ, SECONDS, SPEEDUP = 100.0, 10.0, 2.0
FIGURES = {"dynamixel": "marionette", "feetech": "tabletop"}
SETUP_TIMEOUT_MS = 200.0   # replies to the set-up exchanges (a loaded machine is slow); the show's reads are quick


@dataclass(frozen=True)
class Run:
    audit: GoalAudit
    worker: BusWorker


def emulator(figure) -> EmulatedBus:
    """An emulated bus with the figure's servos, standing at its safe pose."""
    servos = [(s.id, s.model) for s in figure.servos]
    emu = dynamixel_bus(servos) if figure.bus.kind == "dynamixel" else feetech_bus(servos)
    for servo_id, ticks in zip(figure.ids, figure.to_ticks(figure.safe_pose)):
        emu.move(int(servo_id), int(ticks))
    return emu


def gated_motion(gate: SafetyGate, seconds: float, rate_hz: float = RATE_HZ) -> list[SafeSetpoint]:
    """The salsa capture retargeted to the gate's figure, at SPEEDUP x, gated at rate_hz from gate.last."""
    motion = load_motion(CMU_LEAD)
    angles = Retargeter(gate.figure, motion.skeleton).retarget_motion(motion)
    source_t = np.arange(len(angles)) * motion.frame_time / SPEEDUP
    ticks = np.arange(1, int(seconds * rate_hz) + 1)
    times = ticks / rate_hz
    frames = np.stack([np.interp(times % source_t[-1], source_t, column) for column in angles.T], axis=1)
    return [gate.filter(frame, t)[0] for frame, t in zip(frames, times)]


def drive(figure, emu: EmulatedBus, seconds: float, faults: list[Fault] = (), *, stall_at: float | None = None,
          rate_hz: float = RATE_HZ) -> Run:
    """Arm the servos where they stand, then feed `seconds` of gated motion at rate_hz to a BusWorker, with
    `faults` armed once it runs (and a 150 ms stall `stall_at` s in); the audit covers the fed part."""
    gate = SafetyGate(figure, rate_hz=rate_hz)
    with open_bus(None, figure, port=emu.port, timeout_ms=SETUP_TIMEOUT_MS) as bus:
        bus.configure_protection(figure)
        present = bus.read_state([int(i) for i in figure.ids])
        start = gate.reset(figure.from_ticks(np.array([present[int(i)].position for i in figure.ids])), 0.0)
        setpoints = gated_motion(gate, seconds, rate_hz)
        worker = BusWorker(bus, figure, 5, 0.5, rate_hz=rate_hz)
        worker.start()
        worker.command("goals", start)
        worker.command("torque_on").wait(10.0)
        since = time.monotonic()
        for fault in faults:
            emu.inject(fault)
        feed(worker, setpoints, rate_hz, stall=(emu, stall_at) if stall_at is not None else None)
        worker.close()
        emu.clear_faults()
    return Run(audit_goals(emu.events, figure, 1.0 / rate_hz, since=since), worker)


def feed(worker: BusWorker, setpoints: list[SafeSetpoint], rate_hz: float, stall=None) -> None:
    """Submit one setpoint per tick on the tick grid (a late tick submits late, it does not catch up)."""
    t0 = time.perf_counter()
    for tick, setpoint in enumerate(setpoints, start=1):
        time.sleep(max(0.0, t0 + tick / rate_hz - time.perf_counter()))
        worker.submit(setpoint, tick)
        if stall is not None and tick == int(stall[1] * rate_hz):
            threading.Thread(target=stall[0].inject, args=(Fault("stall", None, 150.0),)).start()


def row(kind: str, label: str, faults: list[Fault], stall_at: float | None = None) -> list[str]:
    figure = load_figure(FIGURES[kind])
    with emulator(figure) as emu:
        run = drive(figure, emu, SECONDS, faults, stall_at=stall_at)
    a, w = run.audit, run.worker
    return [f"{kind} ({figure.name}, {len(figure)} servos)", label, f"{a.writes_per_s:.1f}", f"{a.max_tick_ratio:.2f}",
            str(a.over_bound), str(a.outside_limits), f"{a.longest_gap_s * 1000:.1f}",
            str(w.read_failures), type(w.fault).__name__ if w.fault else "-"]


def main() -> None:
    table = Table(title=f"BusWorker at {RATE_HZ:g} Hz for {SECONDS:g} s of gated salsa ({SPEEDUP:g}x), emulator record")
    for column in ("bus", "fault", "goal writes/s", "max step / tick at max speed", "steps over bound",
                   "goals outside limits", "longest write gap ms", "reads lost", "fault"):
        table.add_column(column, justify="right")
    for kind in FIGURES:
        for label, faults in (("none", []), ("drop 1 %", [Fault("drop", None, 0.01)]),
                              ("drop 5 %", [Fault("drop", None, 0.05)]),
                              ("corrupt 1 %", [Fault("corrupt", None, 0.01)]),
                              ("corrupt 5 %", [Fault("corrupt", None, 0.05)])):
            table.add_row(*row(kind, label, faults))
        table.add_row(*row(kind, "150 ms stall at 5 s", [], stall_at=5.0))
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
