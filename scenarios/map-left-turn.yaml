# A left turn at a junction of esmini's multi_intersections.xodr (2 lanes each way), among IDM
# traffic. The map stays in ../shared/maps (or $HMPC_MAPS_DIR); the key names the file.
env: HMPCMap-v0
description: left turn at a junction of multi_intersections.xodr with IDM traffic
human: lane-keep
map: multi_intersections.xodr
start_road: "196"
start_lane: -1
start_s: 60.0
turns: [left]
ego_speed: 6.0
traffic: 4
duration: 70.0
