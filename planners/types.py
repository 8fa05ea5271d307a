"""Plain data passed into and out of the planner (docs/design.md, "Layout and the one rule").

Everything here is in the paper's ego vehicle axis system (ISO 8855, Sec. 2.1.1): the
origin at the ego's centroid at t_0, x forward, y left, angles counter-clockwise, SI units.
Nothing here knows about highway-env or gymnasium.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import Enum
from math import inf, pi, radians
from typing import Any, TypeVar

import numpy as np

from planners.poly import evaluate as poly_evaluate

T = TypeVar("T")


def bounded(default: T, *, min: float | None = None, max: float | None = None,
            gt: float | None = None, lt: float | None = None) -> T:
    """A config field's default with its valid range (min / max inclusive, gt / lt exclusive;
    for a tuple, of each entry; ``lt=inf`` for a finite number): the config layer (hmpc_env.config)
    shows it in `hmpc list --keys` and rejects values outside it where they come in, naming the key.
    The class's ``__post_init__`` stays the check for values built in code (:func:`check_bounds`)."""
    meta = {k: v for k, v in (("min", min), ("max", max), ("gt", gt), ("lt", lt)) if v is not None}
    return field(default=default, metadata=meta)


BOUNDS = ("min", "max", "gt", "lt")  # a field's range in its metadata (bounded)
DERIVED = "derived"  # a field's metadata: what sets it, and what to set instead (derived)


def derived(why: str, **kwargs: Any) -> Any:
    """A field its user sets from something else, not a key of its own: the config layer
    (hmpc_env.config) has no key for it and rejects one with ``why``, which says what to set
    instead; code may still set it. ``kwargs``: ``default`` or ``default_factory``, and a range
    as :func:`bounded`'s."""
    bounds = {k: kwargs.pop(k) for k in BOUNDS if k in kwargs}
    return field(**kwargs, metadata={**bounds, DERIVED: why})


def ego_vehicle_field() -> Any:
    """A planner level's vehicle: the ego, one for both levels (PlannerConfig checks it), given by
    the planner's user; in hmpc_env the env's ego, never a planner key."""
    return derived("it is the env's ego vehicle, one for both levels: set the scenario's `vehicle` key "
                   "(a preset) and `vehicle_overrides` (its fields)", default_factory=VehicleParams)


class BoundsError(ValueError):
    """A value outside the range its field declares with :func:`bounded` (:func:`check_bounds`)."""


def check_bounds(obj: Any) -> None:
    """The ranges of :func:`bounded` for a dataclass built in code: ValueError naming the first
    field (``Class.name``) that is not a number inside its range (None where the default is None;
    a tuple entry by entry; numpy scalars count as numbers). A class's own checks with a reason
    run before it."""
    for f in fields(obj):
        meta, value = {k: f.metadata[k] for k in BOUNDS if k in f.metadata}, getattr(obj, f.name)
        if not meta or (value is None and f.default is None):
            continue
        for v in (value if isinstance(value, tuple) else (value,)):
            ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and v == v
            ok = ok and ("min" not in meta or v >= meta["min"]) and ("max" not in meta or v <= meta["max"])
            ok = ok and ("gt" not in meta or v > meta["gt"]) and ("lt" not in meta or v < meta["lt"])
            if not ok:
                rng = ", ".join(f"{'>=' if k == 'min' else '<=' if k == 'max' else '>' if k == 'gt' else '<'} {b}"
                                for k, b in meta.items())
                raise BoundsError(f"{type(obj).__name__}.{f.name} must be a number {rng}, got {value!r}")


