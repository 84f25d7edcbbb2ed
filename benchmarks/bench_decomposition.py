"""Timing of stages 3-5 (regions, boustrophedon decomposition, lanes) on a realistic map.

The map is synthetic so that the benchmark depends on no other stage: ~10
seeded smooth random polylines (total ~8 m, ~150 segments) in the 4.7 x 4.5 m
laboratory workspace, dilated by the paper's r = 0.236 m.

Run ``python benchmarks/bench_decomposition.py [--seeds 0 1 2] [--runs 5]``;
it prints one line per seed and writes
``benchmarks/results/decomposition-<date>.md`` with the machine it ran on.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import box

from doublecover.decomposition import decompose

L, W = 4.7, 4.5
R = 0.236


def synthetic_map(
    seed: int, n_branches: int = 10, total: float = 8.0, n_seg: int = 150
) -> list[np.ndarray]:
    """Seeded smooth random polylines: headings follow a Gaussian random walk."""
    rng = np.random.default_rng(seed)
    k = n_seg // n_branches
    step = total / n_branches / k
    lines = []
    for _ in range(n_branches):
        pts = [rng.uniform([0.3, 0.3], [L - 0.3, W - 0.3])]
        heading = rng.uniform(0.0, 2 * np.pi)
        for _ in range(k):
            heading += rng.normal(0.0, 0.3)
            q = pts[-1] + step * np.array([np.cos(heading), np.sin(heading)])
            pts.append(np.clip(q, [0.05, 0.05], [L - 0.05, W - 0.05]))
        lines.append(np.array(pts))
    return lines


def machine_info() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (
        f"- CPU: {cpu} ({os.cpu_count()} logical cores)\n"
        f"- OS: {platform.platform()}\n"
        f"- Python {platform.python_version()}, numpy {np.__version__}, "
        f"shapely {shapely.__version__} (GEOS {shapely.geos_version_string})"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args(argv)

    workspace = box(0.0, 0.0, L, W)
    rows = []
    for seed in args.seeds:
        lines = synthetic_map(seed)
        decompose(workspace, lines, r=R)  # warm-up (imports, GEOS caches)
        times = []
        for _ in range(args.runs):
            t = time.perf_counter()
            d = decompose(workspace, lines, r=R)
            times.append(time.perf_counter() - t)
        med = statistics.median(times)
        n_lanes = sum(len(c.lanes) for c in d.cells)
        holes = sum(len(p.interiors) for p in shapely.get_parts(d.free))
        row = (
            seed,
            sum(len(a) - 1 for a in lines),
            med,
            len(d.cells),
            d.n_reeb_vertices,
            d.cyclomatic_number(),
            holes,
            n_lanes,
        )
        rows.append(row)
        print(
            f"seed {seed}: {row[1]} segments, median {med * 1e3:.1f} ms over {args.runs} runs, "
            f"{row[3]} cells, {row[4]} Reeb vertices, cycles {row[5]} (holes {row[6]}), "
            f"{row[7]} lanes"
        )

    args.out.mkdir(parents=True, exist_ok=True)
    today = dt.date.today().isoformat()
    path = args.out / f"decomposition-{today}.md"
    lines_md = [
        f"# decompose() benchmark, {today}",
        "",
        f"Synthetic map: 10 smooth random branches, ~8 m, ~150 segments, workspace {L} x {W} m, "
        f"r = {R} m. Median of {args.runs} runs after one warm-up.",
        "",
        machine_info(),
        "",
        "| seed | segments | median time [ms] | cells | Reeb vertices | cycles | holes of A_w "
        "| lanes |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s, nseg, med, nc, nv, cyc, holes, nl in rows:
        lines_md.append(
            f"| {s} | {nseg} | {med * 1e3:.1f} | {nc} | {nv} | {cyc} | {holes} | {nl} |"
        )
    path.write_text("\n".join(lines_md) + "\n")
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
