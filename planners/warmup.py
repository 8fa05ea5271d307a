"""A synthetic planning input (one straight lane) to run every code path of a planning cycle once
before the first real one: the first call of a process pays for lazy imports, allocations and
loading the compiled solvers (about 30 ms here), which must not land in a timed control cycle."""
from __future__ import annotations

import numpy as np

from planners.types import EgoState, HumanInput, LaneView, ObstacleTrack, PlanningInput, RoadView


def straight_input(times: np.ndarray, speed: float = 5.0, length: float = 120.0, width: float = 3.5,
                   obstacle: bool = True) -> PlanningInput:
    """The ego on a straight lane of ``width``, a car parked 40 m ahead when ``obstacle``."""
    s = np.arange(-10.0, length + 1.0, 1.0)
    n = len(s)
    lane = LaneView(key="warmup/0/-1", lane_id=-1, station=s, x=s.copy(), y=np.zeros(n), heading=np.zeros(n),
                    kappa=np.zeros(n), width=np.full(n, width), speed_limit=np.full(n, 10.0),
                    change_left=np.zeros(n, bool), change_right=np.zeros(n, bool),
                    left=np.full(n, -1), right=np.full(n, -1))
    obstacles: tuple[ObstacleTrack, ...] = ()
    if obstacle:
        states = np.tile([40.0, 0.0, 0.0, 0.0], (len(times), 1))
        obstacles = (ObstacleTrack(ident=0, length=4.5, width=1.8, states=states),)
    return PlanningInput(ego=EgoState(v=speed), road=RoadView(lanes=(lane,), ego_lane=0), obstacles=obstacles,
                         human=HumanInput(), world_pose=(0.0, 0.0, 0.0))
