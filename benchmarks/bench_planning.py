"""Per-stage planning time on the real 100-density maps (issue 2 acceptance).

Targets on this 2-core machine: planning after the map is loaded <= 1 s
median, image -> crack network <= 3 s.  Prints the figures and writes
``benchmarks/results/planning-<date>.md``.

    python benchmarks/bench_planning.py [--planner g-mscc] [--repeats 5]
"""

from __future__ import annotations

import argparse
import datetime as dt
from pathlib import Path

from doublecover.bench import bench_planning, machine_info
from doublecover.bench.data import crackmaps_dir

MAPS = ["uniform/myCrack8_100_1.png", "uniform/myCrack8_100_2.png",
        "gaussian/Gaussian1/myCrackGauss_s10_100.mat",
        "gaussian/Gaussian2/myCrackGauss_s20_100.mat"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--planner", default="g-mscc")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    root = crackmaps_dir()
    rows = []
    for name in MAPS:
        res = bench_planning(root / name, n_robots=3, planner=args.planner, repeats=args.repeats)
        med, cold = res["median_s"], res["cold_s"]
        rows.append((name, med, cold))
        print(f"{name}: extract {med['extract']:.3f} s (cold {cold['extract']:.3f}), "
              f"after load {med['after_load']:.3f} s (cold {cold['after_load']:.3f}); stages "
              + ", ".join(f"{k} {v:.3f}" for k, v in med.items()
                          if k not in ("extract", "after_load")))
    m = machine_info()
    today = dt.date.today().isoformat()
    lines = [f"# Planning time, {args.planner}, 3 robots ({today})", "",
             f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']} (host {m['host']}).",
             f"Median of {args.repeats} runs in one process; 'cold' is the first run (numba/skan "
             "kernels loaded from cache, imports warm).  Maps fitted uniformly into 4.7 m x 4.5 m.",
             "Targets: after load <= 1 s median; image -> crack network <= 3 s.", "",
             "| map | extract [s] | crack graph | decomposition | graphs | routing | "
             "after load (median) | after load (cold) |", "|---|---|---|---|---|---|---|---|"]
    for name, med, cold in rows:
        lines.append(f"| {name} | {med['extract']:.3f} | {med['crack_graph']:.3f} | "
                     f"{med['decomposition']:.3f} | {med['graphs']:.3f} | {med['routing']:.3f} | "
                     f"{med['after_load']:.3f} | {cold['after_load']:.3f} |")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"planning-{args.planner}-{today}.md"
    path.write_text("\n".join(lines) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
