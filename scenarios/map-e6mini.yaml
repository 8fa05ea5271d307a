# A multi-lane drive on esmini's e6mini.xodr (3 lanes each way, paramPoly3 curves): start in
# the rightmost lane, end in the leftmost. The map's broken lines carry laneChange="none",
# so the permission is read from the paint (lane_change_rule: type).
env: HMPCMap-v0
description: three-lane drive on e6mini.xodr, changing from the right to the left lane
human: lane-keep
map: e6mini.xodr
start_road: "0"
start_lane: -4
start_s: 20.0
turns: []
goal_road: "0"
goal_lane: -2
lane_change_rule: type
default_speed_limit: 16.67
ego_speed: 12.0
traffic: 6
duration: 130.0
