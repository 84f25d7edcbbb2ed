"""The README's side-by-side plan pictures: several planners on one real map.

    python benchmarks/figure_planners.py [MAP] [--planners hcmr lawnmower] [--robots 3]
        [--out docs/hcmr-vs-lawnmower.png]

``--planners scc hcmr --robots 1 --out docs/hcmr-vs-scc.png`` gives the HCMR
against SCC picture.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from matplotlib.figure import Figure

from doublecover.bench.data import crackmaps_dir
from doublecover.cracks.io import load_crack_map
from doublecover.pipeline import plan, prepare
from doublecover.plotting.plan import plot_plan
from doublecover.scenario import Scenario, TeamParams

DOCS = Path(__file__).parents[1] / "docs"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("map", nargs="?", default=None)
    ap.add_argument("--planners", nargs="+", default=["hcmr", "lawnmower"])
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--out", default=str(DOCS / "hcmr-vs-lawnmower.png"))
    args = ap.parse_args()
    path = Path(args.map) if args.map else crackmaps_dir() / "uniform" / "myCrack5_80_1.png"
    cracks, ws = load_crack_map(path, workspace=Scenario.rectangle(4.7, 4.5))
    sc = Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=args.robots),
                  name=path.stem)
    prep = prepare(sc)
    fig = Figure(figsize=(6.5 * len(args.planners), 6.4))
    axes = fig.subplots(1, len(args.planners))
    for k, (ax, name) in enumerate(zip(axes, args.planners, strict=True)):
        p = plan(sc, planner=name, prepared=prep)
        m = p.metrics
        plot_plan(p, ax, legend=k == 0,
                  title=f"{name} on {path.stem}, N = {args.robots}: "
                        f"L = {m['total_path_length_m']:.1f} m, T = {m['task_time_s']:.0f} s")
        print(name, round(m["total_path_length_m"], 2), round(m["task_time_s"], 1),
              round(m["connection_length_m"], 2))
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