@dataclass(frozen=True)
class VehicleParams:
    """Ego geometry and bounds, Sec. 4.1.3 (defaults are the paper's values)."""

    l_f: float = bounded(1.5, gt=0.0, lt=inf)  # front axle to centroid [m]
    l_r: float = bounded(1.4, gt=0.0, lt=inf)  # rear axle to centroid [m]
    length: float = bounded(4.7, gt=0.0, lt=inf)  # L_v [m]
    width: float = bounded(1.8, gt=0.0, lt=inf)  # W_v [m]
    steer_max: float = bounded(radians(36.0), gt=0.0, lt=pi / 2)  # |delta| bound, (4c) [rad]
    steer_rate_max: float = bounded(radians(10.0), gt=0.0, lt=inf)  # |delta_dot| bound, (4b) [rad/s]
    accel_min: float = bounded(-7.0, min=-20.0, lt=0.0)  # (4b) [m/s^2]
    accel_max: float = bounded(3.0, gt=0.0, lt=inf)  # (4b) [m/s^2]
    speed_max: float = bounded(16.67, gt=0.0, lt=inf)  # (4c) [m/s]
    lat_max: float = bounded(0.6, gt=0.0, lt=inf)  # g_max of the rollover bound |v * yaw_rate|, (4d)/(17e)
    xy_max: float = bounded(150.0, gt=0.0, lt=inf)  # workspace bound on |x|, |y|, (4c) [m]

    def __post_init__(self) -> None:
        if not isinstance(self.accel_min, (int, float)) or not -20.0 <= self.accel_min < 0:
            raise ValueError(f"VehicleParams.accel_min must be in [-20, 0) m/s^2 (the ego must be able to brake), "
                             f"got {self.accel_min!r}")
        check_bounds(self)  # every other range, as bounded() declares it
        if self.l_f + self.l_r > self.length:
            raise ValueError(f"VehicleParams: the wheelbase l_f + l_r ({self.l_f + self.l_r} m) exceeds the length "
                             f"({self.length} m)")

    @property
    def wheelbase(self) -> float:
        return self.l_f + self.l_r

    @property
    def front_overhang(self) -> float:
        """L_F of eq. (13): centroid to the front of the body [m]."""
        return self.length / 2.0

    @property
    def rear_overhang(self) -> float:
        """L_R of eq. (13): centroid to the back of the body [m]."""
        return self.length / 2.0


# CommonRoad's BMW 320i (commonroad-vehicle-models, vehicle type 2): a = l_f, b = l_r, l, w,
# steering angle and rate bounds. accel_max 2.5: the KS model caps acceleration at
# 11.5 * v_switch / v above v_switch = 7.319 m/s, which 2.5 m/s^2 stays under up to 33.7 m/s.
VEHICLE_PRESETS: dict[str, dict[str, float]] = {
    "paper": {},
    "bmw_320i": {"l_f": 1.1561957064, "l_r": 1.4227170936, "length": 4.508, "width": 1.61,
                 "steer_max": 1.066, "steer_rate_max": 0.4, "accel_min": -7.0, "accel_max": 2.5},
}


def vehicle_preset(name: str, **overrides: float) -> VehicleParams:
    """The :class:`VehicleParams` of a preset of :data:`VEHICLE_PRESETS`, fields overridden."""
    if name not in VEHICLE_PRESETS:
        raise ValueError(f"unknown vehicle preset {name!r}; known: {', '.join(VEHICLE_PRESETS)}")
    return VehicleParams(**{**VEHICLE_PRESETS[name], **overrides})


@dataclass(frozen=True)
class Horizon:
    """Time grid of the lower level, Sec. 4.1.1: m = 30 steps, 10 of 0.1 s then 20 of 0.2 s."""

    dts: tuple[float, ...] = bounded((0.1,) * 10 + (0.2,) * 20, gt=0.0)  # step lengths [s]

    @property
    def m(self) -> int:
        return len(self.dts)

    @property
    def times(self) -> np.ndarray:
        """t_0 .. t_m, shape (m + 1,)."""
        return np.concatenate(([0.0], np.cumsum(self.dts)))


