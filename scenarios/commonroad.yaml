# A CommonRoad scenario file (needs the commonroad extra): the road, the ego's start and goal and
# the recorded traffic all come from the file, e.g. config={"scenario_file": "USA_US101-3_3_T-1.xml"}.
env: HMPCCommonRoad-v0
description: a CommonRoad scenario file (scenario_file), its planning problem and recorded traffic
human: lane-keep
vehicle: bmw_320i
traffic: 0
# An offline benchmark, judged by CommonRoad's checker and not by the clock: the solves are bounded
# by their iteration caps, not by wall time, so that the same file gives the same solution on any
# machine and under any load (the cycle times are reported all the same; with a 250 ms wall budget
# USA_US101-4 passed or failed from run to run). Real-time use:
# --set planner.lower.budget=wall planner.budget_ms=18 planner.lower.budget_ms=16 planner.lower.slot_buckets=true.
planner:
  budget_ms: 250
  lower:
    budget_ms: 230
    budget: iterations
    # one solver, its 4 slots for any number of obstacles: a first run builds one library, not three
    # (the iteration budget cannot plan on another bucket's while its own builds)
    slot_buckets: false
# recorded scenes hold up to 57 moving vehicles: pass the MPCC's 4 slots the vehicles whose
# recordings come nearest to the ego's way soonest, not merely the nearest now
adapter:
  selection: relevance
  max_obstacles: 4
