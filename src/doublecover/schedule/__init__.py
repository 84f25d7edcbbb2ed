"""Timed schedules: nominal timing, close approaches in time, and deconfliction.

A pipeline stage after the split (DESIGN, issue 9 part 3).  Every robot
starts at t = 0 and drives its segments back to back at their nominal speeds
(explore and transit at v_e, service at v_s, a ``wait`` segment stands still
for its duration), so a plan fixes where each robot is at every time.  Two
robots *conflict* when, at the same nominal time, their centres are closer
than the safety distance (by default the simulator's,
:func:`doublecover.control.avoidance.default_safety_distance`, so that plan
and simulation agree).

:func:`deconflict` removes every conflict by inserting waits: for the
earliest remaining conflict it tries both robots as the one that yields (a
wait before the conflicting stretch, at the latest of a few candidate
points, never inside a service pass), keeps the choice with the least
makespan, and repeats.  Given the free space (``space``, as the pipeline
passes :attr:`Scenario.centre_space`), a yielder may also *pull over*: drive
straight to a point beside its path, wait there while the other passes, and
drive back (:func:`insert_pullover`) -- the way out when the yielder's own
path (its start, a neighbouring lane, its end) lies in the other's way for as
long as it would have to wait.  A round cap bounds the loop; after it a
fallback in priority order (robot 0 never waits for a later robot) runs.  A
robot whose path ends where another still has to pass (no wait helps: it
never leaves) is then *parked*: a last transit takes it to a point beside
its end (:func:`append_park`) and the search completes the rest.  The
inserted waits are then shortened as far as they stay needed, and anything
still unresolved is reported, never hidden.

Robots parked at a shared start before they depart, or at a shared end after
they arrive (a depot: start points, or end points, closer than the safety
distance), do not conflict: the depot is assumed to have room for the fleet.
Without that rule two end points closer than the safety distance could never
be deconflicted by waiting.

:func:`sample_schedule` samples the trajectories for ``schedule.csv``
(:func:`write_schedule_csv` writes it robot by robot);
:func:`progress_gates` derives, for the simulator, the order in which robots
must pass the places they share.
"""

from doublecover.schedule.deconfliction import DeconflictionReport, deconflict
from doublecover.schedule.edits import append_park, insert_pullover, insert_wait, split_segment
from doublecover.schedule.gates import ProgressGates, progress_gates
from doublecover.schedule.sampling import (
    SCHEDULE_COLUMNS,
    Schedule,
    sample_schedule,
    write_schedule_csv,
)
from doublecover.schedule.timing import (
    Conflict,
    ScheduleSettings,
    Timeline,
    makespan,
    schedule_safety_distance,
    timed_conflicts,
)

__all__ = [
    "SCHEDULE_COLUMNS", "Conflict", "DeconflictionReport", "ProgressGates", "Schedule",
    "ScheduleSettings", "Timeline", "append_park", "deconflict", "insert_pullover",
    "insert_wait", "makespan", "progress_gates", "sample_schedule", "schedule_safety_distance",
    "split_segment", "timed_conflicts", "write_schedule_csv",
]