@dataclass(frozen=True)
class EgoState:
    """z_0 = [x, y, v, phi, delta, s] of Sec. 2.1.2; at t_0 x = y = phi = s = 0 by definition."""

    v: float
    delta: float = 0.0
    x: float = 0.0
    y: float = 0.0
    phi: float = 0.0
    s: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.v, self.phi, self.delta, self.s], dtype=float)


def ego_curvature(state: EgoState, params: VehicleParams) -> float:
    """Curvature of the ego's path at its centroid, eq. (5): tan(delta_0) / (l_f + l_r)."""
    return float(np.tan(state.delta) / params.wheelbase)


@dataclass(frozen=True)
class HumanInput:
    """The human's current input u^h_0 = (v_dot^h_0, delta^h_0) of eq. (11)."""

    accel: float = 0.0  # [m/s^2]
    steer: float = 0.0  # steering angle [rad], positive to the left


@dataclass(frozen=True)
class ObstacleTrack:
    """Surrounding vehicle i with its predicted states z^i_{0:m}, Sec. 2.1.3.

    ``states[k] = (x, y, phi, v)`` at the horizon's time node t_k (``Horizon.times``).
    Where no prediction is available the adapter repeats the current state.
    """

    ident: int
    length: float
    width: float
    states: np.ndarray  # (m + 1, 4)
    # behind the ego in its lane and heading its way: keeping the distance is the follower's
    # duty, so it bounds no plan of the lower level (planners.lower.mpcc); a follower made every
    # plan infeasible in dense recorded traffic (CommonRoad), whose braking fallback then got
    # the ego rear-ended
    follower: bool = False
    # the prediction is the vehicle's recorded future (a CommonRoad replay), exact by the
    # benchmark's definition: eq. (15)'s growth, which covers prediction error, is left out
    exact: bool = False

    @property
    def position(self) -> np.ndarray:
        """Current position z^i_pos = (x^i_0, y^i_0), used by eq. (6)'s J_dynamic."""
        return self.states[0, :2]


@dataclass(frozen=True)
class LaneView:
    """One lane along the route ahead, sampled in the ego frame (Sec. 2.1.4, 3.1.1).

    A lane view is a chain of consecutive lanes of the road network (through junctions too)
    sampled every metre or so. ``station`` is the arc length along the route's reference
    line (the chain the ego is on, ``RoadView.ego_lane``) of each sample, increasing; the
    lattice places the endpoints of row q at station q * ds_c in every lane. The arrays all
    have the same length n.
    """

    key: str  # unique within the view, e.g. "road/section/lane"
    lane_id: int  # signed OpenDRIVE-style lane id, I_1 / I_2 of eq. (6)
    station: np.ndarray  # (n,) [m], along the route's reference line
    x: np.ndarray  # (n,) lane centre [m]
    y: np.ndarray  # (n,)
    heading: np.ndarray  # (n,) [rad], continuous (unwrapped)
    kappa: np.ndarray  # (n,) curvature of the centre line [1/m], positive to the left
    width: np.ndarray  # (n,) [m]
    speed_limit: np.ndarray  # (n,) [m/s]
    change_left: np.ndarray  # (n,) bool: may change into the left neighbour here
    change_right: np.ndarray  # (n,) bool
    left: np.ndarray  # (n,) int: index in RoadView.lanes of the left neighbour, -1 if none
    right: np.ndarray  # (n,) int: index of the right neighbour, -1 if none
    lanes_to_route: np.ndarray | None = None  # (n,) int: lane changes still needed to be in the lane
    # the route wants (0: in it; None: the route takes any lane)
    # (n,) road beyond the lane's own edge on that side, where no permitted change leads on [m]:
    # beyond Sec. 2.1.4, a junction's connector, whose edges are no curb (None: 0, the edge is the road's)
    room_left: np.ndarray | None = None
    room_right: np.ndarray | None = None


