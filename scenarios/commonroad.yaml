# A CommonRoad scenario file (needs the commonroad extra): the road, the ego's start and goal and
# the recorded traffic all come from the file, e.g. config={"scenario_file": "USA_US101-3_3_T-1.xml"}.
env: HMPCCommonRoad-v0
description: a CommonRoad scenario file (scenario_file), its planning problem and recorded traffic
human: lane-keep
vehicle: bmw_320i
traffic: 0
# An offline benchmark, judged by CommonRoad's checker and not by the clock: a cycle may take
# up to 250 ms, so that a loaded machine does not decide the outcome (the cycle times are
# reported all the same). Real-time use: --set planner.budget_ms=20 planner.lower.budget_ms=18.
planner:
  budget_ms: 250
  lower:
    budget_ms: 230
# recorded scenes hold up to 57 moving vehicles: pass the MPCC's 4 slots the vehicles whose
# recordings come nearest to the ego's way soonest, not merely the nearest now
adapter:
  selection: relevance
  max_obstacles: 4
