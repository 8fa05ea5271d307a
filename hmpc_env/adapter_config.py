"""What the adapter passes on to the planner and the junction yield rule's settings
(:class:`AdapterConfig`), apart from :mod:`hmpc_env.adapter` so that the config layer reads it
without importing the simulator."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from planners.types import bounded, check_bounds


@dataclass(frozen=True)
class AdapterConfig:
    lookahead: float = bounded(110.0, min=0.0)  # road ahead of the ego in the view [m]; covers 5 s at 16.67 m/s + lattice
    behind: float = bounded(10.0, min=0.0)  # road behind the ego in the view [m]
    spacing: float = bounded(1.0, gt=0.0)  # sample spacing of the lane views [m]
    perception: float = bounded(100.0, min=0.0)  # other vehicles farther than this are not passed on [m]
    max_obstacles: int = bounded(6, min=0)  # nearest first (or by relevance, see selection)
    # which vehicles within perception are passed: "nearest" now, or "relevance": by how near each
    # one's prediction comes to the ego's nominal path (its speed along the route lane) at the
    # same time, min_k d_k + relevance_time_weight * t_k, so that a car that will cross the ego's
    # way soon counts before a nearer one that drives away (dense recorded traffic)
    selection: Literal["nearest", "relevance"] = "nearest"
    relevance_time_weight: float = bounded(2.0, min=0.0)  # [m/s]: one second later counts as this much farther
    follow_gap: float = bounded(2.0, min=0.0)  # a vehicle behind the ego in its lane is predicted to stop this far behind it [m]
    # a braking vehicle is predicted to keep its deceleration until it stops (never to reverse), not
    # its present speed: a car slowing in a queue ahead was predicted to drive on at 1.3 m/s while it
    # stopped, and the ego's accepted plans braked too late; accelerating vehicles keep their speed
    predict_braking: bool = True
    # a vehicle's heading off its lane's is predicted to return to the lane's over this distance driven,
    # linearly [m]: one stopped askew keeps its heading. Predicting the lane's heading at once put the
    # box of a car that stopped 0.23 rad off its lane mid-change up to 0.5 m from where its corner
    # was, and the ego pulling out of the queue behind it hit that corner (overtake, stress seed 30002)
    heading_settle: float = bounded(10.0, gt=0.0)
    # a junction connector's edge that is no curb (road goes on beyond it, as the env's road-boundary
    # test says: CommonRoad's) moves out by this much in the driving area, so the MPCC's boundary_margin
    # is kept from the road's edge there, not from the connector's (a T-junction's 5 m radius in a
    # 3.2 m lane left the body 6 cm of the 10 cm margin, and the braking fallback stopped the ego
    # in the crossing; USA_Peach's left turn, a 5 m radius at the end of a 3.0-3.4 m lanelet, pinned
    # the body's front outer corner to the margin at 0.1 and 0.2 and crept through it at 0.4 m/s)
    # [m]; 0: the connector's edges bound the driving area
    junction_edge_room: float = bounded(0.3, min=0.0, max=0.5)
    # traffic rule (Sec. 3.1.4, "stop ... to wait"): gap acceptance before a junction's conflict
    # area (its connector), see hmpc_env.junction.JunctionRule._decide; while the ego yields it sees a stop
    # line, a stationary virtual obstacle, stop_line_gap before the area
    yield_at_junctions: bool = True
    yield_margin: float = bounded(1.5, min=0.0)  # safety margin in time between the ego's crossing and another vehicle's [s]
    yield_accel: float = bounded(1.0, gt=0.0)  # the ego's comfortable acceleration in its clearing time [m/s^2]
    yield_decel: float = bounded(2.0, gt=0.0)  # ... and its braking towards a slower part (a turn) in it [m/s^2]
    # a moving vehicle below its target speed is taken to speed up at least this much when its arrival at
    # the conflict is judged (a queue moving off arrives sooner than its creeping speed says) [m/s^2]
    other_accel: float = bounded(1.0, min=0.0, max=5.0)
    other_accel_within: float = bounded(10.0, min=0.0)  # ... when its front is this close to the conflict [m]
    stopped_speed: float = bounded(0.1, gt=0.0)  # a vehicle slower than this is stopped: it blocks only when in the conflict [m/s]
    exit_space: float = bounded(2.0, min=0.0)  # beyond the ego's length after the area that must be free of slow vehicles [m]
    exit_slow_speed: float = bounded(1.0, min=0.0)  # slower than this a vehicle there blocks the exit [m/s]
    stop_line_gap: float = bounded(1.0, min=0.0)  # the stop line's distance before the junction entry [m]
    # the decision point: the ego commits (or yields) once it could no longer stop before the
    # line at commit_decel, with commit_time of travel and commit_buffer to spare; commit_decel
    # is the lower level's comfortable deceleration (EnvelopeConfig.decel), so the ego commits
    # before a not-committed area's stop starts to brake it
    commit_decel: float = bounded(2.0, gt=0.0)  # [m/s^2]
    commit_time: float = bounded(0.5, min=0.0)  # [s]
    commit_buffer: float = bounded(3.0, min=0.0)  # [m] (the lower level stops a little short of a stop station)
    # the dangerous case (the gap not acceptable, the line out of reach at commit_decel)
    hard_decel: float = bounded(7.0, gt=0.0)  # braking a hard stop may use (the ego's bound, Sec. 4.1.3) [m/s^2]
    # a stop is no safer than going when a recorded vehicle (it does not react) comes within this of
    # the ego's body, front to back, while the ego brakes for it or waits there [m]
    run_into_gap: float = bounded(1.0, min=0.0)
    hard_buffer: float = bounded(0.5, min=0.0)  # a hard stop inside the area keeps the front this far from a blocking path [m]
    dangerous_margin: float = bounded(0.5, min=0.0)  # going must clear each blocking vehicle by this much time [s]

    def __post_init__(self) -> None:
        check_bounds(self)
