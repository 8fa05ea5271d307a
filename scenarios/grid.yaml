# Two junctions: right at the first, left at the second (the paper's multi-intersections).
env: HMPCGrid-v0
description: two four-way junctions, turn right then left, with traffic
human: lane-keep
ego_speed: 6.0
traffic: 4
duration: 40.0
