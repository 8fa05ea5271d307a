"""The loaded map: lane queries in OpenDRIVE's frame (x east, y north), routing, conversion."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hmpc_env.road.opendrive.errors import OpenDriveError
from hmpc_env.road.opendrive.lanes import LANE_CHANGE_RULES, mark_at, mark_owner, may_cross
from hmpc_env.road.opendrive.links import JunctionLane, LaneGraph, LaneRef, build_lane_graph
from hmpc_env.road.opendrive.parser import Connection, OpenDriveDocument, Road, parse_xodr


class OpenDriveMap:
    """An OpenDRIVE road network. Build with :func:`load_xodr`.

    Queries take a road id (a string, as in the file), a signed lane id and reference-line s
    (a float or an array; results have the shape of s). At a lane-section boundary the later
    section answers. ``lane_change_rule`` says what grants a lane change (see
    :func:`~hmpc_env.road.opendrive.lanes.may_cross`): "attribute" (the marks' laneChange
    attribute, else their type: solid forbids, broken allows), "type" (the type alone), or
    "standard" (the attribute, else "both", as CARLA reads it). ``strict``: what real maps get
    away with (a lane link to a lane that does not exist, a lane without width) raises instead
    of being skipped and listed in ``warnings``; links to missing roads or junctions always raise.
    """

    def __init__(self, document: OpenDriveDocument, lane_change_rule: str = "attribute", strict: bool = False):
        if lane_change_rule not in LANE_CHANGE_RULES:
            raise ValueError(f"lane_change_rule must be one of {LANE_CHANGE_RULES}, got {lane_change_rule!r}")
        self.file = document.file
        self.strict = strict
        self.warnings: list[str] = list(document.warnings)
        self.roads: dict[str, Road] = document.roads
        self.junctions: dict[str, tuple[Connection, ...]] = document.junctions
        self.lane_change_rule = lane_change_rule
        self.graph: LaneGraph = build_lane_graph(self)

    # ---- lookup -------------------------------------------------------------------------
    def road(self, road_id) -> Road:
        try:
            return self.roads[str(road_id)]
        except KeyError:
            raise KeyError(f"{self.file}: no road {road_id!r}") from None

    def direction(self, road_id, lane_id: int) -> int:
        """+1 when the lane is driven along the reference line's s, -1 against it."""
        right_hand = self.road(road_id).rule == "RHT"
        return 1 if (lane_id < 0) == right_hand else -1

    def lane_refs(self) -> list[LaneRef]:
        """Every lane (all types) of every section."""
        return [LaneRef(r.id, k, i) for r in self.roads.values() for k, sec in enumerate(r.lanes.sections)
                for i in sec.ids]

    def section_range(self, ref: LaneRef) -> tuple[float, float]:
        sec = self.road(ref.road).lanes.sections[ref.section]
        return sec.s0, sec.s1

    def _sections(self, road: Road, lane_id: int, s):
        """(s array, section index array), checking the lane exists in each."""
        s = np.asarray(s, dtype=float)
        idx = road.lanes.section_index(s)
        for k in np.unique(idx):
            if lane_id not in road.lanes.sections[k].lanes or lane_id == 0:
                raise KeyError(f"{self.file}: road {road.id} has no lane {lane_id} in the section at "
                               f"s={road.lanes.sections[k].s0}")
        return s, idx

    def _lateral(self, road_id, lane_id: int, s):
        road = self.road(road_id)
        s, idx = self._sections(road, lane_id, s)
        t = np.empty(s.shape)
        w = np.empty(s.shape)
        for k in np.unique(idx):
            m = idx == k
            t[m], w[m] = road.lanes.centre_t(int(k), lane_id, s[m])
        return road, s, t, w

    # ---- queries ------------------------------------------------------------------------
    def reference(self, road_id, s):
        """(x, y, heading) of the road's reference line at s."""
        return self.road(road_id).plan_view.evaluate(s)

    def lane_position(self, road_id, lane_id: int, s, lateral: float = 0.0):
        """(x, y) of the lane centre (plus ``lateral`` metres towards +t) at reference s."""
        road, s, t, _ = self._lateral(road_id, lane_id, s)
        x, y, h = road.plan_view.evaluate(s)
        t = t + lateral
        x, y = x - t * np.sin(h), y + t * np.cos(h)
        return (float(x), float(y)) if s.ndim == 0 else (x, y)

    def lane_width(self, road_id, lane_id: int, s):
        _, s, _, w = self._lateral(road_id, lane_id, s)
        return float(w) if s.ndim == 0 else w

    def lane_type(self, road_id, lane_id: int, s=0.0) -> str:
        road = self.road(road_id)
        k = int(road.lanes.section_index(float(s)))
        self._sections(road, lane_id, float(s))
        return road.lanes.sections[k].lanes[lane_id].type

    def speed_limit(self, road_id, lane_id: int, s=0.0):
        """Speed limit [m/s]: the lane's <speed>, else the road type's; nan when neither says."""
        road = self.road(road_id)
        s_arr, idx = self._sections(road, lane_id, s)
        out = np.full(s_arr.shape, math.nan)
        flat_s, flat_k = s_arr.ravel(), idx.ravel()
        res = out.ravel()
        for j, (sj, k) in enumerate(zip(flat_s, flat_k)):
            sec = road.lanes.sections[k]
            value = None
            for s_off, v in sec.lanes[lane_id].speeds:
                if s_off <= sj - sec.s0 + 1e-9:
                    value = v
            if value is None:
                for s_type, v in road.speeds:
                    if s_type <= sj + 1e-9:
                        value = v
            res[j] = math.nan if value is None else value
        return float(res[0]) if s_arr.ndim == 0 else res.reshape(s_arr.shape)

    def lane_change(self, road_id, lane_id: int, s) -> tuple[bool, bool]:
        """(left allowed, right allowed) at s, left and right in the lane's driving direction.

        Only the road marks decide (the neighbour may be missing or run the other way).
        """
        road = self.road(road_id)
        s = float(s)
        k = int(road.lanes.section_index(s))
        self._sections(road, lane_id, s)
        sec = road.lanes.sections[k]
        ds = s - sec.s0
        perm = {}
        for upward in (True, False):
            owner = mark_owner(lane_id, upward)
            perm[upward] = may_cross(mark_at(sec.lanes.get(owner), ds), owner, upward, self.lane_change_rule)
        if self.direction(road_id, lane_id) > 0:
            return perm[True], perm[False]
        return perm[False], perm[True]

    def lane_change_steps(self, ref: LaneRef) -> tuple[list[float], list[tuple[bool, bool]]]:
        """Mark-record breakpoints (reference s, ascending) of a section-lane, with permissions."""
        road = self.road(ref.road)
        sec = road.lanes.sections[ref.section]
        cuts = {sec.s0}
        for owner in (mark_owner(ref.lane, True), mark_owner(ref.lane, False)):
            lane = sec.lanes.get(owner)
            if lane is not None:
                cuts.update(sec.s0 + m.s for m in lane.marks if 0.0 < m.s < sec.s1 - sec.s0)
        starts = sorted(cuts)
        return starts, [self.lane_change(ref.road, ref.lane, s) for s in starts]

    def lane_at(self, road_id, lane_id: int, s) -> LaneRef:
        road = self.road(road_id)
        k = int(road.lanes.section_index(float(s)))
        self._sections(road, lane_id, float(s))
        return LaneRef(road.id, k, lane_id)

    def successors(self, road_id, lane_id: int, s) -> list[LaneRef]:
        """Lanes that follow, in the driving direction, the section-lane holding s."""
        return list(self.graph.successors.get(self.lane_at(road_id, lane_id, s), ()))

    def predecessors(self, road_id, lane_id: int, s) -> list[LaneRef]:
        return list(self.graph.predecessors.get(self.lane_at(road_id, lane_id, s), ()))

    @property
    def junction_lanes(self) -> tuple[JunctionLane, ...]:
        """Every lane of every junction connecting road, with its turn kind."""
        return self.graph.junction_lanes

    def turn(self, road_id, lane_id: int, s=0.0) -> str | None:
        """"left" | "straight" | "right" for a junction connector lane, else None."""
        return self.graph.turns.get(self.lane_at(road_id, lane_id, s))

    def lane_length(self, ref: LaneRef) -> float:
        return self.graph.lengths[ref]

    # ---- routing and conversion ----------------------------------------------------------
    def route(self, start, goal, **kwargs):
        from hmpc_env.road.opendrive.routing import route
        return route(self, start, goal, **kwargs)

    def route_turns(self, start, turns, **kwargs):
        from hmpc_env.road.opendrive.routing import route_turns
        return route_turns(self, start, turns, **kwargs)

    def to_network(self, **kwargs):
        from hmpc_env.road.opendrive.network import to_network
        return to_network(self, **kwargs)

    def error(self, problem: str, **where) -> OpenDriveError:
        return OpenDriveError(problem, file=self.file, **where)


def load_xodr(path: str | Path, text: str | None = None, *, lane_change_rule: str = "attribute",
              strict: bool = False) -> OpenDriveMap:
    """Load a .xodr file (or its ``text``, then ``path`` only names it) as an :class:`OpenDriveMap`.

    Raises :class:`~hmpc_env.road.opendrive.errors.OpenDriveError` (a ValueError) naming the
    file, element, road, lane and line of anything it cannot use.
    """
    return OpenDriveMap(parse_xodr(path, text, strict), lane_change_rule=lane_change_rule, strict=strict)
