"""Cue validation benchmark: OSC dispatcher cost per datagram, and the perturbation bound's margin.

Run: python -m bench.cues   (about ten seconds on a 2-core VM)

1. µs per datagram through the real CueDispatcher (parse, type tags, rules, board), median of 5 runs of
   2,000 datagrams: an accepted tempo, a refused int64 tempo, an unknown address, a 200- and a 10,000-character name.
2. For each built-in system on the demo show's sampling: its x-extent, and whether 200 perturbations of
   +-k x the demo's bound (k = 1, 1.5, 2, 3) each followed by 300 points stay finite.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.stream import VariationStream
from chaoperform.errors import InputError
from chaoperform.live.cues.base import CueBoard
from chaoperform.live.cues.osc import CueDispatcher
from chaoperform.live.cues.rules import attractor_extent, rules_for
from chaoperform.show import load_show
from pythonosc.osc_message_builder import OscMessageBuilder

REPO = Path(__file__).resolve().parents[1]
RUNS, COUNT = 5, 2000


def _datagram(address: str, *arguments: tuple[object, str]) -> bytes:
    builder = OscMessageBuilder(address)
    for value, tag in arguments:
        builder.add_arg(value, tag)
    return builder.build().dgram


def dispatch_us(rules, data: bytes) -> float:
    times = []
    for _ in range(RUNS):
        board = CueBoard()
        dispatcher = CueDispatcher(board, rules)
        start = time.perf_counter()
        for i in range(COUNT):
            dispatcher.call_handlers_for_packet(data, ("127.0.0.1", 9))
            if i % 200 == 0:
                board.drain(10_000), board.drain_refusals(10_000)
        times.append((time.perf_counter() - start) / COUNT * 1e6)
    return statistics.median(times)


def stays_finite(system, bound: float, k: float) -> bool:
    stream = VariationStream(AttractorPartition(12, Sampling(system, {}, 0.01, 1000, 8)), 0.0)
    try:
        for i in range(200):
            stream.take(7)
            stream.perturb(k * bound * (1 if i % 2 else -1))
            stream.take(300)
    except InputError:        # the integrator reports a trajectory that diverged
        return False
    return True


def main() -> None:
    rules = rules_for(load_show(REPO / "shows" / "demo.toml"))
    cases = {
        "tempo 90 (f), accepted": _datagram("/chaoperform/tempo", (90.0, "f")),
        "tempo 90 (h, int64), refused": _datagram("/chaoperform/tempo", (90, "h")),
        "unknown address, refused": _datagram("/chaoperform/nope"),
        "piece of 200 characters, refused": _datagram("/chaoperform/piece", ("x" * 200, "s")),
        "piece of 10,000 characters, refused unparsed": _datagram("/chaoperform/piece", ("x" * 10_000, "s")),
    }
    print("| datagram | µs each (median of 5 x 2,000) |\n|---|---|")
    for name, data in cases.items():
        print(f"| {name} | {dispatch_us(rules, data):.1f} |")
    print(f"\nperturbation bound of shows/demo.toml: ±{rules.perturb_bound:.3f}")
    print("| system | x-extent | k=1 | k=1.5 | k=2 | k=3 |\n|---|---|---|---|---|---|")
    for name, system in rules.systems.items():
        extent = attractor_extent(system, {}, 0.01, 1000, 8)
        finite = ["finite" if stays_finite(system, rules.perturb_bound, k) else "diverged" for k in (1, 1.5, 2, 3)]
        print(f"| {name} | {extent:.2f} | " + " | ".join(finite) + " |")


if __name__ == "__main__":
    main()
