"""Builds the planner's plain input from an hmpc env (DESIGN.md, "One control cycle").

The ego state goes into the ego vehicle axis system (Sec. 2.1.1); the lanes ahead along the
route become :class:`planners.types.LaneView` samples with their metadata; every other vehicle
within range gets a constant-velocity, lane-following prediction over the horizon (Sec.
2.1.3: where no prediction is given, other vehicles move at constant velocity along their lane).
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from hmpc_env.frames import map_to_ego, sim_to_map
from hmpc_env.road.network import LaneNetwork, LaneSpan
from planners.types import (
    Conflict,
    EgoState,
    Horizon,
    HumanInput,
    LaneView,
    ObstacleTrack,
    PlanningInput,
    RoadView,
    VehicleParams,
)

TIGHT_CURVATURE = 1.0 / 15.0  # [1/m]


@dataclass(frozen=True)
class AdapterConfig:
    lookahead: float = 110.0  # road ahead of the ego in the view [m]; covers 5 s at 16.67 m/s + lattice
    behind: float = 10.0  # road behind the ego in the view [m]
    spacing: float = 1.0  # sample spacing of the lane views [m]
    perception: float = 100.0  # other vehicles farther than this are not passed on [m]
    max_obstacles: int = 6  # nearest first
    follow_gap: float = 2.0  # a vehicle behind the ego in its lane is predicted to stop this far behind it [m]
    # traffic rule (Sec. 3.1.4, "stop ... to wait"): gap acceptance before a junction's conflict
    # area (its connector), see PlannerAdapter._decide; while the ego yields it sees a stop
    # line, a stationary virtual obstacle, stop_line_gap before the area
    yield_at_junctions: bool = True
    yield_margin: float = 1.5  # safety margin in time between the ego's crossing and another vehicle's [s]
    yield_accel: float = 1.0  # the ego's comfortable acceleration in its clearing time [m/s^2]
    yield_decel: float = 2.0  # ... and its braking towards a slower part (a turn) in it [m/s^2]
    stopped_speed: float = 0.1  # a vehicle slower than this is stopped: it blocks only when in the conflict [m/s]
    exit_space: float = 2.0  # beyond the ego's length after the area that must be free of slow vehicles [m]
    exit_slow_speed: float = 1.0  # slower than this a vehicle there blocks the exit [m/s]
    stop_line_gap: float = 1.0  # the stop line's distance before the junction entry [m]
    # the decision point: the ego commits (or yields) once it could no longer stop before the
    # line at commit_decel, with commit_time of travel and commit_buffer to spare; commit_decel
    # is the lower level's comfortable deceleration (EnvelopeConfig.decel), so the ego commits
    # before a not-committed area's stop starts to brake it
    commit_decel: float = 2.0  # [m/s^2]
    commit_time: float = 0.5  # [s]
    commit_buffer: float = 3.0  # [m] (the lower level stops a little short of a stop station)
    # the dangerous case (the gap not acceptable, the line out of reach at commit_decel)
    hard_decel: float = 7.0  # braking a hard stop may use (the ego's bound, Sec. 4.1.3) [m/s^2]
    hard_buffer: float = 0.5  # a hard stop inside the area keeps the front this far from a blocking path [m]
    dangerous_margin: float = 0.5  # going must clear each blocking vehicle by this much time [s]

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ("float", float) and not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"AdapterConfig.{f.name} must be a finite number >= 0, got {v!r}")
        for name in ("yield_accel", "yield_decel", "commit_decel", "hard_decel", "stopped_speed"):
            if getattr(self, name) <= 0:
                raise ValueError(f"AdapterConfig.{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class JunctionState:
    """The junction rule's outcome for one cycle (:meth:`PlannerAdapter.junction`)."""

    wall: tuple[float, ObstacleTrack] | None = None  # (centroid stop station, stop line) while yielding
    conflict: Conflict | None = None  # the next conflict area in view, for RoadView.conflict
    state: str | None = None  # None (no area) | "go" (gap open, not yet committed) | "commit" | "yield" | "hard"
    gap: _Gap | None = None  # the gap check of this cycle, when one was made (not once committed)


