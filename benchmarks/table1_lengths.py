"""Path lengths of hcmr and the lawnmower on the four Table I maps (N = 3, seed 0).

Run once per package version to compare them, e.g.::

    PYTHONPATH=/tmp/nl-base/src python3 benchmarks/table1_lengths.py   # an older commit's src
    PYTHONPATH=src python3 benchmarks/table1_lengths.py
"""

from __future__ import annotations

from doublecover.bench.runner import load_map
from doublecover.bench.suites import TABLE1_MAPS
from doublecover.pipeline import plan


def main() -> None:
    for label, path in TABLE1_MAPS.items():
        sc, _ = load_map("shared:" + path)
        for planner in ("hcmr", "lawnmower"):
            m = plan(sc, planner=planner, seed=0).metrics
            print(label, planner, repr(m["total_path_length_m"]), m["task_time_s"], flush=True)


if __name__ == "__main__":
    main()