@dataclass(frozen=True)
class Goal:
    """A goal region on the route, beyond the paper (a CommonRoad planning problem's goal): where
    the route's lane is in its position region (stations, ego at 0), when its time window opens
    (seconds from now) and the speed it asks for there.

    The upper level wants the route's lane from ``start`` on (its route cost counts at every
    lattice endpoint past it), and caps v_ref so as to arrive as the window opens; the lower
    level keeps the ego before ``end`` until the window opens and under ``v_max`` from
    ``start`` on (planners.lower.envelope)."""

    start: float
    end: float
    opens: float = 0.0
    v_max: float = inf


@dataclass(frozen=True)
class RoadView:
    """The driving area ahead as the planner sees it (Sec. 2.1.4).

    ``lanes`` holds every lane of the ego's direction of travel along the route; whether the
    ego may cross from one into another is given per sample by ``change_left`` /
    ``change_right``: marks that forbid a change are boundaries of the driving area.
    """

    lanes: tuple[LaneView, ...]
    ego_lane: int  # index of the route's lane, whose station is the reference
    stop_station: float | None = None  # the ego must stop before this station (Sec. 3.1.4)
    conflict: Conflict | None = None  # the next conflict area on the route, when one is in view
    goal: Goal | None = None  # a goal region on the route (a CommonRoad planning problem's)


@dataclass(frozen=True)
class PlanningInput:
    """Everything one planning cycle needs (docs/design.md, "One control cycle")."""

    ego: EgoState
    road: RoadView
    obstacles: tuple[ObstacleTrack, ...] = ()
    human: HumanInput = field(default_factory=HumanInput)
    time: float = 0.0  # simulation time of t_0 [s], for logging only
    world_pose: tuple[float, float, float] | None = None  # ego (x, y, phi) in a fixed world frame,
    # when known: lets the planner carry its last reference path into the next cycle's ego frame


class PathStatus(str, Enum):
    """How the upper level's search ended (values print and serialise as plain strings)."""

    OK = "ok"  # a spiral chain reached the lattice's last row
    PARTIAL = "partial"  # none did: the path follows the deepest reachable row's lane
    NO_PATH = "no_path"  # no spiral out of the ego solved: a straight stop
    REUSED = "reused"  # the upper level raised: the last path, moved into the new ego frame

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class ReferencePath:
    """The upper level's output, Sec. 3.1.3-3.1.4.

    Piecewise polynomials of the path's arc length s_r for X, Y, Phi, B_l (> 0) and B_r (< 0):
    on piece p, for s in [breaks[p], breaks[p + 1]], with u = s - breaks[p],
    ``value = sum_j coeffs[row, p, j] * u**j`` (ascending powers); rows 0..4 are
    X, Y, Phi, B_l, B_r. The path is valid on [breaks[0], breaks[-1]], which the upper level
    makes long enough for the lower level's horizon (breaks[0] may be negative: a short straight
    run behind the ego); outside it the end pieces are extrapolated. The number of pieces and
    the order are fixed by the upper level's config so that the lower level's solver, which takes
    the coefficients as parameters, is built once.
    """

    breaks: np.ndarray  # (P + 1,)
    coeffs: np.ndarray  # (5, P, order + 1)
    v_ref: float  # reference speed, Sec. 3.1.4 [m/s]
    lane_ids: tuple[int, ...] = ()  # lane id of each lattice row on the chosen path
    fit_error: float = 0.0  # max distance between fit and spiral path [m]
    status: PathStatus = PathStatus.OK

    ROWS = ("X", "Y", "Phi", "B_l", "B_r")

    @property
    def length(self) -> float:
        return float(self.breaks[-1])

    def evaluate(self, s: np.ndarray | float) -> np.ndarray:
        """All five functions at s: array of shape (5,) + shape(s) (:func:`planners.poly.evaluate`)."""
        return poly_evaluate(self.breaks, self.coeffs, s)

    def derivative(self, s: np.ndarray | float) -> np.ndarray:
        """d/ds of the five functions at s."""
        return poly_evaluate(self.breaks, self.coeffs, s, derivative=True)


