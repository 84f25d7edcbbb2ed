"""Crack stage timings: image -> crack network and network -> G_c.

Run ``python benchmarks/bench_cracks.py``: prints the cold first call (a fresh
process, so imports and numba JIT are included) and the median of 5 warm calls
for the density-100 uniform PNG and a density-100 Gaussian .mat map, and
writes ``benchmarks/results/cracks-<date>.md``.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
MAPS = ["uniform/myCrack8_100_1.png", "gaussian/Gaussian1/myCrackGauss_s10_100.mat"]

_COLD = """
import json, sys, time
t0 = time.perf_counter()
from doublecover.cracks import build_crack_graph, load_crack_map
t1 = time.perf_counter()
net, ws = load_crack_map(sys.argv[1])
t2 = time.perf_counter()
g = build_crack_graph(net, a=0.069, kappa_max=8.0)
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "load": t2 - t1, "graph": t3 - t2}))
"""


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> int:
    from conftest import shared_dir
    from doublecover.cracks import build_crack_graph, load_crack_map

    base = shared_dir()
    if base is None:
        print("shared crack maps not found; set DOUBLECOVER_SHARED")
        return 1
    rows = []
    for rel in MAPS:
        path = base / "data" / "crackmaps" / rel
        cold = json.loads(subprocess.run([sys.executable, "-c", _COLD, str(path)], check=True,
                                         capture_output=True, text=True).stdout)
        load_t, graph_t = [], []
        for _ in range(5):
            t = time.perf_counter()
            net, _ = load_crack_map(path)
            load_t.append(time.perf_counter() - t)
            t = time.perf_counter()
            g = build_crack_graph(net, a=0.069, kappa_max=8.0)
            graph_t.append(time.perf_counter() - t)
        rows.append((rel, cold, statistics.median(load_t), statistics.median(graph_t),
                     net.length, len(g.branches), len(g.edges), len(g.curvature_violations)))
        print(f"{rel}: cold import {cold['import']:.2f} s + load {cold['load']:.2f} s, "
              f"graph {cold['graph']:.2f} s | warm load {rows[-1][2]:.2f} s, "
              f"graph {rows[-1][3]:.2f} s | L = {net.length:.2f} m, {len(g.branches)} "
              f"branches, {len(g.edges)} edges")
    lines = [
        f"# Crack stage benchmark, {dt.date.today().isoformat()}", "",
        f"- machine: {os.cpu_count()} CPUs (nproc), {cpu_model()}",
        f"- python {platform.python_version()}, {platform.platform()}",
        "- maps fitted uniformly into the paper's 4.7 x 4.5 m site (1.54 mm/px), a = 6.9 cm, "
        "kappa_max = 8 1/m", "- cold = first call in a fresh process (imports, numba JIT / cache "
        "load); warm = median of 5", "",
        "| map | cold import [s] | cold load [s] | cold graph [s] | warm load [s] | "
        "warm graph [s] | length [m] | branches | edges | curvature violations |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for rel, cold, lw, gw, length, nb, ne, nv in rows:
        lines.append(f"| {rel} | {cold['import']:.2f} | {cold['load']:.2f} | {cold['graph']:.2f} "
                     f"| {lw:.2f} | {gw:.2f} | {length:.2f} | {nb} | {ne} | {nv} |")
    out = ROOT / "benchmarks" / "results" / f"cracks-{dt.date.today().isoformat()}.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
