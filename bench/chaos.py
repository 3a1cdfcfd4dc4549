"""Variation engine benchmark: tiling + variation (KD-tree vs O(N²)), growth, stream, ensemble, whole `vary`.

Run: python -m bench.chaos   (about a minute and a half on a 2-core VM; best of 2-3 repeats)
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.partition import AttractorPartition, displaced
from chaoperform.chaos.stream import VariationStream
from chaoperform.chaos.systems import get_system

REPO = Path(__file__).resolve().parents[1]
SALSA = REPO / "data" / "cmu_salsa" / "60_02_scaled.bvh"
PAPER = {1000: (18.0, 30.2), 9000: (156.2, 2324.2)}  # s with / without KD-tree, HP 9000/735 (1998)
SKIP = 10
EPS = 1e-3


clock = time.process_time  # CPU seconds: steady on a shared VM; on an idle one wall time is the same


def best_of(repeats: int, work: Callable[[], object]) -> float:
    times = []
    for _ in range(repeats):
        t = clock()
        work()
        times.append(clock() - t)
    return min(times)


def child_cpu(command: list[str]) -> float:
    """CPU seconds (user + system) of one run of ``command`` as a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(command, check=True, capture_output=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def brute_cells(generators: np.ndarray, points: np.ndarray, chunk: int = 512) -> np.ndarray:
    """Nearest generator of every point by computing all N distances: O(N) per point."""
    g2 = (generators ** 2).sum(1)
    out = np.empty(len(points), dtype=np.int64)
    for i in range(0, len(points), chunk):
        p = points[i:i + chunk]
        out[i:i + chunk] = np.argmin(g2[None, :] - 2.0 * p @ generators.T, axis=1)
    return out


def tiling_and_variation(n: int, brute: bool) -> tuple[float, float]:
    """(total seconds, of which cell lookup) for partition + an N-posture variation."""
    sampling = Sampling(get_system("lorenz"), skip=SKIP)
    t0 = clock()
    partition = AttractorPartition(n, sampling)
    points, _ = sampling.points(sampling.start(displaced(partition.x0, EPS)), n)
    t1 = clock()
    cells = brute_cells(partition.generators, points) if brute else partition.cells(points)
    t2 = clock()
    assert cells.shape == (n,)
    return t2 - t0, t2 - t1


def stream_us(n: int = 20_000, skip: int = SKIP) -> float:
    partition = AttractorPartition(1000, Sampling(get_system("lorenz"), skip=skip))

    def pull() -> None:
        stream = VariationStream(partition, EPS)
        for _ in range(n):
            next(stream)

    return best_of(3, pull) / n * 1e6


def ensemble_s(members: int = 100, n: int = 9000, skip: int = SKIP) -> float:
    partition = AttractorPartition(n, Sampling(get_system("lorenz"), skip=skip))
    stream = VariationStream(partition)
    perturbations = list(np.geomspace(1e-10, 1e-1, members))
    return best_of(2, lambda: stream.ensemble(perturbations, n))


PLAIN = '''
import json, sys, numpy as np
from scipy.spatial import cKDTree
src, out_json, out_bvh, skip = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
lines = open(src).read().splitlines()
m = next(i for i, l in enumerate(lines) if l.strip().startswith("Frame Time"))
header, rows = lines[:m + 1], np.array([l.split() for l in lines[m + 1:] if l.strip()], dtype=float)
n, h, sigma, r, b = len(rows), 0.01, 10.0, 28.0, 8.0 / 3.0
def f(s):
    x, y, z = s[:, 0], s[:, 1], s[:, 2]
    return np.stack([sigma * (y - x), x * (r - z) - y, x * y - b * z], axis=1)
def rk4(s, steps):
    for _ in range(steps):
        k1 = f(s); k2 = f(s + h / 2 * k1); k3 = f(s + h / 2 * k2); k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * (k2 + k3) + k4)
    return s
s = rk4(np.array([[1.0, 1.0, 1.0], [1.0 + 1e-3, 1.0, 1.0]]), 1000)
pts = np.empty((n, 2, 3))
for i in range(n):
    s = rk4(s, skip + 1); pts[i] = s
cells = cKDTree(pts[:, 0]).query(pts[:, 1])[1]
a = np.array([[1.0, 1.0, 1.0], [1.0 + 1e-8, 1.0, 1.0]]); a = rk4(a, 1000); total = 0.0
for _ in range(4000):  # Benettin, 400 time units, as vary records it
    a = rk4(a, 10); d = np.linalg.norm(a[1] - a[0]); total += np.log(d / 1e-8); a[1] = a[0] + (a[1] - a[0]) * 1e-8 / d
json.dump({"postures": [{"source_index": int(c)} for c in cells], "lyapunov": total / 400}, open(out_json, "w"))
with open(out_bvh, "w") as fh:
    fh.write("\\n".join(header) + "\\n"); np.savetxt(fh, rows[cells], fmt="%.9g")
'''


def nine_thousand_frames(folder: Path) -> Path:
    """The salsa piece played forwards, backwards, forwards... to 9000 frames."""
    from chaoperform.motion.bvh import write_bvh
    from chaoperform.motion.io import load_motion

    motion = load_motion(SALSA)
    there_and_back = np.concatenate([np.arange(len(motion)), np.arange(len(motion))[::-1]])
    path = folder / "salsa_9000.bvh"
    write_bvh(motion.select(np.resize(there_and_back, 9000)), path)
    return path


def whole_process() -> tuple[float, float]:
    """Seconds for `chaoperform vary` and for the plain script, each as a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        source = nine_thousand_frames(folder)
        (folder / "plain.py").write_text(textwrap.dedent(PLAIN))
        ours = [sys.executable, "-m", "chaoperform", "vary", str(source), "--keyframes", "all", "--perturb",
                str(EPS), "--skip", str(SKIP), "--out", str(folder / "a.json"), "--bvh", str(folder / "a.bvh")]
        plain = [sys.executable, str(folder / "plain.py"), str(source), str(folder / "b.json"),
                 str(folder / "b.bvh"), str(SKIP)]
        times = [min(child_cpu(cmd) for _ in range(2)) for cmd in (ours, plain)]
        a, b = ([p["source_index"] for p in json.loads((folder / f).read_text())["postures"]] for f in ("a.json", "b.json"))
        assert a == b, "vary and the plain script disagree"
        return times[0], times[1]


def main() -> None:
    print(f"Lorenz, h = 0.01, transient 1000 steps, skip {SKIP}, variation from x0 + ({EPS}, 0, 0); CPU seconds\n")
    print("tiling + variation of N postures (s)          this machine            paper, HP 9000/735")
    print(f"{'N':>6} {'KD-tree':>10} {'(lookup)':>10} {'O(N²)':>10} {'(lookup)':>10} {'KD':>10} {'no KD':>10}")
    growth = {}
    for n in (1000, 2000, 4000, 9000, 18000):
        kd = min((tiling_and_variation(n, False) for _ in range(3)), key=lambda t: t[0])
        brute = min((tiling_and_variation(n, True) for _ in range(2)), key=lambda t: t[0])
        paper = PAPER.get(n, ("", ""))
        growth[n] = (kd, brute)
        print(f"{n:>6} {kd[0]:>10.3f} {kd[1]:>10.4f} {brute[0]:>10.3f} {brute[1]:>10.4f} "
              f"{paper[0]!s:>10} {paper[1]!s:>10}")
    (t1, l1), (b1, bl1) = growth[1000]
    (t9, l9), (b9, bl9) = growth[9000]
    ratio = 9 * math.log(9000) / math.log(1000)
    print(f"\ngrowth 1000 -> 9000: total x{t9 / t1:.1f}, KD lookup x{l9 / l1:.1f}, O(N²) lookup x{bl9 / bl1:.1f} "
          f"(N log N predicts x{ratio:.1f}, N² x81; paper: x{156.2 / 18:.1f} and x{2324.2 / 30.2:.1f})")
    print(f"\nstream, one posture per next(): {stream_us(skip=SKIP):.1f} µs at skip {SKIP}, "
          f"{stream_us(skip=8):.1f} µs at skip 8 (goal <= 50 µs)")
    print(f"ensemble of 100 variations x 9000 postures: {ensemble_s(skip=SKIP):.2f} s at skip {SKIP}, "
          f"{ensemble_s(skip=8):.2f} s at skip 8 (goal <= 5 s)")
    ours, plain = whole_process()
    print(f"\nwhole process on a 9000-frame BVH, --keyframes all, record + BVH: chaoperform vary {ours:.2f} s, "
          f"plain NumPy/SciPy script {plain:.2f} s (same indices)")


if __name__ == "__main__":
    main()
