"""Ensembles on this machine: unison skew on emulated buses, stop propagation and CPU for 3 and 10 figures.

Skew: a lead and a unison marionette, each on its own emulated Dynamixel bus (`chaoperform emulate`, its own
process), two `node` processes and a `conduct`; the skew of every moving 1 s window is taken from the
emulators' own records (chaoperform.ensemble.sync). Stop and CPU: `chaoperform perform` of an ensemble of N
simulated marionettes (one node process each), stopped by SIGINT to the conductor; stop propagation is the
conductor's send time to each node's stop request, CPU each process's own. Real-time scheduling is off in
these shows: N node processes at SCHED_FIFO on two cores would starve the emulators and each other.

Run: python -m bench.ensemble [--seconds 20]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from chaoperform.ensemble.local import free_tcp_port
from chaoperform.ensemble.sync import goal_frames, skews
from chaoperform.figure.definition import load_figure
from chaoperform.live.log import read_records

REPO = Path(__file__).resolve().parent.parent
PIECE = (REPO / "shows" / "pieces" / "port_de_bras.poses.json").as_posix()
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def show(names: list[str], backend: str, ports: dict[str, str] | None = None) -> str:
    figures = "".join(f'\n[[figure]]\nname = "{n}"\nbackend = "{backend}"\n'
                      + (f'port = "{ports[n]}"\n' if ports else "") + ("" if i == 0 else f'unison = "{names[0]}"\n')
                      for i, n in enumerate(names))
    return f"""[show]
title = "bench"
duration = "endless"
preview = false
[pieces.p]
source = "{PIECE}"
keyframes = "all"
smoothing = "none"
[variation]
perturbation = 0.001
[tempo]
keyframes_per_minute = 120
range = [20.0, 160.0]
[control]
realtime = false
[osc]
enabled = false
[ensemble]
key = "bench"
join_timeout = 120.0
{figures}"""


def wait_for(predicate, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError("timed out")
        time.sleep(0.1)


def started(log: Path) -> bool:
    return log.exists() and any(r.get("type") == "start" for r in read_records(log))


def skew_run(folder: Path, seconds: float) -> np.ndarray:
    names = ["lead", "unison"]
    records = {n: folder / f"{n}.emulator.jsonl" for n in names}
    emulators = {n: subprocess.Popen([sys.executable, "-m", "chaoperform", "emulate", "dynamixel", "--figure",
                                      "marionette", "--record", str(records[n])], env=ENV, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True) for n in names}
    ports = {n: e.stdout.readline().strip() for n, e in emulators.items()}
    path = folder / "skew.toml"
    path.write_text(show(names, "dynamixel", ports))
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    log = folder / "skew.conductor.jsonl"
    nodes = [subprocess.Popen([sys.executable, "-m", "chaoperform", "node", "--name", n, "--connect", endpoint,
                               "--log", str(folder / f"skew.{n}.jsonl")], env=ENV, cwd=folder,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for n in names]
    conductor = subprocess.Popen([sys.executable, "-m", "chaoperform", "conduct", str(path), "--listen", endpoint,
                                  "--log", str(log)], env=ENV, cwd=folder, stdout=subprocess.DEVNULL)
    wait_for(lambda: started(log), 180)
    time.sleep(seconds)
    conductor.send_signal(signal.SIGINT)
    for p in (conductor, *nodes):
        p.wait(120)
    for e in emulators.values():
        e.terminate()
        e.wait(30)
    figure = load_figure("marionette")
    ids = [int(i) for i in figure.ids]
    frames = {n: (lambda t, q: (t, figure.from_ticks(q)))(*goal_frames(records[n], ids)) for n in names}
    start = next(r["start_ns"] for r in read_records(log) if r["type"] == "start") * 1e-9
    stop = next(r["sent_ns"] for r in read_records(log) if r["type"] == "stop") * 1e-9
    return skews(frames["lead"], frames["unison"], span=(start + 0.5, stop))


def stop_and_cpu(folder: Path, n: int, seconds: float) -> dict[str, float]:
    names = [f"m{i}" for i in range(n)]
    path = folder / f"cpu{n}.toml"
    path.write_text(show(names, "sim"))
    log = folder / f"cpu{n}.conductor.jsonl"
    perform = subprocess.Popen([sys.executable, "-m", "chaoperform", "perform", str(path), "--log", str(log)],
                               env=ENV, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_for(lambda: started(log), 300)
    time.sleep(seconds)
    perform.send_signal(signal.SIGINT)
    perform.wait(300)
    conductor = read_records(log)
    sent = next(r["sent_ns"] for r in conductor if r["type"] == "stop") * 1e-9
    summary = next(r for r in conductor if r["type"] == "summary")
    delays, cpu, late = [], [], []
    for name in names:
        records = read_records(folder / "out" / f"cpu{n}.{name}.log.jsonl")
        t0 = next(r["monotonic_t0"] for r in records if r.get("event") == "clock")
        asked = next(r["t"] for r in records if r.get("event") == "stop_requested")
        delays.append((t0 + asked - sent) * 100.0)                  # control periods at 100 Hz
        node = next(r for r in records if r["type"] == "summary")
        cpu.append(node["cpu_fraction"] * 100)
        late.append(node["lateness"]["p99_us"])
    return {"stop_max_periods": max(delays), "stop_p50_periods": float(np.median(delays)),
            "conductor_cpu_pct": 100 * summary["cpu_s"] / summary["wall_s"], "node_cpu_pct": float(np.mean(cpu)),
            "node_p99_us": float(np.median(late))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        found = np.abs(skew_run(folder, args.seconds)) * 1e3
        print(f"unison skew over {len(found)} moving 1 s windows (emulator timestamps): "
              f"p50 {np.percentile(found, 50):.2f} ms, p99 {np.percentile(found, 99):.2f} ms, max {found.max():.2f} ms")
        print("| figures | stop reaches nodes (periods, p50 / max) | conductor CPU | node CPU (mean) | node tick p99 |")
        print("|---|---|---|---|---|")
        for n in (3, 10):
            r = stop_and_cpu(folder, n, args.seconds)
            print(f"| {n} | {r['stop_p50_periods']:.2f} / {r['stop_max_periods']:.2f} | {r['conductor_cpu_pct']:.1f} % "
                  f"| {r['node_cpu_pct']:.1f} % | {r['node_p99_us']:.0f} µs |", flush=True)


if __name__ == "__main__":
    main()
