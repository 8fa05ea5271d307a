# Scenario II (paper Sec. 4.3, Fig. 10): left turn with an oncoming vehicle at constant speed.
env: HMPCLeftTurn-v0
description: turn left across an oncoming vehicle going straight at 3 m/s
human: lane-keep
ego_speed: 5.0
oncoming_speed: 3.0
duration: 35.0
lane_width: 5.0
speed_limit: 12.0
