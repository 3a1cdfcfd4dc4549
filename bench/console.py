"""Console cost benchmark: tick lateness of the demo show at 100 Hz with and without two browsers' worth of
WebSocket clients attached to `perform --console`, alternating runs, numbers from each show's own log summary.

Each client reads every state message the console sends (10 a second, the figure pose and servo grid
included), as a browser tab does. The show runs on the simulated marionette, so only the console and the
show share the machine.

    python -m bench.console                  # 2 rounds of 20 s each way
    python -m bench.console --seconds 5 --rounds 1
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from rich.console import Console
from rich.table import Table
from websockets.sync.client import connect

from chaoperform.live.log import read_records

REPO = Path(__file__).resolve().parents[1]


def reader(url: str, counts: list[int], slot: int, done: threading.Event) -> None:
    """One client: read every message until the show ends the connection."""
    with connect(url.replace("http://", "ws://").split("#")[0] + "ws", max_size=2**24) as ws:
        while not done.is_set():
            try:
                message = json.loads(ws.recv(timeout=5))
            except Exception:          # noqa: BLE001 - the show ended: the console closed the socket
                return
            counts[slot] += message.get("type") == "state"


def run_show(seconds: float, clients: int, folder: Path) -> dict:
    """One show; returns its summary plus the state messages each client received."""
    log = folder / f"show-{clients}-{len(list(folder.iterdir()))}.jsonl"
    args = [sys.executable, "-m", "chaoperform", "perform", "shows/demo.toml", "--duration", str(seconds),
            "--no-osc", "--no-preview", "--log", str(log)] + (["--console", "127.0.0.1:0"] if clients else [])
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    counts, threads, done = [0] * clients, [], threading.Event()
    for line in proc.stdout:
        found = re.search(r"console: (\S+)", line)
        if found:
            threads = [threading.Thread(target=reader, args=(found.group(1), counts, i, done), daemon=True)
                       for i in range(clients)]
            for t in threads:
                t.start()
            break
    proc.communicate(timeout=seconds + 120)
    done.set()
    for t in threads:
        t.join(10)
    summary = next(r for r in read_records(log) if r["type"] == "summary")
    return {**summary["lateness"], "cpu": summary["cpu_fraction"], "messages": counts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="performance per show (s)")
    parser.add_argument("--rounds", type=int, default=2, help="pairs of runs (without, with two clients)")
    args = parser.parse_args()
    table = Table(title=f"demo show, {args.seconds:g} s at 100 Hz, sim back end")
    for column in ("clients", "ticks", "p50 µs", "p99 µs", "max µs", "missed", "cpu", "state msgs per client"):
        table.add_column(column, justify="right")
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for clients in (0, 2):
                r = run_show(args.seconds, clients, Path(tmp))
                table.add_row(str(clients), str(r["ticks"]), f"{r['p50_us']:.1f}", f"{r['p99_us']:.1f}",
                              f"{r['max_us']:.0f}", str(r["missed"]), f"{r['cpu']:.0%}",
                              ", ".join(map(str, r["messages"])) or "-")
    Console().print(table)


if __name__ == "__main__":
    main()
