"""Summary of a density sweep's rows against the lawnmower: means over all maps and per category.

    python benchmarks/summarise_density.py benchmarks/results/density-sweep/density.csv

Prints, per team size, every planner's mean path, task time, path / lower bound,
exploration / ideal sweep and coverage, HCMR's per-map ratios to the lawnmower,
and per distribution and density HCMR's margins over the lawnmower and G-mSCC
and the planner with the least mean task time.

Then the headroom against the lawnmower (issue 8's acceptance asks for HCMR
<= 0.85 x the lawnmower's path): per map, the lower bound of DESIGN stage 12
over the lawnmower's path (no planner can go below it), HCMR's exploration and
service without any connection over it, and the same with HCMR's exploration
replaced by the ideal sweep of A_w at the lanes' spacing (1.9 r, not 2 r), and
how many maps stay above 0.85 on each count.
"""

from __future__ import annotations

import collections
import csv
import sys

import numpy as np

PLANNERS = ["hcmr", "g-mscc", "s-mscc", "mgreedy", "lawnmower"]
#: Lane spacing over the footprint width 2 r (``decomposition.lanes``: at most 1.9 r apart).
SPACING_OVER_2R = 0.95
TARGET = 0.85


def _f(row: dict, key: str) -> float:
    try:
        return float(row[key])
    except (KeyError, ValueError):
        return float("nan")


def summarise(rows: list[dict], n_robots: str) -> list[str]:
    by: dict[str, dict[str, dict]] = collections.defaultdict(dict)
    for r in rows:
        if r["n_robots"] == n_robots:
            by[r["map"]][r["planner"]] = r
    out = [f"N = {n_robots}, {len(by)} maps"]
    for pl in PLANNERS:
        got = [v[pl] for v in by.values() if pl in v]
        if not got:
            continue
        out.append(
            f"  {pl:10s} path {np.mean([_f(r, 'total_path_length_m') for r in got]):6.2f} m"
            f"  time {np.mean([_f(r, 'task_time_s') for r in got]):6.1f} s"
            f"  path/LB {np.mean([_f(r, 'path_to_lower_bound') for r in got]):.3f}"
            f"  explore/ideal {np.nanmean([_f(r, 'exploration_to_ideal') for r in got]):.3f}"
            f"  sensor min {min(_f(r, 'sensor_coverage') for r in got):.4f}"
            f" mean {np.mean([_f(r, 'sensor_coverage') for r in got]):.5f}"
            f"  filling min {min(_f(r, 'filling_coverage') for r in got):.4f}")
    both = [v for v in by.values() if "hcmr" in v and "lawnmower" in v]
    if both:
        rp = np.mean([_f(v["hcmr"], "total_path_length_m")
                      / _f(v["lawnmower"], "total_path_length_m")
                      for v in both])
        rt = np.mean([_f(v["hcmr"], "task_time_s") / _f(v["lawnmower"], "task_time_s")
                      for v in both])
        out.append(f"  hcmr / lawnmower, mean of per-map ratios: path {rp:.3f}, time {rt:.3f}")
    cats: dict[tuple[str, int], list[dict]] = collections.defaultdict(list)
    for v in by.values():
        if all(p in v for p in PLANNERS):
            cats[(v["hcmr"]["distribution"], int(v["hcmr"]["density"]))].append(v)
    for (dist, dens), vs in sorted(cats.items()):
        mean = {p: (np.mean([_f(v[p], "total_path_length_m") for v in vs]),
                    np.mean([_f(v[p], "task_time_s") for v in vs])) for p in PLANNERS}
        best = min(PLANNERS, key=lambda p: mean[p][1])
        h, lm, g = mean["hcmr"], mean["lawnmower"], mean["g-mscc"]
        out.append(f"  {dist:8s} {dens:3d}: over lawnmower path {1 - h[0] / lm[0]:+.1%} "
                   f"time {1 - h[1] / lm[1]:+.1%} | over g-mscc path {1 - h[0] / g[0]:+.1%} "
                   f"time {1 - h[1] / g[1]:+.1%} | least time: {best}")
    return out


def headroom(rows: list[dict], n_robots: str) -> list[str]:
    """How far below the lawnmower's path any plan, and HCMR's pieces, can go."""
    by: dict[str, dict[str, dict]] = collections.defaultdict(dict)
    for r in rows:
        if r["n_robots"] == n_robots and r["planner"] in ("hcmr", "lawnmower"):
            by[r["map"]][r["planner"]] = r
    cats: dict[tuple[str, int], list[tuple[float, ...]]] = collections.defaultdict(list)
    for v in by.values():
        if "hcmr" not in v or "lawnmower" not in v:
            continue
        h, lm = v["hcmr"], _f(v["lawnmower"], "total_path_length_m")
        explore, service = _f(h, "exploration_length_m"), _f(h, "service_length_m")
        ideal = explore / _f(h, "exploration_to_ideal") / SPACING_OVER_2R
        cats[(h["distribution"], int(h["density"]))].append((
            _f(h, "lower_bound_path_m") / lm, (explore + service) / lm, (ideal + service) / lm,
            _f(h, "total_path_length_m") / lm))
    every = [x for xs in cats.values() for x in xs]
    if not every:
        return []
    names = ("lower bound", "HCMR without connections", "ideal sweep at 1.9 r + service",
             "HCMR")
    out = [f"N = {n_robots}, headroom over the lawnmower's path, {len(every)} maps "
           f"(mean of per-map ratios; maps above {TARGET})"]
    for k, name in enumerate(names):
        col = np.array([x[k] for x in every])
        out.append(f"  {name:31s} mean {col.mean():.3f}  max {col.max():.3f}  "
                   f"above {TARGET}: {int((col > TARGET).sum())}")
    out.append("  per category: " + " / ".join(names))
    for (dist, dens), xs in sorted(cats.items()):
        m = np.mean(np.array(xs), axis=0)
        out.append(f"  {dist:8s} {dens:3d}: " + " / ".join(f"{x:.3f}" for x in m))
    return out


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results/density-sweep/density.csv"
    with open(path, newline="", encoding="utf-8") as fh:
        all_rows = list(csv.DictReader(fh))
    ok = [r for r in all_rows if r["status"] == "ok"]
    print(f"{len(all_rows)} runs, {len(all_rows) - len(ok)} not ok")
    for n in sorted({r["n_robots"] for r in ok}, key=lambda s: -int(s)):
        print("\n".join(summarise(ok, n)))
    for n in sorted({r["n_robots"] for r in ok}, key=lambda s: -int(s)):
        print("\n".join(headroom(ok, n)))


if __name__ == "__main__":
    main()
