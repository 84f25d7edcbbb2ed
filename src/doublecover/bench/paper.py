"""The paper's own figures (Table I, Sec. V), for the reference rows of our reports.

Table I was measured in real three-robot experiments on the 4.7 m x 4.5 m
indoor site: path length and task time are the robots' executed paths, the
filling coverage is the share of crack within 1 cm of the painted path, and
the last block is the *avoidance time* [s] of the collision-avoidance
module.  Our figures come from the planner (nominal speeds, planner-level
filling within a, and the number of path crossings instead of an avoidance
time), so those two columns are comparable in kind only.
"""

from __future__ import annotations

#: The four Table I maps in the paper's column order.
TABLE1_LABELS = ("U80", "U100", "G80", "G100")

#: planner -> metric -> (U80, U100, G80, G100).  Coverages in percent.
PAPER_TABLE1: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "hcmr": {"path_m": (79, 81, 80, 79), "time_s": (370, 426, 308, 371),
             "sensor_pct": (99, 99, 99, 100), "filling_pct": (99, 99, 98, 97),
             "avoidance_s": (58, 33, 36, 48)},
    "g-mscc": {"path_m": (95, 99, 88, 96), "time_s": (512, 520, 390, 429),
               "sensor_pct": (100, 99, 100, 99), "filling_pct": (98, 98, 98, 94),
               "avoidance_s": (77, 23, 10, 12)},
    "s-mscc": {"path_m": (97, 112, 101, 108), "time_s": (508, 579, 489, 594),
               "sensor_pct": (100, 100, 100, 100), "filling_pct": (94, 97, 98, 96),
               "avoidance_s": (51, 33, 70, 12)},
    "mgreedy": {"path_m": (103, 125, 84, 105), "time_s": (564, 671, 329, 682),
                "sensor_pct": (99, 99, 99, 98), "filling_pct": (90, 91, 92, 90),
                "avoidance_s": (0, 0, 0, 0)},
}

#: The paper's headline claims (abstract, Sec. V): HCMR against the best baseline.
PAPER_PATH_REDUCTION = 0.100
PAPER_TIME_REDUCTION = 0.169

#: Display names.
PLANNER_NAMES = {"hcmr": "HCMR", "g-mscc": "G-mSCC", "s-mscc": "S-mSCC", "mgreedy": "mGreedy",
                 "scc": "SCC", "lawnmower": "lawnmower (practitioner)"}