class PlanLevel(str, Enum):
    """The level of the lower level's fallback chain that served a cycle, in the order tried.

    Each level is tried only when the one before fails (see :mod:`planners.lower.mpcc`). The
    values are plain strings, so they print and serialise as such (``PlanLevel.SHARED == "shared"``).
    """

    SHARED = "shared"  # the shared-control solve of eq. (17), the human in J_h
    AUTO = "auto"  # the automation solve: eq. (17) with beta41 = beta42 = 0 (Sec. 3.2.1)
    SAFE_STOP = "safe_stop"  # a solve that comes to a stop within the driving area, (17e) and (16) kept
    SHIFTED = "shifted"  # the previous plan shifted by one cycle, checked in numpy
    BRAKE = "brake"  # braking along the reference path, curvature limited by (17e) where that is safe
    HUMAN = "human"  # mode "human": the human's input, no planner

    @property
    def solved(self) -> bool:
        """An MPCC solve produced the plan (it satisfies the constraints of eq. (17))."""
        return self in (PlanLevel.SHARED, PlanLevel.AUTO, PlanLevel.SAFE_STOP)

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Conflict:
    """A conflict area on the ego's route ahead (a junction's connector), in stations of the
    road view (the ego at station 0).

    ``committed``: the ego goes through; it must not come to rest between ``enter`` and
    ``exit`` and the lower level keeps it moving until its centroid passes ``exit``. ``stop``
    (never with ``committed``): the ego yields, its centroid stops before this station. Neither:
    the gap is open but the ego has not yet decided; nothing binds.
    """

    enter: float  # where the ego's centroid is when its front reaches the area [m]
    exit: float  # where the ego's centroid is when its rear has left the area [m]
    committed: bool
    stop: float | None = None  # where the centroid must stop while the ego yields [m]


@dataclass(frozen=True)
class Plan:
    """The lower level's output: the planned trajectory and how it was obtained.

    ``u[k] = (delta_dot_k, v_dot_k)`` as in Sec. 2.1.2; ``z[k]`` as in :class:`EgoState`.
    ``status`` is the level of the fallback chain that produced it (:class:`PlanLevel`);
    ``command`` is always finite.
    """

    times: np.ndarray  # (m + 1,)
    z: np.ndarray  # (m + 1, 6)
    u: np.ndarray  # (m, 2)
    status: PlanLevel = PlanLevel.SHARED
    solver_status: str = ""
    iterations: int = 0
    max_slack: float = 0.0
    solve_ms: float = 0.0
    cost: float = float("nan")
    # a braking plan that left (17e)'s curvature limit or braked harder than brake_decel, because
    # the comfortable one would collide or leave the road (planners.lower.fallback.braking_plan)
    obstacle_brake: bool = False

    @property
    def ok(self) -> bool:
        """An MPCC solve produced this plan (not a shifted or braking fallback)."""
        return PlanLevel(self.status).solved

    def command(self, dt: float | None = None) -> tuple[float, float]:
        """The vehicle command (acceleration, steering angle) for the first step.

        The steering angle is delta_1 = delta_0 + delta_dot_0 * dt (the actuator reaches it
        in dt because |delta_dot_0| respects the rate bound); dt defaults to the first step.
        """
        dt = float(self.times[1] - self.times[0]) if dt is None else dt
        accel = float(self.u[0, 1])
        steer = float(self.z[0, 4] + self.u[0, 0] * dt)
        return accel, steer


@dataclass(frozen=True)
class CycleTimings:
    """Per-stage wall times of one hierarchical cycle [ms], and the CPU time the planning thread
    spent in it: a wall time far above it was spent off the CPU (preempted), not computing."""

    upper_ms: float = 0.0
    lower_ms: float = 0.0
    total_ms: float = 0.0
    cpu_ms: float = float("nan")
    stages: dict[str, float] = field(default_factory=dict)
