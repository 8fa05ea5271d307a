"""Builds the planner's plain input from an hmpc env (docs/design.md, "One control cycle").

The ego state goes into the ego vehicle axis system (Sec. 2.1.1); the lanes ahead along the
route become :class:`planners.types.LaneView` samples with their metadata; every other vehicle
within range gets a constant-velocity, lane-following prediction over the horizon (Sec.
2.1.3: where no prediction is given, other vehicles move at constant velocity along their lane).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from hmpc_env.adapter_config import AdapterConfig
from hmpc_env.frames import map_to_ego, mirror, sim_to_map
from hmpc_env.junction import JunctionRule, JunctionState
from hmpc_env.road.network import LaneNetwork, LaneSpan
from hmpc_env.vehicles import recorded_accel
from planners.geometry import wrap_angle
from planners.lower.problem import FAR
from planners.types import (
    EgoState,
    Goal,
    Horizon,
    HumanInput,
    LaneView,
    ObstacleTrack,
    PlanningInput,
    RoadView,
)

TIGHT_CURVATURE = 1.0 / 15.0  # [1/m]


def _sample_chain(net: LaneNetwork, spans: list[LaneSpan], spacing: float, room=None):
    """Map-frame samples along a chain of lane spans, with per-sample lane metadata; ``room(index,
    s)``, when given, is the road beyond each edge ((left, right) arrays, or None: none)."""
    cols = {k: [] for k in ("x", "y", "h", "kappa", "w", "v", "cl", "cr", "lane", "rl", "rr")}
    for k, span in enumerate(spans):
        lane = net.lane(span.index)
        # the upper level treats lanes as straight between samples: halve the spacing in tight curves
        tight = np.abs(lane.curvature_at(np.linspace(span.s_from, span.s_to, 9))).max() > TIGHT_CURVATURE
        step = 0.5 * spacing if tight else spacing
        n = max(int(np.ceil((span.s_to - span.s_from) / step)), 1)
        last = k == len(spans) - 1
        s = np.linspace(span.s_from, span.s_to, n + 1)
        s = s if last else s[:-1]
        pts = lane.map_points(s)
        has_left = net.neighbour(span.index, "left") is not None
        has_right = net.neighbour(span.index, "right") is not None
        cols["x"].append(pts[:, 0])
        cols["y"].append(pts[:, 1])
        cols["h"].append(lane.map_heading(s))
        cols["kappa"].append(lane.curvature_at(s))
        cols["w"].append(lane.widths(s))
        cols["v"].append(np.full(len(s), lane.speed_limit))
        cols["cl"].append(lane.meta.change_left.sample(s).astype(bool) & has_left)
        cols["cr"].append(lane.meta.change_right.sample(s).astype(bool) & has_right)
        cols["lane"].append([span.index] * len(s))
        extra = room(span.index, s) if room is not None else None
        cols["rl"].append(np.zeros(len(s)) if extra is None else extra[0])
        cols["rr"].append(np.zeros(len(s)) if extra is None else extra[1])
    out = {k: np.concatenate(v) if k != "lane" else [i for part in v for i in part] for k, v in cols.items()}
    out["h"] = np.unwrap(out["h"])
    return out


def _project(px, py, rx, ry, rs):
    """Arc length along the polyline (rx, ry, rs) of each point (px, py), vectorised."""
    d2 = (px[:, None] - rx[None, :]) ** 2 + (py[:, None] - ry[None, :]) ** 2
    k = np.clip(np.argmin(d2, axis=1), 0, len(rx) - 2)
    dx, dy = rx[k + 1] - rx[k], ry[k + 1] - ry[k]
    seg = np.maximum(np.hypot(dx, dy), 1e-9)
    t = ((px - rx[k]) * dx + (py - ry[k]) * dy) / seg
    return rs[k] + t


class PlannerAdapter:
    """Reads an :class:`hmpc_env.envs.base.HMPCEnv` and returns :class:`PlanningInput`."""

    def __init__(self, env, horizon: Horizon | None = None, config: AdapterConfig | None = None):
        self.env = env.unwrapped
        self.horizon = horizon or Horizon()
        self.config = config or AdapterConfig()
        self.junctions = JunctionRule(self.env, self.config, self.horizon, lambda: self.ego_pose)

    @property
    def ego_pose(self) -> tuple[float, float, float]:
        """The ego's map-frame pose (x, y, phi): the origin of the ego axis system."""
        v = self.env.vehicle
        return tuple(float(a) for a in sim_to_map(v.position[0], v.position[1], v.heading))

    def planning_input(self, human_action=None) -> PlanningInput:
        env = self.env
        ego = env.vehicle
        human = np.zeros(2) if human_action is None else np.asarray(human_action, dtype=float)
        road = self.road_view()
        obstacles = self.obstacles()
        junction = self.junction()
        if junction.wall is not None:
            station, track = junction.wall
            stop = station if road.stop_station is None else min(station, road.stop_station)
            road = replace(road, stop_station=stop)
            obstacles = (track, *obstacles)
        road = replace(road, conflict=junction.conflict)
        return PlanningInput(
            ego=EgoState(v=float(ego.speed), delta=float(ego.delta)),
            road=road,
            obstacles=obstacles,
            human=HumanInput(accel=float(human[0]), steer=float(human[1])),
            time=float(env.time),
            world_pose=self.ego_pose,
        )

    # ---- road ----------------------------------------------------------------------
    def road_view(self) -> RoadView:
        env, cfg = self.env, self.config
        net: LaneNetwork = env.road.network
        pose = self.ego_pose
        pos = env.route_position
        route = env.route_for_chain
        # the ego's lane and the lanes of its edge reachable through the driving area
        f, t, _ = pos.index
        edge = [(f, t, i) for i in range(len(net.graph[f][t])) if (f, t, i) in env.area.lanes]
        # an oncoming lane (CommonRoad's opposite-direction neighbour) is the road view's only while a
        # static obstacle blocks the way ahead or the ego is in it: it is there to pass, not to drive
        if any(net.lane(ix).meta.oncoming for ix in edge) and not net.lane(pos.index).meta.oncoming \
                and not self.static_ahead(pos, route):
            edge = [ix for ix in edge if not net.lane(ix).meta.oncoming]
        ego_xy = env.vehicle.position
        # the env's road-boundary test, where it has one (CommonRoad), for the connectors' edges
        edge_room = getattr(env, "edge_room", None)
        room = None if edge_room is None or cfg.junction_edge_room <= 0.0 else (
            lambda index, s: edge_room(index, s, cfg.junction_edge_room))
        chains = []
        for index in edge:
            lon, _ = net.lane(index).local_coordinates(ego_xy)
            spans = net.chain_ahead(index, lon, cfg.lookahead, route, behind=cfg.behind)
            chains.append((index, _sample_chain(net, spans, cfg.spacing, room)))
        ego_k = edge.index(pos.index)
        ref = chains[ego_k][1]
        rx, ry, _ = map_to_ego(ref["x"], ref["y"], ref["h"], pose)
        rs = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(rx), np.diff(ry)))))
        rs -= _project(np.zeros(1), np.zeros(1), rx, ry, rs)[0]  # station 0 at the ego
        position = {index: k for k, (index, _) in enumerate(chains)}
        views = []
        for k, (index, c) in enumerate(chains):
            x, y, h = map_to_ego(c["x"], c["y"], c["h"], pose)
            station = rs if k == ego_k else np.maximum.accumulate(_project(x, y, rx, ry, rs))
            # neighbours by their place in the ego's edge, where the sample's lane has one
            f_, t_, i_ = index
            left = np.full(len(x), position.get((f_, t_, i_ - 1), -1), dtype=int)
            right = np.full(len(x), position.get((f_, t_, i_ + 1), -1), dtype=int)
            left[[net.neighbour(li, "left") is None for li in c["lane"]]] = -1
            right[[net.neighbour(li, "right") is None for li in c["lane"]]] = -1
            targets = getattr(env, "route_targets", None) or {}
            to_route = None
            if any(li[:2] in targets for li in c["lane"]):
                # a lane's stretch off the route (an exit the route does not take) is farther from it
                # than any lane of the ego's edge: counted as 0 there, USA_US101-23's ego followed its
                # lane onto the off-ramp instead of the three lane changes left to its goal
                to_route = np.array([abs(targets[li[:2]] - li[2]) if li[:2] in targets else len(edge)
                                     for li in c["lane"]])
            meta = net.lane(index).meta
            views.append(LaneView(
                key=f"{meta.road_id}/{meta.section}/{meta.lane_id}", lane_id=meta.lane_id, station=station,
                x=x, y=y, heading=h, kappa=c["kappa"], width=c["w"], speed_limit=c["v"],
                change_left=c["cl"] & (left >= 0), change_right=c["cr"] & (right >= 0), left=left, right=right,
                lanes_to_route=to_route,
                room_left=c["rl"] if c["rl"].any() else None, room_right=c["rr"] if c["rr"].any() else None))
        stop = pos.remaining if pos.remaining < cfg.lookahead else None
        g = getattr(env, "goal_on_route", None)  # a goal region, in distances before the route's end
        goal = None if g is None else Goal(start=pos.remaining - g["start"], end=pos.remaining - g["end"],
                                           opens=g["opens"] - env.time, v_max=g["v_max"])
        return RoadView(lanes=tuple(views), ego_lane=ego_k, stop_station=stop, goal=goal)

    def static_ahead(self, pos, route) -> bool:
        """Whether a static obstacle (a parked car, a construction site: it never moves) overlaps a
        lane of the ego's row ahead, from the ego's rear on, within the lookahead."""
        env = self.env
        net: LaneNetwork = env.road.network
        static = [v for v in env.road.vehicles if getattr(v, "static", False)]
        if not static:
            return False
        f, t, _ = pos.index
        ego = env.vehicle
        for i, lane in enumerate(net.graph[f][t]):
            if lane.meta.oncoming:
                continue
            lon, _ = lane.local_coordinates(ego.position)
            spans = net.chain_ahead((f, t, i), lon, self.config.lookahead, route)
            run = -lon
            for sp in spans:
                ln = net.lane(sp.index)
                for v in static:
                    s, lat = ln.local_coordinates(v.position)
                    reach = 0.5 * float(v.LENGTH)
                    if sp.s_from - reach <= s <= sp.s_to + reach and run + s + reach > -0.5 * float(ego.LENGTH) \
                            and abs(lat) < 0.5 * (ln.width_at(s) + float(v.WIDTH)):
                        return True
                run += ln.length
        return False

    # ---- traffic rules: junctions (hmpc_env.junction) ----------------------------------
    def reset(self) -> None:
        """Forget the junction decisions of the last episode (the policy calls it on every reset)."""
        self.junctions.reset()

    def junction(self) -> JunctionState:
        return self.junctions.junction()

    def stop_line(self) -> tuple[float, ObstacleTrack] | None:
        return self.junctions.stop_line()

    # ---- other vehicles ----------------------------------------------------------------
    def obstacles(self) -> tuple[ObstacleTrack, ...]:
        env, cfg = self.env, self.config
        pose = self.ego_pose
        times = self.horizon.times
        near = env.nearby_vehicles(cfg.perception)
        relevance = cfg.selection == "relevance"
        predicted = [(v, self.predict(v, times)) for v in (near if relevance else near[: cfg.max_obstacles])]
        ego = env.vehicle
        tracks = []
        for v, states in predicted:
            x, y, h = map_to_ego(states[:, 0], states[:, 1], states[:, 2], pose)
            st = np.column_stack([x, y, h, states[:, 3]])
            st[~np.isfinite(st).all(axis=1)] = [FAR, 0.0, 0.0, 0.0]  # absent there (a recording's end): parked as a free slot
            recorded = getattr(v, "predict_map", None) is not None
            # a simulated driver (IDM) keeps its distance to the vehicle in its own lane only: one behind
            # in the lane the ego is moving into is an obstacle, not a follower (map-e6mini, stress seed
            # 30005: the ego 1.55 m off its lane centre, the car behind in the next lane passed within
            # the ego's width of it, counted as a follower, bounded no plan, and the ego drifted into it)
            follows = recorded or getattr(v, "lane_index", None) == getattr(ego, "lane_index", None)
            tracks.append(ObstacleTrack(ident=id(v), length=float(v.LENGTH), width=float(v.WIDTH), states=st,
                                        follower=follows and is_follower(x, y, h, ego, v), exact=recorded))
        if relevance and len(tracks) > cfg.max_obstacles:  # followers last: they bound no plan (planners.lower.mpcc)
            nominal = self.ego_nominal(times)
            score = [(tr.follower, float(np.nanmin(np.hypot(st[:, 0] - nominal[:, 0], st[:, 1] - nominal[:, 1])
                                                   + cfg.relevance_time_weight * times, initial=np.inf)))
                     for tr, (_, st) in zip(tracks, predicted)]
            order = sorted(range(len(tracks)), key=score.__getitem__)
            keep = order[: cfg.max_obstacles]
            # the nearest follower comes too when it was cut: it bounds no plan (the MPCC drops it), but
            # the upper level paces a goal's window ahead of it (USA_US101-4's follower 6 m behind was
            # the fifth vehicle, unseen, and ran into the ego pacing at 2.7 m/s to its 3.0)
            behind = [k for k in order[cfg.max_obstacles:] if tracks[k].follower]
            if behind and not any(tracks[k].follower for k in keep):
                keep.append(min(behind, key=lambda k: -float(tracks[k].states[0, 0])))
            tracks = [tracks[k] for k in keep]
        return tuple(tracks)

    def ego_nominal(self, times: np.ndarray) -> np.ndarray:
        """Map-frame (x, y) of the ego at ``times`` holding its speed along its route lane."""
        env = self.env
        net: LaneNetwork = env.road.network
        pos = env.route_position
        speed = max(float(env.vehicle.speed), 0.0)
        spans = net.chain_ahead(pos.index, pos.longitudinal, speed * times[-1] + 1.0, env.route_for_chain)
        offsets = np.concatenate(([0.0], np.cumsum([sp.s_to - sp.s_from for sp in spans])))
        dist = np.minimum(speed * times, offsets[-1])
        out = np.empty((len(times), 2))
        for k, sp in enumerate(spans):
            sel = (dist >= offsets[k]) & ((dist < offsets[k + 1]) | (k == len(spans) - 1))
            if sel.any():
                out[sel] = net.lane(sp.index).map_points(sp.s_from + dist[sel] - offsets[k], pos.lateral_left)
        return out

    def predict(self, vehicle, times: np.ndarray) -> np.ndarray:
        """Map-frame (x, y, heading, v) at ``times``: constant speed along the vehicle's lane
        (and its route, when it has one), keeping its lateral offset; a braking vehicle keeps its
        deceleration until it stops (``AdapterConfig.predict_braking``).

        A vehicle behind the ego in its lane follows the ego: its prediction stops a gap behind
        the ego's present position instead of driving through it. Keeping the distance is the
        follower's duty; a constant-speed prediction through the ego made every plan infeasible
        while the ego slowed for a turn, and the braking fallback then made it worse."""
        recorded = getattr(vehicle, "predict_map", None)
        if recorded is not None:  # a replayed recording (hmpc_env.commonroad.replay) predicts itself
            return recorded(times)
        net: LaneNetwork = self.env.road.network
        speed = float(getattr(vehicle, "speed", 0.0))
        x0, y0, h0 = sim_to_map(vehicle.position[0], vehicle.position[1], vehicle.heading)
        index = getattr(vehicle, "lane_index", None)
        if index is None or speed <= 0.0:
            return np.tile([float(x0), float(y0), float(h0), speed], (len(times), 1))
        lane = net.lane(index)
        lon, lat = lane.local_coordinates(vehicle.position)
        route = getattr(vehicle, "route", None)
        spans = net.chain_ahead(index, lon, speed * times[-1] + 1.0, route)
        offsets = np.concatenate(([0.0], np.cumsum([sp.s_to - sp.s_from for sp in spans])))
        dist = speed * times
        accel = recorded_accel(vehicle)
        if self.config.predict_braking and accel < 0.0:  # constant deceleration, at rest after v / |a|
            t = np.minimum(times, speed / -accel)
            dist = speed * t + 0.5 * accel * t**2
        ego = self.env.vehicle
        ego_index = getattr(ego, "lane_index", None)
        for k, sp in enumerate(spans):  # the ego ahead on this vehicle's way: follow it
            if sp.index != ego_index:
                continue
            ego_lon, _ = net.lane(sp.index).local_coordinates(ego.position)
            if sp.s_from <= ego_lon <= sp.s_to + 1e-6:
                ahead = offsets[k] + ego_lon - sp.s_from
                gap = 0.5 * (float(ego.LENGTH) + float(vehicle.LENGTH)) + self.config.follow_gap
                if ahead > 0.0:
                    dist = np.minimum(dist, max(ahead - gap, 0.0))
            break
        out = np.empty((len(times), 4))
        for k, sp in enumerate(spans):
            sel = (dist >= offsets[k]) & ((dist < offsets[k + 1]) | (k == len(spans) - 1))
            if not sel.any():
                continue
            s = sp.s_from + dist[sel] - offsets[k]
            ln = net.lane(sp.index)
            out[sel, :2] = ln.map_points(s, mirror(lat))
            out[sel, 2] = ln.map_heading(s)
        out[:, 3] = np.gradient(dist, times) if len(times) > 1 else speed
        out[:, 2] = np.unwrap(out[:, 2])
        # its own heading now, returning to the lane's over heading_settle driven (AdapterConfig)
        askew = float(wrap_angle(float(h0) - float(net.lane(index).map_heading(np.array([lon]))[0])))
        out[:, 2] += askew * np.maximum(1.0 - dist / self.config.heading_settle, 0.0)
        return out


