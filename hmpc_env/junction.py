"""The junction rule (Sec. 3.1.4, "stop ... to wait"): gap acceptance before a junction's
conflict area, a stop line while the ego yields, a latched commit once it goes.

It reads the simulator (the other vehicles' lanes, routes and speeds), so it lives in
``hmpc_env`` beside the adapter, which puts its result into the planner's input:
``RoadView.conflict`` (:class:`planners.types.Conflict`) and the stop line as a stationary
virtual obstacle. It keeps the decision of the last cycles (a commit is latched), and forgets
it on a new episode (:meth:`JunctionRule.reset`, or by itself when the env's road or ego are
new objects or its time goes back).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from hmpc_env.frames import map_to_ego
from hmpc_env.road.network import LaneNetwork, LaneSpan
from hmpc_env.vehicles import recorded_accel
from planners.types import Conflict, Horizon, ObstacleTrack, VehicleParams


class JunctionDecision(Enum):
    """What the junction rule decided at the area ahead (see :meth:`JunctionRule._decide`)."""

    GO = "go"  # the gap is open, not yet committed: free to go, decided again next cycle
    COMMIT = "commit"  # going through, latched until the ego's rear has left the area
    YIELD = "yield"  # waiting behind the stop line
    HARD = "hard"  # the dangerous case: stopping hard, maybe inside the connector, and waiting there


@dataclass(frozen=True)
class JunctionState:
    """The junction rule's outcome for one cycle (:meth:`PlannerAdapter.junction`)."""

    wall: tuple[float, ObstacleTrack] | None = None  # (centroid stop station, stop line) while yielding
    conflict: Conflict | None = None  # the next conflict area in view, for RoadView.conflict
    state: JunctionDecision | None = None  # None: no conflict area in view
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
    # a recorded vehicle's: where its body comes near the ego's (its centre's nearest points on the
    # area, give or take half its length, within ego_from..ego_to: every area point within reach of
    # its centre counts the lateral reach along the line as well, 5 m each way on a crossing); the
    # gap check times the ego over it, a hard stop keeps short of ego_from. None: a predicted one
    near: tuple[float, float] | None = None


@dataclass(frozen=True)
class _Gap:
    ok: bool
    t_enter: float
    t_exit: float
    blockers: tuple
    exit_free: bool


