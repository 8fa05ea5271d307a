"""One upper-level planning cycle, Sec. 3.1: lattice -> spirals -> costs -> A* -> fit -> v_ref.

:func:`plan_reference` is the entry point the hierarchical planner calls; :func:`plan_upper`
returns the same path together with the lattice, the spirals, the search result and the
per-stage timings, for tests, plots and benchmarks.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from planners.geometry import RoadGeometry, wrap_angle
from planners.types import (
    PathStatus,
    PlanningInput,
    ReferencePath,
    RoadView,
    VehicleParams,
    bounded,
    check_bounds,
    derived,
    ego_curvature,
    ego_vehicle_field,
)
from planners.upper.astar import SearchResult, astar
from planners.upper.cost import SpiralCosts, blocked_points, moving_boxes, point_stations, spiral_costs, standing_boxes
from planners.upper.fit import conservative_linear, fit_breaks, fit_operator, fit_piecewise
from planners.upper.lattice import Lattice, build_lattice, choose_rows
from planners.upper.path import DensePath, boundaries, compose_path
from planners.upper.speed import reference_speed
from planners.upper.spiral import SpiralBatch, SpiralOptions, sample_spirals, solve_spirals


@dataclass(frozen=True)
class UpperConfig:
    """Every reading of Sec. 3.1 as a field; defaults are the paper's values where it gives one.

    Lattice (Sec. 3.1.1, Remark 3.2): Q = clip(q_min + floor(v0 / q_speed_step), q_min, q_max);
    ds_c = clip(max(v0 * horizon + length_margin, min_length) / Q, ds_min, ds_max).
    Costs (eq. (6), Table 2): alpha = (alpha_1..alpha_5) weigh J_dcurv, J_curv, J_lane,
    J_dynamic, J_bound; w points per spiral; J_dynamic counts points closer than r_dynamic.
    Reference speed (Sec. 3.1.4): v_ref = min(v0 + speed_gain, v_limit), 0 when stopping.
    Fit (Sec. 3.1.3, Remark 3.3): ``fit_pieces`` pieces of order ``fit_order`` over
    [-back_length, max(vehicle.speed_max * horizon + end_margin, lattice end)]: one piece
    behind the ego, then pieces growing geometrically from ``fit_first_piece``.
    """

    q_min: int = bounded(6, min=1)  # Q in {6..10}, Remark 3.2
    q_max: int = bounded(10, min=1)
    q_speed_step: float = bounded(3.0, gt=0.0, lt=math.inf)  # [m/s] per extra row (our rule; the paper gives none)
    # lower level's horizon, Sec. 4.1.1 [s]; a PlannerConfig sets it from lower.horizon
    horizon: float = derived("it is the lower level's horizon, which a PlannerConfig copies: set "
                             "planner.lower.horizon.dts", default=5.0, gt=0.0, lt=math.inf)
    min_length: float = bounded(30.0, gt=0.0, lt=math.inf)  # shortest lattice [m]
    length_margin: float = bounded(5.0, min=0.0)  # [m]
    ds_min: float = bounded(5.0, gt=0.0, lt=math.inf)  # bounds on Delta s_c [m]
    ds_max: float = bounded(15.0, gt=0.0, lt=math.inf)
    w: int = bounded(10, min=2)  # evaluation points per spiral, Sec. 3.1.2 (paper: "constant positive integer")
    alpha: tuple[float, float, float, float, float] = bounded((12.0, 5.0, 0.5, 0.4, 0.4), min=0.0)  # Table 2
    r_dynamic: float = bounded(math.sqrt(6.0), gt=0.0, lt=math.inf)  # radius of J_dynamic, Sec. 3.1.2 [m]
    speed_gain: float = bounded(6.0, min=0.0)  # v0 + 6 of Sec. 3.1.4 [m/s]
    stop_distance: float = bounded(math.inf, min=0.0)  # a stop_station closer than this is a stop (paper: any)
    # beyond eq. (6): cost per lane between the path's last row and the route's lane
    alpha_route: float = bounded(5.0, min=0.0)
    # beyond eq. (6): cost per spiral point in a standing obstacle's box grown by blocked_clearance
    alpha_blocked: float = bounded(2.0, min=0.0)
    # beyond eq. (6): the growth of that box: the ego's half width and a margin [m]
    blocked_clearance: float = bounded(1.3, min=0.0, lt=math.inf)
    # beyond eq. (6): the same cost per point of a spiral off the ego's lane inside a moving vehicle's
    # box where the vehicle will be when the ego gets there (at pace_accel's pace): the box as wide as
    # the standing one, as long as both vehicles end to end and blocked_closing_time times the
    # speed difference to the ego; 0 leaves moving vehicles to J_dynamic [s]
    blocked_closing_time: float = bounded(1.0, min=0.0, lt=math.inf)
    # ... the ego's pace for those boxes: from its speed at this acceleration up to v0 + speed_gain and
    # the lane's limit (at its present speed a passing ego as fast as the car never got past it) [m/s^2]
    pace_accel: float = bounded(1.0, min=0.0, lt=math.inf)
    # v_ref <= sqrt(2 stop_decel d_stop) before a stop; inf: the paper's v_ref = 0 [m/s^2]
    stop_decel: float = bounded(1.5, gt=0.0)
    # beyond Sec. 3.1.4: the pace to a goal's window keeps a follower this far behind [m]
    follower_gap: float = bounded(1.0, min=0.0, lt=math.inf)
    fit_pieces: int = bounded(24, min=1)  # measured: 24 cubic C2 pieces fit within a few cm where one 8th-order
    fit_order: int = bounded(3, min=1)  # polynomial (Remark 3.3) misses by 0.5-0.9 m (benchmarks/upper_level.py)
    fit_first_piece: float = bounded(2.5, min=0.0)  # [m] first piece after the ego; later ones grow geometrically
    fit_per_piece: int = bounded(8, min=2)  # least-squares samples per piece
    back_length: float = bounded(5.0, min=0.0)  # straight run behind the ego [m]
    end_margin: float = bounded(10.0, min=0.0)  # beyond v_max * horizon [m]
    b_min: float = bounded(0.05, gt=0.0, lt=math.inf)  # smallest |B_l|, |B_r| [m] (Sec. 3.1.3 assumes B_l > 0 > B_r)
    nodes_per_spiral: int = bounded(0, min=0)  # nodes per chosen spiral for the fit; 0: reuse the w points
    spiral: SpiralOptions = field(default_factory=SpiralOptions)
    vehicle: VehicleParams = ego_vehicle_field()

    def __post_init__(self) -> None:
        check_bounds(self)  # the ranges bounded() declares; below, what a range cannot say
        for name in ("q_min", "q_max", "w", "fit_pieces", "fit_order", "fit_per_piece", "nodes_per_spiral"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)):
                raise ValueError(f"UpperConfig.{name} must be an integer, got {v!r}")
        if self.q_min > self.q_max:
            raise ValueError(f"UpperConfig.q_min ({self.q_min}) must be <= q_max ({self.q_max})")
        if self.ds_min > self.ds_max:
            raise ValueError(f"UpperConfig.ds_min ({self.ds_min}) must be <= ds_max ({self.ds_max})")
        if len(self.alpha) != 5:
            raise ValueError(f"UpperConfig.alpha must be five weights, got {self.alpha!r}")
        if self.fit_per_piece * self.fit_pieces < 2 * (self.fit_pieces + self.fit_order):
            raise ValueError(f"UpperConfig.fit_per_piece: {self.fit_per_piece} samples per piece are "
                             f"too few for {self.fit_pieces} pieces of order {self.fit_order}")
        if self.nodes_per_spiral in (1, 2):
            raise ValueError(f"UpperConfig.nodes_per_spiral must be 0 or >= 3, got {self.nodes_per_spiral!r}")
        if self.nodes_per_spiral == 0 and self.w < 6:
            raise ValueError(f"UpperConfig.w must be >= 6 to reuse its points for the path "
                             f"(nodes_per_spiral=0), got {self.w}")


@dataclass(frozen=True)
class UpperPlan:
    """Everything one cycle produced. ``timings_ms`` has keys lattice, spirals, costs, search,
    fit, total."""

    path: ReferencePath
    lattice: Lattice
    spirals: SpiralBatch  # one per lattice edge, in edge order (extension edges last)
    costs: SpiralCosts  # one per search edge (the first lattice.n_search edges)
    search: SearchResult
    dense: DensePath
    samples: np.ndarray  # (n, 6) what was fitted: s, X, Y, Phi, B_l, B_r (edges before erosion)
    timings_ms: dict[str, float]


def _wrap_to(target: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """target + 2 pi k nearest to ref."""
    out: np.ndarray = ref + wrap_angle(target - ref)
    return out


def plan_upper(inp: PlanningInput, cfg: UpperConfig = UpperConfig(),
               previous: ReferencePath | None = None) -> UpperPlan:
    """One upper-level cycle (Sec. 3.1). ``previous`` is accepted for interface stability and
    not used yet (its frame is the previous cycle's ego frame)."""
    del previous
    t0 = time.perf_counter()
    road = inp.road
    geo = RoadGeometry.from_view(road)
    v0 = float(inp.ego.v)
    q, ds = choose_rows(v0, q_min=cfg.q_min, q_max=cfg.q_max, q_speed_step=cfg.q_speed_step,
                        horizon=cfg.horizon, min_length=cfg.min_length,
                        length_margin=cfg.length_margin, ds_min=cfg.ds_min, ds_max=cfg.ds_max)
    s_end = cfg.vehicle.speed_max * cfg.horizon + cfg.end_margin
    lat = build_lattice(geo, ego_curvature(inp.ego, cfg.vehicle), q, ds, extend_to=s_end)
    t1 = time.perf_counter()

    ea, eb = lat.edges[:, 0], lat.edges[:, 1]
    start, goal = lat.pose(ea), lat.pose(eb)
    goal[:, 2] = _wrap_to(goal[:, 2], start[:, 2])
    spirals = solve_spirals(start, goal, cfg.spiral)
    t2 = time.perf_counter()

    ns = lat.n_search  # eq. (6) and A* on Algorithm 1's edges; extension edges only extend
    obs = np.array([o.position for o in inp.obstacles]).reshape(-1, 2)
    pts = sample_spirals(spirals, cfg.w)  # the w evaluation points; the path reuses them
    costs = spiral_costs(spirals.subset(slice(0, ns)), lat.lane[ea[:ns]], lat.lane[eb[:ns]],
                         lat.station[ea[:ns]], lat.station[eb[:ns]], lat.lane_id[ea[:ns]],
                         lat.lane_id[eb[:ns]], geo, obs, cfg.w, cfg.alpha, cfg.r_dynamic,
                         samples=tuple(a[:ns] for a in pts))
    # only the last row counts: the path must be in the route's lane by then, and A* is free to
    # pick the smoothest lane changes on the way (an off-route cost per row forces the earliest);
    # with a goal region on the route (RoadView.goal) every endpoint past its start counts too
    counted = (lat.row[eb[:ns]] == lat.rows).astype(float)
    if road.goal is not None:
        counted = np.maximum(counted, lat.station[eb[:ns]] >= road.goal.start)
    # an ego off the route's lane counts every row before the last a share 1/Q: with the last row
    # alone, the path that keeps the lane to row 1 and changes after it cost least in every cycle, so
    # the change began a row ahead of the ego again each cycle (USA_US101-23's ego kept its lane 85 m,
    # three lanes right of its goal's); an ego in the route's lane keeps a detour free (DEU_Test-1's
    # pass of a parked car in the route's lane braked to a stop behind it with the share)
    if lanes_to_route(road, np.array([road.ego_lane]), np.zeros(1))[0] > 0:
        counted = np.maximum(counted, 1.0 / lat.rows)
    total = costs.total + cfg.alpha_route * counted * lanes_to_route(road, lat.lane[eb[:ns]], lat.station[eb[:ns]])
    # a path through a standing obstacle is a collision, not the near miss J_dynamic's sqrt(6) m of its
    # centre counts at 0.4 a point: ZAM_Over's change past a 6 x 3.5 m obstacle was cheapest where its
    # last 20 m passed the obstacle's side (2 points counted), and the lower level took the obstacle
    # for a lead on that path and braked
    if cfg.alpha_blocked > 0.0:
        boxes = standing_boxes(inp.obstacles, cfg.blocked_clearance)
        if len(boxes):
            total = total + cfg.alpha_blocked * blocked_points(pts[1][:ns], pts[2][:ns], boxes)
        # and a change into another lane where a vehicle there will be: eq. (6) counts its position now,
        # and the path cut back in front of the car the ego was passing, 1-4 m ahead of its bumper
        # when the ego would get there; the lower level's ellipse of (16) kept the plan off that path,
        # no plan passed, and braking beside the car ran the ego into it (the CommonRoad sample,
        # aggressive human, stress seed 59013). Spirals along the ego's lane are left out: behind a
        # slower lead the lower level keeps the distance
        off = np.flatnonzero((lat.lane[ea[:ns]] != road.ego_lane) | (lat.lane[eb[:ns]] != road.ego_lane))
        moving = moving_boxes(inp.obstacles, cfg.blocked_clearance, cfg.blocked_closing_time, cfg.vehicle.length, v0) \
            if cfg.blocked_closing_time > 0.0 and len(off) else np.zeros((0, 6))
        if len(moving):
            st = point_stations(lat.station[ea[off]], lat.station[eb[off]], cfg.w)
            top = min(v0 + cfg.speed_gain, float(lat.speed_limit[0]), cfg.vehicle.speed_max)
            times = np.minimum(arrival_times(st, max(v0, PACE_MIN), top, cfg.pace_accel), cfg.horizon)
            total[off] = total[off] + cfg.alpha_blocked * blocked_points(pts[1][off], pts[2][off], moving, times)
    t3 = time.perf_counter()

    res = astar(lat.row, lat.edges[:ns], total, 0, lat.rows)
    status = PathStatus.OK
    if res.status is not PathStatus.OK:
        reach = _deepest_reachable(lat, costs.total)
        if reach > 0:
            res = astar(lat.row, lat.edges[:ns], total, 0, reach)
            status = PathStatus.PARTIAL
        else:
            status = PathStatus.NO_PATH
    t4 = time.perf_counter()

    path, dense, samples = _fit_path(inp, cfg, lat, spirals, res, geo, status, pts)
    t5 = time.perf_counter()
    ms = {"lattice": t1 - t0, "spirals": t2 - t1, "costs": t3 - t2, "search": t4 - t3,
          "fit": t5 - t4, "total": t5 - t0}
    return UpperPlan(path, lat, spirals, costs, res, dense, samples, {k: 1e3 * v for k, v in ms.items()})


def plan_reference(inp: PlanningInput, cfg: UpperConfig = UpperConfig(),
                   previous: ReferencePath | None = None,
                   timings: dict[str, float] | None = None) -> ReferencePath:
    """The upper level's reference path and speed (Sec. 3.1). If ``timings`` is a dict it
    receives the per-stage wall times in ms (keys as :class:`UpperPlan`)."""
    plan = plan_upper(inp, cfg, previous)
    if timings is not None:
        timings.update(plan.timings_ms)
    return plan.path


PACE_MIN = 1.0  # [m/s] the slowest pace a moving vehicle's box is moved on with (t clipped to the horizon)


def arrival_times(distance: np.ndarray, v0: float, top: float, accel: float) -> np.ndarray:
    """When an ego at v0 accelerating at ``accel`` up to ``top`` (v0 if lower) covers ``distance``."""
    d = np.maximum(np.asarray(distance, dtype=float), 0.0)
    if top <= v0 or accel <= 0.0:
        out: np.ndarray = d / v0
        return out
    ramp = (top**2 - v0**2) / (2.0 * accel)  # covered while speeding up
    speeding = (np.sqrt(v0**2 + 2.0 * accel * np.minimum(d, ramp)) - v0) / accel
    out = speeding + np.maximum(d - ramp, 0.0) / top
    return out


def _ahead_of_followers(inp: PlanningInput, cfg: UpperConfig, opens: float) -> float:
    """The slowest pace that keeps each follower's front ``follower_gap`` behind the ego's rear
    until a goal's window opens, at the follower's mean predicted speed (0 without one): a
    follower's distance is its own duty, but a recorded one does not react, and the pace to the
    window (slower than the traffic) got the ego rear-ended (USA_US101-4: 2.7 m/s, the recorded
    follower 3.0 m/s from 6 m behind)."""
    need = 0.0
    half = 0.5 * cfg.vehicle.length
    for ob in inp.obstacles:
        if not ob.follower:
            continue
        st = np.asarray(ob.states, dtype=float)
        speed = st[np.isfinite(st[:, 3]), 3]
        if not len(speed) or not np.isfinite(st[0, 0]):
            continue
        gap = -float(st[0, 0]) - half - 0.5 * ob.length - cfg.follower_gap
        need = max(need, float(np.mean(speed)) - max(gap, 0.0) / opens)
    return need


def lanes_to_route(road: RoadView, lanes: np.ndarray, stations: np.ndarray) -> np.ndarray:
    """Lane changes each endpoint still needs to reach the route's lane (LaneView.lanes_to_route)."""
    out = np.zeros(len(lanes))
    for k, view in enumerate(road.lanes):
        sel = lanes == k
        if view.lanes_to_route is None or not sel.any():
            continue
        i = np.clip(np.searchsorted(view.station, stations[sel]), 0, len(view.station) - 1)
        out[sel] = np.asarray(view.lanes_to_route, dtype=float)[i]
    return out


def _deepest_reachable(lat: Lattice, cost: np.ndarray) -> int:
    reach = np.zeros(len(lat.row), dtype=bool)
    reach[0] = True
    order = np.argsort(lat.row[lat.edges[:len(cost), 0]], kind="stable")
    for k in order:  # edges sorted by source row: one pass suffices
        a, b = lat.edges[k]
        if reach[a] and np.isfinite(cost[k]):
            reach[b] = True
    return int(lat.row[reach].max())


def _fit_path(inp: PlanningInput, cfg: UpperConfig, lat: Lattice, spirals: SpiralBatch,
              res: SearchResult, geo: RoadGeometry, status: PathStatus,
              pts: tuple[np.ndarray, ...] | None = None) -> tuple[ReferencePath, DensePath, np.ndarray]:
    """Dense path from the search result, boundaries, piecewise fit, v_ref (Sec. 3.1.3-3.1.4)."""
    road = inp.road
    if res.status is PathStatus.OK:
        nodes = np.asarray(res.nodes)
        used = list(res.edges)
        if status is PathStatus.OK:  # continue on the extension spirals of the last lane while they solved
            ok = spirals.ok
            for k in lat.extension_chain(int(nodes[-1])):
                if not ok[k]:
                    break
                used.append(k)
        chosen = spirals.subset(np.asarray(used, dtype=int))
        path_nodes = np.concatenate(([0], lat.edges[used, 1])).astype(int) if used else np.array([0])
    else:
        nodes = np.array([0])
        chosen = spirals.subset(np.zeros(0, dtype=int))
        path_nodes = nodes
    last = int(path_nodes[-1])
    stations = lat.station[path_nodes]
    lanes = tuple(sorted(set(lat.lane[path_nodes].tolist())))
    # s_end: v_max * horizon + margin, or past the lattice if that is longer, rounded up to 5 m
    # so that the cached fit operator (it depends on the breaks) is reused cycle after cycle
    s_lat = float(spirals.sf[list(res.edges)].sum()) if res.status is PathStatus.OK else 0.0
    s_end = max(cfg.vehicle.speed_max * cfg.horizon + cfg.end_margin, s_lat + 1.0)
    s_end = 5.0 * math.ceil(s_end / 5.0)
    reuse = pts is not None and cfg.nodes_per_spiral == 0
    idx = np.asarray(used if res.status is PathStatus.OK else [], dtype=int)
    dense = compose_path(chosen, stations, geo, int(lat.lane[last]), float(lat.station[last]),
                         lanes, cfg.back_length, s_end, max(cfg.nodes_per_spiral, 3),
                         samples=tuple(a[idx] for a in pts) if reuse and pts is not None else None)
    s0 = -cfg.back_length
    breaks = fit_breaks(s0, s_end, cfg.fit_pieces, cfg.fit_first_piece)
    s = fit_operator(breaks, cfg.fit_order, cfg.fit_per_piece)[0]
    x, y, h = dense.resample(s)
    bl_true, br_true = boundaries(dense, s, x, y, geo, cfg.b_min)
    # behind the ego the straight run is not where it drove: in a turn it runs off the lane, and its
    # edge, the tightest sample of the fit's first piece, moved the edge at the ego inside its body
    # (USA_Peach-4's left turn: B_r -0.76 m at s = 0 for a true -1.35, every plan rejected for
    # slack and the ego braked to a stop in the junction); the rear holds the edges at the ego
    back = s < 0.0
    bl_true[back], br_true[back] = np.interp(0.0, s, bl_true), np.interp(0.0, s, br_true)
    coeffs, fitted = fit_piecewise(breaks, np.stack([x, y, h], axis=1), cfg.fit_order, cfg.fit_per_piece)
    coeffs = np.concatenate([coeffs, conservative_linear(s, bl_true, br_true, breaks, cfg.fit_order)])
    fit_error = float(np.max(np.hypot(fitted[:, 0] - x, fitted[:, 1] - y)))
    stop = road.stop_station is not None and road.stop_station <= cfg.stop_distance
    v_ref = reference_speed(float(inp.ego.v), lat.speed_limit[nodes], stop or status is PathStatus.NO_PATH,
                            cfg.speed_gain, stop_in=road.stop_station if status is not PathStatus.NO_PATH else None,
                            stop_decel=cfg.stop_decel)
    goal = road.goal
    if goal is not None and goal.opens > 0.0:  # beyond Sec. 3.1.4: reach the goal region's middle as its window opens
        v_ref = min(v_ref, max(max(0.5 * (goal.start + goal.end), 0.0) / goal.opens,
                               _ahead_of_followers(inp, cfg, goal.opens)))
    path = ReferencePath(breaks=breaks, coeffs=coeffs, v_ref=v_ref,
                         lane_ids=tuple(int(v) for v in lat.lane_id[nodes]),
                         fit_error=fit_error, status=status)
    return path, dense, np.stack([s, x, y, h, bl_true, br_true], axis=1)
