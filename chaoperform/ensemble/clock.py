"""The show clock: the conductor's monotonic clock, estimated on each node NTP-style over Zenoh queries.

The conductor answers a query carrying the node's send time t0 with its receive and send times t1, t2; the
node reads t3 on arrival. offset = ((t1 - t0) + (t2 - t3)) / 2 is conductor minus node, with an error of at
most half the round trip (t3 - t0) - (t2 - t1). Of each round of exchanges the lowest-round-trip sample is
kept, and the estimate is the median of the last rounds' samples, re-estimated during the show.
All clocks are time.perf_counter_ns (CLOCK_MONOTONIC on Linux, shared by the processes of one machine).
"""

from __future__ import annotations

import struct
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

STAMP = struct.Struct("<q")
REPLY = struct.Struct("<qqq")


def serve_clock(session, key: str):
    """Declare the conductor's clock queryable on `key` (keep the returned object alive)."""
    import zenoh

    def answer(query) -> None:
        t1 = time.perf_counter_ns()
        payload = query.payload.to_bytes() if query.payload is not None else b""
        if len(payload) != STAMP.size:
            return
        (t0,) = STAMP.unpack(payload)
        query.reply(query.key_expr, zenoh.ZBytes(REPLY.pack(t0, t1, time.perf_counter_ns())))

    return session.declare_queryable(key, answer)


@dataclass(frozen=True)
class Sample:
    offset_ns: float
    rtt_ns: int


class ClockEstimate:
    """Conductor-minus-node offset, kept fresh by a background thread (`start`) or by `round()` calls."""

    def __init__(self, session, key: str, exchanges: int = 8, keep_rounds: int = 9, timeout: float = 1.0) -> None:
        self.querier = session.declare_querier(key, timeout=timeout)
        self.exchanges = exchanges
        self.rounds: deque[Sample] = deque(maxlen=keep_rounds)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def exchange(self) -> Sample | None:
        t0 = time.perf_counter_ns()
        try:
            replies = self.querier.get(payload=STAMP.pack(t0))
            reply = replies.recv()
        except Exception:  # noqa: BLE001 - no conductor answering: no sample this time
            return None
        t3 = time.perf_counter_ns()
        if reply.ok is None:
            return None
        data = reply.ok.payload.to_bytes()
        if len(data) != REPLY.size:
            return None
        echo, t1, t2 = REPLY.unpack(data)
        if echo != t0:
            return None
        return Sample(((t1 - t0) + (t2 - t3)) / 2, (t3 - t0) - (t2 - t1))

    def round(self) -> Sample | None:
        """One round of exchanges; keeps and returns its lowest-round-trip sample."""
        samples = [s for s in (self.exchange() for _ in range(self.exchanges)) if s is not None]
        if not samples:
            return None
        best = min(samples, key=lambda s: s.rtt_ns)
        with self._lock:
            self.rounds.append(best)
        return best

    @property
    def ready(self) -> bool:
        return bool(self.rounds)

    @property
    def offset_ns(self) -> float:
        with self._lock:
            if not self.rounds:
                raise RuntimeError("no clock sample yet")
            return float(np.median([s.offset_ns for s in self.rounds]))

    @property
    def error_bound_ns(self) -> float:
        with self._lock:
            return min((s.rtt_ns for s in self.rounds), default=0) / 2

    def to_local(self, conductor_ns: int) -> int:
        return int(round(conductor_ns - self.offset_ns))

    def to_conductor(self, local_ns: int) -> int:
        return int(round(local_ns + self.offset_ns))

    def start(self, every_s: float = 1.0) -> None:
        """Re-estimate every `every_s` seconds in a daemon thread."""
        def run() -> None:
            while not self._stop.wait(every_s):
                self.round()
        self._thread = threading.Thread(target=run, name="show-clock", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.querier.undeclare()