def is_follower(x: np.ndarray, y: np.ndarray, heading: np.ndarray, ego, other) -> bool:
    """Whether ``other`` (its predicted track ``x, y, heading`` in the ego frame of now) follows
    the ego: wholly behind it now, and either beside the ego's axis within the ego's width plus
    its own heading within 45 deg of the ego's, or on its way through the ego's present position
    (as near) heading there within 45 deg of the ego's. In a turn a follower on the ego's lane
    is off the ego's axis and turned against it: DEU_Lohmar's was 1.9 m aside 11 m behind, then
    8 m aside and 45 deg turned, bounded the plans, and the braking fallback got the ego rear-ended."""
    half = 0.5 * (float(ego.WIDTH) + float(other.WIDTH))
    if not x[0] + 0.5 * float(other.LENGTH) < -0.5 * float(ego.LENGTH):
        return False
    if abs(y[0]) < half and np.cos(heading[0]) > 0.7:
        return True
    ok = np.isfinite(x) & np.isfinite(y)  # NaN where absent (a recording's end)
    k, dist = _nearest_on_path(x[ok], y[ok])
    return bool(dist < half and np.cos(heading[ok][k]) > 0.7)


def _nearest_on_path(x: np.ndarray, y: np.ndarray) -> tuple[int, float]:
    """(segment, distance) of the polyline through (x, y) nearest to the origin ((0, inf) without a segment)."""
    if len(x) < 2:
        return 0, float("inf")
    p, d = np.column_stack([x[:-1], y[:-1]]), np.column_stack([np.diff(x), np.diff(y)])
    t = np.clip(-np.einsum("ij,ij->i", p, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0.0, 1.0)
    dist = np.hypot(*(p + t[:, None] * d).T)
    k = int(np.argmin(dist))
    return k, float(dist[k])
