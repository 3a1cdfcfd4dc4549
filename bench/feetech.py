"""Feetech bus at show rate: 20 STS3215 servos on the emulated pty bus, 100 Hz ticks for 5 s.

Every tick one SYNC_WRITE of the goals, every 4th tick one SYNC_READ of the state block (10 bytes per servo).
The emulator runs in its own process (`chaoperform emulate feetech`), as a servo chain would. Reports each
transaction's time against the wire time of its bytes at 1 Mbps (10 bits per byte; the pty has no baud rate,
so the difference is the driver's and the emulator's overhead), and the CPU the bus owner thread used.

    python -m bench.feetech
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from chaoperform.buses.feetech import FeetechBus

SERVOS, RATE_HZ, SECONDS, READ_EVERY, BAUD = 20, 100.0, 5.0, 4, 1_000_000


def wire_ms(n_bytes: int) -> float:
    return n_bytes * 10 / BAUD * 1000


def run(port: str, ids: list[int]) -> tuple[list[float], list[float], float, float]:
    """The show loop: (sync write times, sync read times, elapsed s, owner-thread CPU s)."""
    writes, reads = [], []
    with FeetechBus(port, BAUD) as bus:
        bus.set_torque(ids, True)
        busy0, start = bus._owner.busy_s, time.monotonic()
        for tick in range(int(SECONDS * RATE_HZ)):
            phase = 2 * math.pi * tick / RATE_HZ
            goals = {i: 2048 + int(400 * math.sin(phase + i)) for i in ids}
            t0 = time.perf_counter()
            bus.write_goals(goals)
            writes.append(time.perf_counter() - t0)
            if tick % READ_EVERY == 0:
                t0 = time.perf_counter()
                bus.read_state(ids)
                reads.append(time.perf_counter() - t0)
            next_tick = start + (tick + 1) / RATE_HZ
            time.sleep(max(0.0, next_tick - time.monotonic()))
        return writes, reads, time.monotonic() - start, bus._owner.busy_s - busy0


def main() -> None:
    ids = list(range(1, SERVOS + 1))
    write_bytes = 8 + 3 * SERVOS                    # FF FF FE LEN 83 ADDR 2 (id lo hi)... CHK
    read_bytes = (8 + SERVOS) + SERVOS * (6 + 10)   # request + one 10-byte status per servo
    emulator = subprocess.Popen([sys.executable, "-m", "chaoperform", "emulate", "feetech", "--ids", f"1-{SERVOS}"],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    port = emulator.stdout.readline().strip()
    try:
        writes, reads, elapsed, busy = run(port, ids)
    finally:
        emulator.terminate()
        emulator.wait(5)

    table = Table(title=f"Feetech, {SERVOS} x STS3215 on the emulated bus, {RATE_HZ:g} Hz for {SECONDS:g} s")
    for column in ("transaction", "bytes", "wire ms @1M", "median ms", "p99 ms", "median / wire"):
        table.add_column(column, justify="right")
    for name, samples, n_bytes in (("sync write goals", writes, write_bytes), ("sync read state", reads, read_bytes)):
        ms = np.array(samples) * 1000
        table.add_row(name, str(n_bytes), f"{wire_ms(n_bytes):.2f}", f"{np.median(ms):.2f}",
                      f"{np.percentile(ms, 99):.2f}", f"{np.median(ms) / wire_ms(n_bytes):.2f}")
    console = Console()
    console.print(table)
    console.print(f"bus owner thread: {100 * busy / elapsed:.1f} % of one core at {RATE_HZ:g} Hz")


if __name__ == "__main__":
    main()
