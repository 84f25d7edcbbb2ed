"""Compare crack extraction on the shared maps with a recorded reference.

``python benchmarks/check_extraction.py --record REF.json`` writes, for every
shared map (the paper's 4.7 m x 4.5 m site), the extracted network's number of
polylines, points and total length, and G_c's node and edge counts and service
length; ``--compare REF.json`` extracts again and prints every difference
(lengths compared within 1e-9 m).  Exit status 1 when anything differs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from doublecover.bench.data import all_maps, crackmaps_dir
from doublecover.cracks.graph import build_crack_graph
from doublecover.cracks.io import load_crack_map
from doublecover.scenario import RobotParams, Scenario


def summary(path) -> dict[str, float]:
    """The figures of one map's extraction."""
    net, ws = load_crack_map(path, workspace=Scenario.rectangle(4.7, 4.5))
    robot = RobotParams()
    g = build_crack_graph(net, a=robot.a, kappa_max=robot.kappa_max, workspace=ws)
    return {"polylines": len(net.polylines), "points": sum(len(p) for p in net.polylines),
            "length": net.length, "nodes": len(g.nodes), "edges": len(g.edges),
            "service_length": g.service_length}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    grp = ap.add_mutually_exclusive_group(required=True)
    grp.add_argument("--record", metavar="REF.json")
    grp.add_argument("--compare", metavar="REF.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    got = {str(p.relative_to(crackmaps_dir())): summary(p) for p in all_maps()}
    print(f"{len(got)} maps extracted in {time.perf_counter() - t0:.1f} s")
    if args.record:
        with open(args.record, "w") as fh:
            json.dump(got, fh, indent=1, sort_keys=True)
        return 0
    with open(args.compare) as fh:
        ref = json.load(fh)
    bad = 0
    for name in sorted(set(ref) | set(got)):
        r, g = ref.get(name), got.get(name)
        if r is None or g is None:
            print(f"{name}: only in {'reference' if g is None else 'this run'}")
            bad += 1
            continue
        diffs = [f"{k} {r[k]} -> {g[k]}" for k in r
                 if abs(float(r[k]) - float(g[k])) > 1e-9]
        if diffs:
            bad += 1
            print(f"{name}: " + "; ".join(diffs))
    print(f"{len(got) - bad} of {len(got)} maps equal to the reference")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
