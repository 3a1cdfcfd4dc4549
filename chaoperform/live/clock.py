"""The control-rate clock: absolute deadlines on perf_counter_ns, a short busy-wait tail, lateness statistics.

Tick k is due at t0 + k·P. The loop sleeps to (deadline - spin) and spins the rest, so a tick starts within
microseconds of its deadline on a quiet machine. A tick that is more than one period late is not replayed:
the pacer skips to the next future deadline (counting the skipped ones as missed) and the caller computes
its setpoint from the actual time, so nothing jumps. `make_realtime()` asks for SCHED_FIFO and freezes the
garbage collector's heap where permitted and quietly reports what it got.
"""

from __future__ import annotations

import gc
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

RT_PRIORITY = 50
SWITCH_INTERVAL_S = 2e-4   # hand the GIL over fast so the control thread never waits for a worker


@dataclass(frozen=True)
class Realtime:
    fifo: bool
    gc_frozen: bool
    note: str


def make_realtime(enabled: bool = True) -> Realtime:
    """SCHED_FIFO for the calling thread and gc.freeze(), where permitted; never raises."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    if not enabled:
        return Realtime(False, False, "real-time scheduling off (show setting)")
    gc.collect()
    gc.freeze()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
    except (AttributeError, OSError) as err:
        return Realtime(False, True, f"SCHED_FIFO not permitted ({getattr(err, 'strerror', err)}): normal scheduling")
    return Realtime(True, True, f"SCHED_FIFO priority {RT_PRIORITY}")


def promote_threads(threads, priority: int = RT_PRIORITY - 10) -> int:
    """SCHED_FIFO (below the control loop) for helper threads that hold the GIL now and then.

    A normal-priority thread preempted by the OS while it holds the GIL would stall the control loop for a
    whole scheduler slice; these threads only ever block on queues, so FIFO cannot starve the machine.
    Returns how many were promoted.
    """
    promoted = 0
    for thread in threads:
        if thread is None or thread.native_id is None:
            continue
        try:
            os.sched_setscheduler(thread.native_id, os.SCHED_FIFO, os.sched_param(priority))
            promoted += 1
        except (AttributeError, OSError):
            pass
    return promoted


def leave_realtime() -> None:
    """Back to normal scheduling for the calling thread (before slow shutdown work)."""
    try:
        if os.sched_getscheduler(0) == os.SCHED_FIFO:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    gc.unfreeze()


class Pacer:
    """Absolute-deadline pacing at `rate_hz` with a busy-wait tail of `spin_us` microseconds."""

    def __init__(self, rate_hz: float, spin_us: float = 200.0, capacity: int = 1 << 16) -> None:
        self.period_ns = round(1e9 / rate_hz)
        self.spin_ns = round(spin_us * 1e3)
        self.lateness_ns = np.zeros(capacity, dtype=np.int64)   # ring of the most recent ticks
        self.ticks = 0
        self.missed = 0
        self.max_ns = 0
        self.last_late_ns = 0
        self.t0_ns = 0
        self.phase_ns = 0
        self.k = 0

    def start(self, now_ns: int | None = None) -> int:
        """Anchor tick 0 at now (returns it)."""
        self.t0_ns = time.perf_counter_ns() if now_ns is None else now_ns
        self.k = 0
        return self.t0_ns

    @property
    def next_deadline_ns(self) -> int:
        return self.t0_ns + self.phase_ns + self.k * self.period_ns

    def align(self, anchor_ns: int) -> None:
        """Shift the tick grid (not the time origin) so that `anchor_ns` falls on a tick: nodes of an ensemble
        sample their parts at the same show-clock instants. The tick under way moves by less than a period."""
        self.phase_ns = (anchor_ns - self.t0_ns) % self.period_ns

    def wait(self) -> int:
        """Block until the next deadline; return the actual start time (ns) of the tick."""
        deadline = self.next_deadline_ns
        now = time.perf_counter_ns()
        remaining = deadline - now - self.spin_ns
        if remaining > 0:
            time.sleep(remaining * 1e-9)
        while (now := time.perf_counter_ns()) < deadline:
            pass
        late = now - deadline
        if late >= self.period_ns:                 # overran: skip the deadlines already gone
            skipped = int(late // self.period_ns)
            self.missed += skipped
            self.k += skipped
        self.lateness_ns[self.ticks % len(self.lateness_ns)] = late
        self.max_ns = max(self.max_ns, late)
        self.last_late_ns = late
        self.ticks += 1
        self.k += 1
        return now

    def stats(self, window: int | None = None) -> dict[str, float]:
        """Lateness (tick start - deadline) in µs over the recorded ticks (or the last `window`), and missed."""
        n = min(self.ticks, len(self.lateness_ns), window or len(self.lateness_ns))
        out = {"ticks": self.ticks, "missed": self.missed, "p50_us": 0.0, "p99_us": 0.0, "max_us": self.max_ns / 1e3}
        if n:
            end = self.ticks % len(self.lateness_ns)
            idx = np.arange(end - n, end) % len(self.lateness_ns)
            sample = self.lateness_ns[idx] / 1e3
            out["p50_us"], out["p99_us"] = (float(v) for v in np.percentile(sample, [50, 99]))
        return out