@dataclass(frozen=True)
class _Area:
    """A conflict area on the route: the junction lanes ``lanes``, from station ``start`` to
    ``end`` (the ego at 0); ``spans`` run along the route from ``offset`` metres behind the ego."""

    key: tuple
    lanes: tuple
    start: float
    end: float
    spans: list
    offset: float
    junction: str
    entry: frozenset  # the lanes the area leaves from: their other connectors do not conflict


@dataclass(frozen=True)
class _Blocker:
    """A vehicle in the conflict during the ego's crossing: its times in and out of it (front
    in, rear out), and where on the area (metres from its start) its path is close."""

    ident: int
    t_in: float
    t_out: float
    ego_from: float
    ego_to: float


@dataclass(frozen=True)
class _Gap:
    ok: bool
    t_enter: float
    t_exit: float
    blockers: tuple
    exit_free: bool


def _sample_chain(net: LaneNetwork, spans: list[LaneSpan], spacing: float):
    """Map-frame samples along a chain of lane spans, with per-sample lane metadata."""
    cols = {k: [] for k in ("x", "y", "h", "kappa", "w", "v", "cl", "cr", "lane")}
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
        self._last_time = 0.0
        self._crossings: dict = {}  # (area lanes, lane) -> where they conflict, see _crossing
        self._hard_at = 0.0
        self.reset()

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
        ego_xy = env.vehicle.position
        chains = []
        for index in edge:
            lon, _ = net.lane(index).local_coordinates(ego_xy)
            spans = net.chain_ahead(index, lon, cfg.lookahead, route, behind=cfg.behind)
            chains.append((index, _sample_chain(net, spans, cfg.spacing)))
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
                to_route = np.array([abs(targets.get(li[:2], li[2]) - li[2]) for li in c["lane"]])
            meta = net.lane(index).meta
            views.append(LaneView(
                key=f"{meta.road_id}/{meta.section}/{meta.lane_id}", lane_id=meta.lane_id, station=station,
                x=x, y=y, heading=h, kappa=c["kappa"], width=c["w"], speed_limit=c["v"],
                change_left=c["cl"] & (left >= 0), change_right=c["cr"] & (right >= 0), left=left, right=right,
                lanes_to_route=to_route))
        stop = pos.remaining if pos.remaining < cfg.lookahead else None
        return RoadView(lanes=tuple(views), ego_lane=ego_k, stop_station=stop)

    # ---- traffic rules: junctions (Sec. 3.1.4, "stop ... to wait") ----------------------
    def reset(self) -> None:
        """Forget the junction decisions of the last episode (call on every env reset; a new
        episode is also detected by itself, by the env's road or ego being new objects)."""
        self._decision = None  # (area key, "commit" | "yield" | "hard") of the area ahead
        self._episode = (getattr(self.env, "road", None), getattr(self.env, "vehicle", None))
        self._yielding = False  # a stop line is up
        self._cycle = None
        self._crossings = {}
        self.last_junction: JunctionState | None = None

    def _new_episode(self) -> bool:
        env = self.env
        new = (env.road is not self._episode[0] or env.vehicle is not self._episode[1]
               or env.time < self._last_time)
        self._last_time = env.time
        if new:
            self.reset()
        return new

    def stop_line(self) -> tuple[float, ObstacleTrack] | None:
        """(station where the ego's centroid must stop, the stop line as a stationary virtual
        obstacle) while the ego yields before the next junction, else None. See :meth:`junction`."""
        return self.junction().wall

    def junction(self) -> JunctionState:
        """The junction rule for this cycle (computed once per env step; see :meth:`_decide`)."""
        self._new_episode()
        stamp = (self.env.time, getattr(self.env, "steps", None))
        if self._cycle is None or self._cycle[0] != stamp:
            self._cycle = (stamp, self._decide())
        self.last_junction = self._cycle[1]
        return self._cycle[1]

    def _decide(self) -> JunctionState:
        """Gap acceptance at the next conflict area of the route (Sec. 3.1.4's stop rule).

        The area is the route's next junction connector (consecutive lanes of one junction);
        a vehicle conflicts when its path, on another lane of that junction that does not
        leave from the ego's own entry lane, comes within half the connector's width plus half
        the ego's width of the connector. Each cycle until it commits, the ego estimates when
        it would enter (front at the area) and clear it (rear past its exit), from its speed
        at ``yield_accel`` up to the speed limit and the envelope sqrt(lat_max / |kappa|) of
        the route's curvature; a conflicting vehicle at constant speed along its lane (every
        branch, where its route does not decide) blocks the gap when it is in the conflict
        during [t_enter - yield_margin, t_exit + yield_margin]; a stopped one blocks when it is
        in it already. A stopped or slow vehicle within the ego's length after the exit also
        blocks (the ego would have to stop inside).

        Decisions, with their states kept over the cycles (``_decision``):

        * **commit** once the gap is acceptable and the ego is at its decision point (it could
          no longer stop before the stop line at ``commit_decel``, plus ``commit_time`` of
          travel and ``commit_buffer``) or already in the area. A committed ego stays
          committed until its rear has left the area (no stop line, ``Conflict.committed``),
          unless it comes to rest before the area: then the gap is checked again.
        * **yield** while the gap is not acceptable and the ego can stop before the line: the
          stop line (a wall of zero speed) ``stop_line_gap`` before the area.
        * the **dangerous case**, the gap not acceptable and the line out of reach at
          ``commit_decel`` (a human who sped up, a vehicle that appeared): the safer of
          (1) stopping hard, up to ``hard_decel``, with the front before the line, (2) going,
          when at full acceleration the ego's rear passes every blocking vehicle's path before
          that vehicle gets there, or the vehicle has left before the ego's front arrives,
          (3) stopping hard inside the connector but with the front short of every blocking
          vehicle's path (the ego then waits there, "hard", and goes when the gap opens),
          (4) otherwise going: an ego that cannot keep out of the other's path at rest is
          better moving through it than standing in it. When it is the exit that is blocked
          (and (1) fails), the ego stops as soon as it can and waits ("hard").
        """
        env, cfg = self.env, self.config
        area = self._area()
        if area is None:
            self._decision = None
            return JunctionState()
        half = 0.5 * env.vehicle.LENGTH
        enter, exit_ = area.start - half, area.end + half
        state = self._decision[1] if self._decision is not None and self._decision[0] == area.key else None
        if not cfg.yield_at_junctions:
            state = "commit"  # the rule is off: the ego never yields, so it always goes through
        speed = float(env.vehicle.speed)
        line = area.start - cfg.stop_line_gap  # where the stop line is
        reach = half + 1.0  # the centroid stops about half a body (and the wall's ellipse) before the line
        result, gap = None, None
        if state == "commit" and enter > 0.0 and speed < cfg.stopped_speed and cfg.yield_at_junctions:
            state = None  # at rest before the area (a human who stopped): a stale commit is checked again
        if state != "commit" and cfg.yield_at_junctions:
            gap = self._gap(area, speed)
            decision_point = speed * speed / (2.0 * cfg.commit_decel) + speed * cfg.commit_time + cfg.commit_buffer
            stop_at = line - reach  # the centroid's station at the stop line
            if gap.ok and (state == "hard" or stop_at <= decision_point or enter <= 0.0):
                state = "commit"
            elif gap.ok:
                state = None  # free to go, not yet committed
            elif enter <= 0.0 and state != "hard":
                state = "commit"  # in the area (it started there): complete the crossing
            elif state == "hard":
                result = self._wall(area, station=area.start + self._hard_at, why="hard")  # keep waiting there
            elif stop_at >= speed * speed / (2.0 * cfg.commit_decel):
                state, result = "yield", self._wall(area, station=line, why="yield")
            else:
                state, result = self._dangerous(area, gap, speed, line, reach)
        self._decision = (area.key, state) if state is not None else None
        self._yielding = state in ("yield", "hard")
        conflict = Conflict(enter=float(enter), exit=float(exit_), committed=state == "commit",
                            stop=None if result is None else float(result[0]))
        return JunctionState(wall=result, conflict=conflict, state=state or "go", gap=gap)

    def _dangerous(self, area, gap, speed: float, line: float, reach: float):
        """See :meth:`_decide`, the dangerous case; returns (state, wall or None)."""
        cfg, p = self.config, getattr(self.env, "params", None) or VehicleParams()
        half = 0.5 * self.env.vehicle.LENGTH
        hard = min(cfg.hard_decel, -p.accel_min)
        cycle = 1.0 / getattr(getattr(self.env, "scenario", None), "policy_frequency", 10.0)
        d_hard = speed * speed / (2.0 * hard) + speed * cycle  # the centroid's stopping distance, one cycle late
        if line - reach >= d_hard:
            return "yield", self._wall(area, station=line, why="hard")  # (1)
        if not gap.exit_free:  # a stopped car after the exit: the ego stops in the area anyway, stop soonest
            self._hard_at = d_hard + reach - area.start
            return "hard", self._wall(area, station=d_hard + reach, why="hard")
        fast = self._profile(area, speed, p.accel_max, area.end + half + 1.0)
        comfortable = self._profile(area, speed, cfg.yield_accel, area.end + half + 1.0)

        def clears(b):
            rear_past = float(np.interp(area.start + b.ego_to + half, *fast))
            front_at = float(np.interp(area.start + b.ego_from - half, *comfortable))
            return rear_past <= b.t_in - cfg.dangerous_margin or front_at >= b.t_out + cfg.dangerous_margin

        if all(clears(b) for b in gap.blockers):
            return "commit", None  # (2)
        first = area.start + min(b.ego_from for b in gap.blockers)
        wall = first - cfg.hard_buffer  # the front stops before the first blocking vehicle's path
        if d_hard <= wall - reach:
            self._hard_at = wall - area.start
            return "hard", self._wall(area, station=wall, why="hard")  # (3)
        return "commit", None  # (4)

    def _wall(self, area, station: float, why: str) -> tuple[float, ObstacleTrack]:
        """(centroid stop station, wall obstacle) with the wall across the lane at ``station``
        (a distance along the ego's route; "hard" walls may stand inside the connector)."""
        env, net = self.env, self.env.road.network
        half = 0.5 * env.vehicle.LENGTH
        reach = half + 1.0
        if why == "hard" and station <= reach:
            station = reach  # never behind the ego's front: the lower level brakes fully instead
        index, s_at = self._locate_along(area.spans, station + area.offset)
        lane = net.lane(index)
        wx, wy = lane.map_points(np.array(s_at))
        wh = float(lane.map_heading(np.array(s_at)))
        ex, ey, eh = map_to_ego(wx, wy, wh, self.ego_pose)
        width = float(lane.widths(np.array(s_at)))
        states = np.tile([float(ex), float(ey), float(eh), 0.0], (len(self.horizon.times), 1))
        return station - reach, ObstacleTrack(ident=-1, length=0.5, width=width, states=states)

    # ---- the conflict area ahead -------------------------------------------------------
    def _area(self) -> _Area | None:
        """The next conflict area on the route within the lookahead: the lanes of the first
        junction ahead, or the one the ego is in, or the one its rear has not left yet."""
        env, cfg = self.env, self.config
        net: LaneNetwork = env.road.network
        pos = env.route_position
        spans = net.chain_ahead(pos.index, pos.longitudinal, cfg.lookahead, env.route_for_chain)
        offset, lanes, start, junction = 0.0, [], None, None
        for span in spans:
            lane = net.lane(span.index)
            if junction is None and lane.meta.junction is not None:
                junction, start = lane.meta.junction, offset - span.s_from
            if junction is not None:
                if lane.meta.junction != junction:
                    break
                lanes.append(span.index)
            offset += span.s_to - span.s_from
        half = 0.5 * env.vehicle.LENGTH
        behind = self._decision[0] if self._decision is not None else None
        if behind is not None and (junction is None or tuple(lanes) != behind):
            # the ego's rear may still be in the area it has just crossed
            last = behind[-1]
            if pos.index in net.successors(last) and pos.longitudinal < half:
                length = sum(net.lane(i).length for i in behind)
                back = [LaneSpan(i, 0.0, net.lane(i).length) for i in behind] + spans
                return _Area(key=behind, lanes=behind, start=-pos.longitudinal - length, end=-pos.longitudinal,
                             spans=back, offset=length, junction=net.lane(last).meta.junction,
                             entry=frozenset(net.predecessors(behind[0])))
        if junction is None:
            return None
        end = start + sum(net.lane(i).length for i in lanes)
        return _Area(key=tuple(lanes), lanes=tuple(lanes), start=start, end=end, spans=spans, offset=0.0,
                     junction=junction, entry=frozenset(net.predecessors(lanes[0])))

    def _profile(self, area, v0: float, accel: float, until: float) -> tuple[np.ndarray, np.ndarray]:
        """(stations, times) of the ego from station 0 along the route: from ``v0`` at
        ``accel`` up to the speed limit and sqrt(lat_max / |kappa|), braking towards slower
        parts at ``yield_decel`` (v0 itself is kept: the ego is where it is)."""
        net, cfg = self.env.road.network, self.config
        lat_max = VehicleParams().lat_max
        ds = 0.5
        st, cap = [], []
        off = -area.offset
        for span in area.spans:
            lane = net.lane(span.index)
            n = max(int(np.ceil((span.s_to - span.s_from) / ds)), 1)
            s = np.linspace(span.s_from, span.s_to, n + 1)[:-1]
            st.append(off + s - span.s_from)
            kappa = np.abs(lane.curvature_at(s))
            cap.append(np.minimum(lane.speed_limit, np.sqrt(lat_max / np.maximum(kappa, 1e-6))))
            off += span.s_to - span.s_from
        st, cap = np.concatenate(st), np.concatenate(cap)
        keep = st >= 0.0
        st, cap = np.concatenate(([0.0], st[keep])), np.concatenate(([cap[keep][0] if keep.any() else cap[-1]], cap[keep]))
        if st[-1] < until:  # the route ends: the last speed holds
            st, cap = np.append(st, until + ds), np.append(cap, cap[-1])
        cap = np.minimum(cap, VehicleParams().speed_max)
        # backward pass at yield_decel, forward pass at accel from v0 (kept)
        d = np.diff(st)
        v2 = cap**2
        for k in range(len(st) - 2, -1, -1):
            v2[k] = min(v2[k], v2[k + 1] + 2.0 * cfg.yield_decel * d[k])
        v = np.empty_like(v2)
        v[0] = v0
        for k in range(1, len(st)):
            v[k] = min(np.sqrt(v2[k]), np.sqrt(v[k - 1] ** 2 + 2.0 * accel * d[k - 1]))
        v = np.maximum(v, 1e-3)
        t = np.concatenate(([0.0], np.cumsum(2.0 * d / (v[1:] + v[:-1]))))
        return st, t

    def _gap(self, area: _Area, speed: float) -> _Gap:
        """Whether the ego may go now (see :meth:`_decide`), and the vehicles that block it."""
        env, cfg = self.env, self.config
        half = 0.5 * env.vehicle.LENGTH
        st, t = self._profile(area, speed, cfg.yield_accel, area.end + half + 1.0)
        t_enter = float(np.interp(area.start - half, st, t)) if area.start - half > 0 else 0.0
        t_exit = float(np.interp(area.end + half, st, t))
        blockers = []
        for v in env.road.vehicles:
            if v is env.vehicle or getattr(v, "lane_index", None) is None:
                continue
            for hit in self._occupancy(v, area, t_exit + cfg.yield_margin):
                if hit.t_in < t_exit + cfg.yield_margin and hit.t_out > t_enter - cfg.yield_margin:
                    blockers.append(hit)
                    break
        exit_free = self._exit_free(area)
        gap = _Gap(ok=not blockers and exit_free, t_enter=t_enter, t_exit=t_exit, blockers=tuple(blockers),
                   exit_free=exit_free)
        return gap

    def _exit_free(self, area: _Area) -> bool:
        """No stopped or slow vehicle on the area's lanes or within the ego's length (plus
        ``exit_space``) after its exit, where the ego would have to stop inside the area."""
        env, cfg = self.env, self.config
        net: LaneNetwork = env.road.network
        room = env.vehicle.LENGTH + cfg.exit_space
        after = net.next_on_route(area.lanes[-1], env.route_for_chain)
        ahead = set(area.lanes) | ({after} if after is not None else set())
        for v in env.road.vehicles:
            if v is env.vehicle or getattr(v, "lane_index", None) not in ahead:
                continue
            if float(getattr(v, "speed", 0.0)) >= cfg.exit_slow_speed:
                continue
            lon, _ = net.lane(v.lane_index).local_coordinates(v.position)
            if v.lane_index in area.lanes and area.start + self._along(area, v.lane_index, lon) > 0.0:
                return False  # stopped inside, ahead of the ego
            if v.lane_index == after and lon - 0.5 * v.LENGTH < room:
                return False
        return True

    def _along(self, area: _Area, index, lon: float) -> float:
        net = self.env.road.network
        k = area.lanes.index(index)
        return sum(net.lane(i).length for i in area.lanes[:k]) + lon

    def _occupancy(self, vehicle, area: _Area, horizon: float) -> list[_Blocker]:
        """When ``vehicle`` is in the conflict with the area, on each way it may drive (its route
        where it decides, every successor where not): (t_in, t_out) of its body at constant speed."""
        net: LaneNetwork = self.env.road.network
        index = vehicle.lane_index
        lon, _ = net.lane(index).local_coordinates(vehicle.position)
        speed = max(float(getattr(vehicle, "speed", 0.0)), 0.0)
        reach = max(speed * horizon, 0.0) + 2.0 * vehicle.LENGTH + 30.0
        half = 0.5 * vehicle.LENGTH
        out = []
        for path in self._ways(vehicle, index, lon, reach):
            dist = -lon  # distance from the vehicle's centroid to the start of the current lane
            for lane_index in path:
                hit = self._crossing(area, lane_index)
                if hit is not None:
                    u_a, u_b, e_a, e_b = hit
                    d_in, d_out = dist + u_a - half, dist + u_b + half  # front in, rear out
                    if d_out > 0.0:
                        if speed < self.config.stopped_speed:
                            t_in, t_out = (0.0, np.inf) if d_in <= 0.0 else (np.inf, np.inf)
                        else:
                            t_in, t_out = max(d_in, 0.0) / speed, d_out / speed
                        out.append(_Blocker(ident=id(vehicle), t_in=t_in, t_out=t_out, ego_from=e_a, ego_to=e_b))
                        break
                dist += net.lane(lane_index).length
                if dist > reach:
                    break
        return out

    def _ways(self, vehicle, index, lon: float, reach: float) -> list[list]:
        """The lane sequences ``vehicle`` may follow from ``lon`` on ``index`` for ``reach`` metres: its route
        where a successor's edge is on it, else every successor (highway-env picks one at random)."""
        net: LaneNetwork = self.env.road.network
        route = getattr(vehicle, "route", None) or []
        edges = {tuple(r[:2]) for r in route}
        out, stack = [], [([index], net.lane(index).length - lon)]
        while stack:
            path, length = stack.pop()
            succ = net.successors(path[-1])
            chosen = [s for s in succ if s[:2] in edges] or succ
            if length >= reach or not chosen or len(path) > 8:
                out.append(path)
                continue
            for nxt in chosen:
                if nxt in path:
                    continue
                stack.append((path + [nxt], length + net.lane(nxt).length))
        return out

    def _crossing(self, area: _Area, lane_index):
        """(u_a, u_b, e_a, e_b): where on ``lane_index`` (its own s) its centre line comes within
        half the area's width plus half the ego's width of the area's centre line, and where
        on the area (from its start) that is; None when it does not or is not a conflicting lane."""
        key = (area.key, lane_index)
        if key in self._crossings:
            return self._crossings[key]
        net: LaneNetwork = self.env.road.network
        lane = net.lane(lane_index)
        hit = None
        if (lane_index not in area.lanes and lane.meta.junction == area.junction
                and not area.entry & set(net.predecessors(lane_index))):
            pts, st = [], []
            off = 0.0
            width = 0.0
            for i in area.lanes:
                a = net.lane(i)
                s = np.linspace(0.0, a.length, max(int(np.ceil(a.length / 0.5)), 2) + 1)
                pts.append(a.map_points(s))
                st.append(off + s)
                off += a.length
                width = max(width, a.width)
            mine, mst = np.concatenate(pts), np.concatenate(st)
            gap = 0.5 * width + 0.5 * self.env.vehicle.WIDTH
            s = np.linspace(0.0, lane.length, max(int(np.ceil(lane.length / 0.5)), 2) + 1)
            other = lane.map_points(s)
            d = np.hypot(other[:, None, 0] - mine[None, :, 0], other[:, None, 1] - mine[None, :, 1])
            close = d < gap
            rows, cols = np.nonzero(close)
            if len(rows):
                hit = (float(s[rows.min()]), float(s[rows.max()]), float(mst[cols.min()]), float(mst[cols.max()]))
        self._crossings[key] = hit
        return hit

    @staticmethod
    def _locate_along(spans: list[LaneSpan], distance: float) -> tuple:
        for span in spans:
            length = span.s_to - span.s_from
            if distance <= length:
                return span.index, span.s_from + max(distance, 0.0)
            distance -= length
        return spans[-1].index, spans[-1].s_to

    # ---- other vehicles ----------------------------------------------------------------
    def obstacles(self) -> tuple[ObstacleTrack, ...]:
        env, cfg = self.env, self.config
        pose = self.ego_pose
        times = self.horizon.times
        tracks = []
        for v in env.nearby_vehicles(cfg.perception)[: cfg.max_obstacles]:
            states = self.predict(v, times)
            x, y, h = map_to_ego(states[:, 0], states[:, 1], states[:, 2], pose)
            tracks.append(ObstacleTrack(ident=id(v), length=float(v.LENGTH), width=float(v.WIDTH),
                                        states=np.column_stack([x, y, h, states[:, 3]])))
        return tuple(tracks)

    def predict(self, vehicle, times: np.ndarray) -> np.ndarray:
        """Map-frame (x, y, heading, v) at ``times``: constant speed along the vehicle's lane
        (and its route, when it has one), keeping its lateral offset.

        A vehicle behind the ego in its lane follows the ego: its prediction stops a gap behind
        the ego's present position instead of driving through it. Keeping the distance is the
        follower's duty; a constant-speed prediction through the ego made every plan infeasible
        while the ego slowed for a turn, and the braking fallback then made it worse."""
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
            out[sel, :2] = ln.map_points(s, -lat)
            out[sel, 2] = ln.map_heading(s)
        out[:, 3] = np.gradient(dist, times) if len(times) > 1 else speed
        out[:, 2] = np.unwrap(out[:, 2])
        return out
