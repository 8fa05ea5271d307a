# A left turn at a junction of esmini's multi_intersections.xodr (2 lanes each way), among IDM
# traffic. The map ships with hmpc (hmpc_env/road/opendrive/maps/, MPL-2.0, see NOTICE.md there);
# the key names the file (a path, or a name in $HMPC_MAPS_DIR or among the shipped maps).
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
