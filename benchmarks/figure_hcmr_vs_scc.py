"""The README's HCMR-vs-SCC picture: one robot, one real map, both planners.

    python benchmarks/figure_hcmr_vs_scc.py [MAP] [--out docs/hcmr-vs-scc.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from doublecover.bench.data import crackmaps_dir
from doublecover.cracks.io import load_crack_map
from doublecover.pipeline import plan, prepare
from doublecover.plotting.plan import plot_plan
from doublecover.scenario import Scenario, TeamParams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("map", nargs="?", default=None)
    ap.add_argument("--out", default=str(Path(__file__).parents[1] / "docs" / "hcmr-vs-scc.png"))
    args = ap.parse_args()
    path = Path(args.map) if args.map else crackmaps_dir() / "uniform" / "myCrack5_80_1.png"
    cracks, ws = load_crack_map(path, workspace=Scenario.rectangle(4.7, 4.5))
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=1), name=path.stem)
    prep = prepare(sc)
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.4))
    for ax, name in zip(axes, ("scc", "hcmr"), strict=True):
        p = plan(sc, planner=name, prepared=prep)
        m = p.metrics
        plot_plan(p, ax, legend=name == "scc",
                  title=f"{name.upper()} on {path.stem}, one robot: L = "
                        f"{m['total_path_length_m']:.1f} m, connections "
                        f"{m['connection_length_m']:.1f} m")
        print(name, round(m["total_path_length_m"], 2), round(m["connection_length_m"], 2))
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
