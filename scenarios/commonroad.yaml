# A CommonRoad scenario file (needs the commonroad extra): the road, the ego's start and goal and
# the recorded traffic all come from the file, e.g. config={"scenario_file": "USA_US101-3_3_T-1.xml"}.
env: HMPCCommonRoad-v0
description: a CommonRoad scenario file (scenario_file), its planning problem and recorded traffic
human: lane-keep
vehicle: bmw_320i
traffic: 0