class JunctionRule:
    """The junction rule of one env; see the module docstring and :meth:`_decide`."""

    def __init__(self, env, config, horizon: Horizon, ego_pose: Callable[[], tuple[float, float, float]]):
        self.env = env
        self.config = config
        self.horizon = horizon
        self._pose = ego_pose
        self._last_time = 0.0
        self._crossings: dict = {}  # (area lanes, lane) -> where they conflict, see _crossing
        self._lines: dict = {}  # area lanes -> its centre line, see _area_line
        self._hard_at = 0.0
        self.reset()

    @property
    def ego_pose(self) -> tuple[float, float, float]:
        return self._pose()

    @property
    def params(self) -> VehicleParams:
        """The ego's parameters (the env's, which the planner's vehicle is too)."""
        return getattr(self.env, "params", None) or VehicleParams()

    def reset(self) -> None:
        """Forget the junction decisions of the last episode (call on every env reset; a new
        episode is also detected by itself, by the env's road or ego being new objects)."""
        self._decision: tuple[tuple, JunctionDecision] | None = None  # (area key, decision other than GO) of the area ahead
        self._episode = (getattr(self.env, "road", None), getattr(self.env, "vehicle", None))
        self._yielding = False  # a stop line is up
        self._cycle = None
        self._crossings = {}
        self._lines = {}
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
        during [t_enter - yield_margin, t_exit + yield_margin], a recorded one (its future
        exact) while the ego's body is on the stretch of the area its path comes near, with
        yield_margin either side (the ego's front there as soon as at accel_max, its rear gone
        no later than at yield_accel); a stopped one blocks when it is in it already. A stopped
        or slow vehicle within the ego's length after the exit also blocks (the ego would have
        to stop inside).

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
            state = JunctionDecision.COMMIT  # the rule is off: the ego never yields, so it always goes through
        speed = float(env.vehicle.speed)
        line = area.start - cfg.stop_line_gap  # where the stop line is
        reach = half + 1.0  # the centroid stops about half a body (and the wall's ellipse) before the line
        result, gap = None, None
        if state is JunctionDecision.COMMIT and enter > 0.0 and speed < cfg.stopped_speed and cfg.yield_at_junctions:
            state = None  # at rest before the area (a human who stopped): a stale commit is checked again
        if state is not JunctionDecision.COMMIT and cfg.yield_at_junctions:
            gap = self._gap(area, speed)
            decision_point = speed * speed / (2.0 * cfg.commit_decel) + speed * cfg.commit_time + cfg.commit_buffer
            stop_at = line - reach  # the centroid's station at the stop line
            if gap.ok and (state is JunctionDecision.HARD or stop_at <= decision_point or enter <= 0.0):
                state = JunctionDecision.COMMIT
            elif gap.ok:
                state = None  # free to go, not yet committed
            elif enter <= 0.0 and state is not JunctionDecision.HARD:
                state = JunctionDecision.COMMIT  # in the area (it started there): complete the crossing
            elif state is JunctionDecision.HARD:
                result = self._wall(area, station=area.start + self._hard_at, why=JunctionDecision.HARD)  # keep waiting there
            elif stop_at >= speed * speed / (2.0 * cfg.commit_decel) and not self._run_into(area, stop_at, speed):
                state, result = JunctionDecision.YIELD, self._wall(area, station=line, why=JunctionDecision.YIELD)
            else:
                state, result = self._dangerous(area, gap, speed, line, reach)
        self._decision = (area.key, state) if state is not None else None
        self._yielding = state in (JunctionDecision.YIELD, JunctionDecision.HARD)
        conflict = Conflict(enter=float(enter), exit=float(exit_), committed=state is JunctionDecision.COMMIT,
                            stop=None if result is None else float(result[0]))
        return JunctionState(wall=result, conflict=conflict, state=state or JunctionDecision.GO, gap=gap)

    def _dangerous(self, area, gap, speed: float, line: float,
                   reach: float) -> tuple[JunctionDecision, tuple[float, ObstacleTrack] | None]:
        """See :meth:`_decide`, the dangerous case; returns (decision, wall or None)."""
        cfg, p = self.config, self.params
        half = 0.5 * self.env.vehicle.LENGTH
        hard = min(cfg.hard_decel, -p.accel_min)
        cycle = 1.0 / getattr(getattr(self.env, "scenario", None), "policy_frequency", 10.0)
        d_hard = speed * speed / (2.0 * hard) + speed * cycle  # the centroid's stopping distance, one cycle late
        if line - reach >= d_hard and not self._run_into(area, line - reach, speed):
            return JunctionDecision.YIELD, self._wall(area, station=line, why=JunctionDecision.HARD)  # (1)
        if not gap.exit_free:  # a stopped car after the exit: the ego stops in the area anyway, stop soonest
            self._hard_at = d_hard + reach - area.start
            return JunctionDecision.HARD, self._wall(area, station=d_hard + reach, why=JunctionDecision.HARD)
        fast = self._profile(area, speed, p.accel_max, area.end + half + 1.0)
        comfortable = self._profile(area, speed, cfg.yield_accel, area.end + half + 1.0)

        def clears(b):
            rear_past = float(np.interp(area.start + b.ego_to + half, *fast))
            front_at = float(np.interp(area.start + b.ego_from - half, *comfortable))
            return rear_past <= b.t_in - cfg.dangerous_margin or front_at >= b.t_out + cfg.dangerous_margin

        if all(clears(b) for b in gap.blockers):
            return JunctionDecision.COMMIT, None  # (2)
        first = area.start + min(b.ego_from for b in gap.blockers)
        wall = first - cfg.hard_buffer  # the front stops before the first blocking vehicle's path
        if d_hard <= wall - reach and not self._run_into(area, wall - reach, speed):
            self._hard_at = wall - area.start
            return JunctionDecision.HARD, self._wall(area, station=wall, why=JunctionDecision.HARD)  # (3)
        return JunctionDecision.COMMIT, None  # (4)

    def _run_into(self, area: _Area, station: float, speed: float = 0.0, wait: float = 5.0, dt: float = 0.1) -> bool:
        """Whether a recorded vehicle (``predict_map``: it does not react) comes within
        ``run_into_gap`` of the ego's body, within ``wait`` seconds, while the ego brakes from
        ``speed`` at ``commit_decel`` or more (more when ``station``, a centroid distance along the
        route, needs it) and then waits where it stopped, at ``station`` at the latest: a stop there
        is no safer than going (simulated drivers react, and are predicted to stop behind). Checked
        while braking too: a recorded follower 12 m behind drove into the ego braking for a stop
        inside FRA_Anglet's junction."""
        env, cfg = self.env, self.config
        recorded = [v for v in env.road.vehicles if v is not env.vehicle and getattr(v, "predict_map", None) is not None
                    and getattr(v, "lane_index", None) is not None]
        if not recorded:
            return False
        times = np.arange(0.0, wait + dt, dt)
        along = np.full(len(times), max(station, 0.0))
        if speed > 0.1 and station > 0.0:
            decel = max(cfg.commit_decel, speed * speed / (2.0 * station))
            t = np.minimum(times, speed / decel)
            along = np.minimum(speed * t - 0.5 * decel * t * t, station)
        poses = {}
        for s in np.unique(along):
            index, s_at = self._locate_along(area.spans, float(s) + area.offset)
            lane = env.road.network.lane(index)
            x, y = lane.map_points(np.array(s_at))
            poses[float(s)] = (float(x), float(y), float(lane.map_heading(np.array(s_at))))
        for v in recorded:
            st = v.predict_map(times)
            near_x = 0.5 * (env.vehicle.LENGTH + v.LENGTH) + cfg.run_into_gap
            near_y = 0.5 * (env.vehicle.WIDTH + v.WIDTH)
            for k in np.flatnonzero(np.isfinite(st[:, 0])):
                dx, dy, _ = map_to_ego(st[k, 0], st[k, 1], st[k, 2], poses[float(along[k])])
                if abs(dx) < near_x and abs(dy) < near_y:
                    return True
        return False

    def _wall(self, area, station: float, why: JunctionDecision) -> tuple[float, ObstacleTrack]:
        """(centroid stop station, wall obstacle) with the wall across the lane at ``station``
        (a distance along the ego's route; HARD walls may stand inside the connector)."""
        env, net = self.env, self.env.road.network
        half = 0.5 * env.vehicle.LENGTH
        reach = half + 1.0
        if why is JunctionDecision.HARD and station <= reach:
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
        lat_max = self.params.lat_max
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
        cap = np.minimum(cap, self.params.speed_max)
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
        fast = None
        blockers = []
        for v in env.road.vehicles:
            if v is env.vehicle or getattr(v, "lane_index", None) is None:
                continue
            for hit in self._occupancy(v, area, t_exit + cfg.yield_margin):
                e_in, e_out = t_enter, t_exit  # a predicted vehicle: the ego's whole crossing
                if hit.near is not None:
                    # a recorded one knows its future (exact, as in eq. (15)'s ellipse): the ego's body
                    # is on the stretch of the area its path comes near from its front reaching it to
                    # its rear leaving it, not for its whole crossing (ZAM_Tjunction-1_18's 25 m left
                    # turn: two cars crossing its far part 7.5 s and 9.3 s later kept it waiting until
                    # its goal had closed); the front may be there as soon as at full acceleration
                    # (v_ref is the speed limit: a committed ego takes it at accel_max), the rear
                    # gone no later than at yield_accel
                    front = area.start + hit.near[0] - half
                    if fast is None:
                        fast = self._profile(area, speed, self.params.accel_max, area.end + half + 1.0)
                    e_in = float(np.interp(front, *fast)) if front > 0.0 else 0.0
                    e_out = float(np.interp(area.start + hit.near[1] + half, st, t))
                if hit.t_in < e_out + cfg.yield_margin and hit.t_out > e_in - cfg.yield_margin:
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
        where it decides, every successor where not): (t_in, t_out) of its body at constant speed,
        or accelerating as it does now up to its target speed (:func:`_time_to`)."""
        if getattr(vehicle, "predict_map", None) is not None:  # a replayed recording knows its future
            return self._recorded_occupancy(vehicle, area, horizon)
        net: LaneNetwork = self.env.road.network
        index = vehicle.lane_index
        lon, _ = net.lane(index).local_coordinates(vehicle.position)
        speed = max(float(getattr(vehicle, "speed", 0.0)), 0.0)
        # a moving vehicle below its target speed (a queue moving off) may arrive sooner than at its
        # present speed: it is taken to speed up at its present acceleration, at least other_accel,
        # up to its target speed (a creeping car 7 m off the conflict moved off at 1.4 m/s^2 just
        # after the ego had committed on its 0.47 m/s)
        accel = max(recorded_accel(vehicle), self.config.other_accel)
        top = max(float(getattr(vehicle, "target_speed", speed) or speed), speed)
        near = self.config.other_accel_within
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
                            a = accel if d_in <= near else 0.0  # near the conflict a creeping car may move off
                            t_in, t_out = _time_to(max(d_in, 0.0), speed, a, top), _time_to(d_out, speed, a, top)
                        out.append(_Blocker(ident=id(vehicle), t_in=t_in, t_out=t_out, ego_from=e_a, ego_to=e_b))
                        break
                dist += net.lane(lane_index).length
                if dist > reach:
                    break
        return out

    def _recorded_occupancy(self, vehicle, area: _Area, horizon: float, dt: float = 0.1) -> list[_Blocker]:
        """(t_in, t_out) of a recorded vehicle (``predict_map``: its own future) in the area: while
        its centre is within half the area's width, half the ego's and half its own length of the
        area's centre line, crossing it (heading more than 45 deg off the area's there: one driving
        along the area is a lead or a follower, the MPCC's to keep clear of)."""
        times = np.arange(0.0, horizon + dt, dt)
        st = vehicle.predict_map(times)
        pts, stations, heading, width = self._area_line(area)
        reach = 0.5 * width + 0.5 * self.env.vehicle.WIDTH + 0.5 * float(vehicle.LENGTH)
        d = np.hypot(st[:, 0, None] - pts[None, :, 0], st[:, 1, None] - pts[None, :, 1])
        d = np.where(np.isfinite(d), d, np.inf)  # absent before its recording starts
        nearest = np.argmin(d, axis=1)
        crossing = np.abs(np.cos(st[:, 2] - heading[nearest])) < np.sqrt(0.5)
        close = (d[np.arange(len(times)), nearest] < reach) & crossing
        if not close.any():
            return []
        k = np.nonzero(close)[0]
        cols = np.nonzero((d[k] < reach).any(axis=0))[0]
        along, half = stations[nearest[k]], 0.5 * float(vehicle.LENGTH)
        t_out = float(times[k[-1]] + dt) if k[-1] < len(times) - 1 else np.inf
        wide = (float(stations[cols.min()]), float(stations[cols.max()]))
        near = (max(float(along.min()) - half, wide[0]), min(float(along.max()) + half, wide[1]))
        return [_Blocker(ident=id(vehicle), t_in=float(times[k[0]]), t_out=t_out, ego_from=wide[0], ego_to=wide[1],
                         near=near)]

    def _area_line(self, area: _Area) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The area's centre line every 0.5 m: map points, stations from the area's start,
        headings, and the widest of its lanes (cached per area)."""
        if area.key not in self._lines:
            net: LaneNetwork = self.env.road.network
            pts, st, hd = [], [], []
            off, width = 0.0, 0.0
            for i in area.lanes:
                a = net.lane(i)
                s = np.linspace(0.0, a.length, max(int(np.ceil(a.length / 0.5)), 2) + 1)
                pts.append(a.map_points(s))
                st.append(off + s)
                hd.append(a.map_heading(s))
                off += a.length
                width = max(width, a.width)
            self._lines[area.key] = (np.concatenate(pts), np.concatenate(st), np.concatenate(hd), width)
        line: tuple[np.ndarray, np.ndarray, np.ndarray, float] = self._lines[area.key]
        return line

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
            mine, mst, _, width = self._area_line(area)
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


def _time_to(d: float, v: float, a: float, top: float) -> float:
    """Time to travel d from speed v > 0 at acceleration a >= 0 until the speed top, then at top."""
    if a <= 0.0 or top <= v:
        return d / v
    t1 = (top - v) / a
    d1 = v * t1 + 0.5 * a * t1 * t1
    if d <= d1:
        return float((-v + np.sqrt(v * v + 2.0 * a * d)) / a)
    return t1 + (d - d1) / top
