# Scenario III (paper Sec. 4.4, Fig. 11): the driver steps the steering angle to 36 deg at 9 s.
env: HMPCSharedControl-v0
description: the driver steps the steering angle from 0 to 36 deg at 9 s on a straight 5 m lane
human: step-steer
ego_speed: 6.0
step_time: 9.0
step_angle_deg: 36.0
duration: 15.0
lane_width: 5.0
speed_limit: 6.0
