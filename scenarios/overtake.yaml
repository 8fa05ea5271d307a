# Scenario I (paper Sec. 4.2, Fig. 9): overtaking and lane changing on a crooked two-lane road.
env: HMPCOvertake-v0
description: overtake two stationary vehicles on a crooked two-lane road, slow for the sharp turn
human: lane-keep
human_speed: 8.0
ego_speed: 6.0
duration: 50.0
lane_width: 3.75
speed_limit: 12.0
obstacle_s: [45.0, 100.0]
obstacle_lanes: [1, 0]
