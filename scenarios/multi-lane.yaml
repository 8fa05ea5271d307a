# A curved three-lane road with IDM traffic (the paper's multi-lane roads).
env: HMPCMultiLane-v0
description: curved three-lane road with IDM traffic
human: lane-keep
ego_speed: 10.0
traffic: 6
duration: 45.0
