"""The lane-level successor graph of a map, and the turn kind of junction lanes.

A node is one lane of one lane section (:class:`LaneRef`). OpenDRIVE links lanes along the
reference line's s, whatever the driving direction; the graph is built from those links as
undirected contacts between lane *ends*, then oriented by driving direction: a lane driven
against s (positive ids in right-hand traffic) leaves at its section's start, so its
successor is what OpenDRIVE calls its predecessor. Contacts come from lane links between
sections, road links with lane links, and junction connections with laneLinks; where a road
or junction link names no lane link for a lane, the lane is joined to the lanes at the far
end whose centre meets its own (within a third of a lane width).
"""
from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

TURNS = ("left", "straight", "right")

if TYPE_CHECKING:
    from hmpc_env.road.opendrive.map import OpenDriveMap
    from hmpc_env.road.opendrive.parser import Road

STRAIGHT_MAX_TURN = math.radians(35.0)  # |heading change| below this is "straight"


@dataclass(frozen=True, order=True)
class LaneRef:
    """One lane of one lane section."""

    road: str
    section: int
    lane: int


@dataclass(frozen=True)
class JunctionLane:
    """One lane of a junction's connecting road, with the turn it makes."""

    junction: str
    lane: LaneRef
    turn: str  # "left" | "straight" | "right"
    heading_change: float  # rad, counter-clockwise positive, along the driving direction


End = tuple[LaneRef, str]  # a lane and the section end ("start" | "end") in reference s


@dataclass(frozen=True, eq=False)
class LaneGraph:
    successors: dict[LaneRef, tuple[LaneRef, ...]]
    predecessors: dict[LaneRef, tuple[LaneRef, ...]]
    turns: dict[LaneRef, str]
    junction_lanes: tuple[JunctionLane, ...]
    lengths: dict[LaneRef, float] = field(default_factory=dict)  # filled lazily by routing


def classify_turn(heading_change: float, straight_max: float = STRAIGHT_MAX_TURN) -> str:
    """left / straight / right from the heading change (counter-clockwise positive, rad)."""
    if heading_change > straight_max:
        return "left"
    if heading_change < -straight_max:
        return "right"
    return "straight"


class _Builder:
    def __init__(self, m: OpenDriveMap):
        self.m = m
        self.contacts: set[tuple[End, End]] = set()
        self.linked: set[tuple[End, str]] = set()  # (lane end, road) pairs joined by an explicit link
        self.groups: list[tuple[tuple[str, int, str], tuple[str, int, str]]] = []  # for inference
        self._ends: dict = {}

    # ---- helpers ------------------------------------------------------------------------
    def section_at(self, road: Road, end: str) -> int:
        return 0 if end == "start" else len(road.lanes.sections) - 1

    def end_points(self, rid: str, k: int, end: str) -> dict[int, tuple[np.ndarray, float]]:
        """Centre point and width of every lane at one end of a section (cached)."""
        key = (rid, k, end)
        if key not in self._ends:
            road = self.m.roads[rid]
            sec = road.lanes.sections[k]
            s = sec.s0 if end == "start" else sec.s1
            x, y, h = (float(v) for v in road.plan_view.evaluate(s))
            self._ends[key] = {lid: (np.array([x - t * math.sin(h), y + t * math.cos(h)]), w)
                               for lid, (t, w) in road.lanes.layout(k, s).items()}
        return self._ends[key]

    def check_lane(self, road: Road, k: int, lane_id: int, el_line, owner: Road, owner_lane: int,
                   element: str = "link") -> bool:
        """Does the linked lane exist? A dangling lane link is skipped with a warning (real maps
        have them), or raises in strict mode."""
        if lane_id in road.lanes.sections[k].lanes:
            return True
        err = self.m.error(f"lane link to lane {lane_id}, which road {road.id} does not have in the section "
                           f"at s={road.lanes.sections[k].s0}", element=element, road=owner.id, lane=owner_lane,
                           line=el_line)
        if self.m.strict:
            raise err
        self.m.warnings.append(str(err))
        return False

    def add(self, a: End, b: End) -> None:
        if a[0].lane == 0 or b[0].lane == 0:
            return
        self.contacts.add((a, b) if a <= b else (b, a))
        self.linked.update(((a, b[0].road), (b, a[0].road)))

    # ---- contacts -----------------------------------------------------------------------
    def sections(self, road: Road) -> None:
        secs = road.lanes.sections
        for k in range(len(secs) - 1):
            for lid, lane in secs[k].lanes.items():
                if lane.successor is not None and self.check_lane(road, k + 1, lane.successor, lane.line, road, lid):
                    self.add((LaneRef(road.id, k, lid), "end"), (LaneRef(road.id, k + 1, lane.successor), "start"))
            for lid, lane in secs[k + 1].lanes.items():
                if lane.predecessor is not None and self.check_lane(road, k, lane.predecessor, lane.line, road, lid):
                    self.add((LaneRef(road.id, k + 1, lid), "start"), (LaneRef(road.id, k, lane.predecessor), "end"))
            self.groups.append(((road.id, k, "end"), (road.id, k + 1, "start")))

    def road_links(self, road: Road) -> None:
        for end in ("start", "end"):
            link = road.link(end)
            if link is None or link.element_type != "road":
                continue
            other = self.m.roads.get(link.element_id)
            if other is None:
                raise self.m.error(f"link to road {link.element_id!r}, which does not exist",
                                   element="predecessor" if end == "start" else "successor", road=road.id,
                                   line=link.line)
            contact = link.contact or self.nearest_end(road, end, other)
            k, ko = self.section_at(road, end), self.section_at(other, contact)
            for lid, lane in road.lanes.sections[k].lanes.items():
                target = lane.predecessor if end == "start" else lane.successor
                if target is not None and lid != 0 and self.check_lane(other, ko, target, lane.line, road, lid):
                    self.add((LaneRef(road.id, k, lid), end), (LaneRef(other.id, ko, target), contact))
            self.groups.append(((road.id, k, end), (other.id, ko, contact)))

    def nearest_end(self, road: Road, end: str, other: Road) -> str:
        s = np.array([0.0 if end == "start" else road.length])
        x, y, _ = road.plan_view.evaluate(s)
        best = []
        for oend, so in (("start", 0.0), ("end", other.length)):
            xo, yo, _ = other.plan_view.evaluate(np.array([so]))
            best.append((math.hypot(x[0] - xo[0], y[0] - yo[0]), oend))
        return min(best)[1]

    def junctions(self) -> None:
        for jid, conns in self.m.junctions.items():
            for c in conns:
                for rid in (c.incoming, c.connecting):
                    if rid not in self.m.roads:
                        raise self.m.error(f"junction {jid} connection {c.id} names road {rid!r}, which does not "
                                           "exist", element="connection", line=c.line)
                inc, con = self.m.roads[c.incoming], self.m.roads[c.connecting]
                ends = [e for e in ("start", "end") if (lk := inc.link(e)) is not None
                        and lk.element_type == "junction" and lk.element_id == jid]
                if len(ends) != 1:  # undeclared or both ends: the end nearest the connecting road
                    ends = [self.nearest_end(con, c.contact, inc)]
                end = ends[0]
                k, kc = self.section_at(inc, end), self.section_at(con, c.contact)
                for f, t in c.lane_links:
                    if self.check_lane(inc, k, f, c.line, inc, f, "laneLink") and \
                            self.check_lane(con, kc, t, c.line, inc, f, "laneLink"):
                        self.add((LaneRef(inc.id, k, f), end), (LaneRef(con.id, kc, t), c.contact))
                self.groups.append(((inc.id, k, end), (con.id, kc, c.contact)))
        for road in self.m.roads.values():
            for end in ("start", "end"):
                link = road.link(end)
                if link is not None and link.element_type == "junction" and link.element_id not in self.m.junctions:
                    raise self.m.error(f"link to junction {link.element_id!r}, which does not exist",
                                       element="predecessor" if end == "start" else "successor", road=road.id,
                                       line=link.line)

    def infer(self) -> None:
        """Across each road/junction link, join lane ends that have no explicit link to the other
        road to the lanes whose centres meet them."""
        for (ra, ka, ea), (rb, kb, eb) in self.groups:
            side_a = self.open_ends(ra, ka, ea, rb)
            side_b = self.open_ends(rb, kb, eb, ra)
            if not side_a or not side_b:
                continue
            for a, (pa, wa) in side_a.items():
                for b, (pb, wb) in side_b.items():
                    if np.hypot(*(pa - pb)) < max(0.1, min(wa, wb) / 3.0):
                        self.contacts.add((a, b) if a <= b else (b, a))

    def open_ends(self, rid: str, k: int, end: str, other: str) -> dict[End, tuple[np.ndarray, float]]:
        """Lane ends of a section end with no explicit link to road ``other``."""
        return {(LaneRef(rid, k, lid), end): pw for lid, pw in self.end_points(rid, k, end).items()
                if ((LaneRef(rid, k, lid), end), other) not in self.linked}

    # ---- graph --------------------------------------------------------------------------
    def graph(self) -> LaneGraph:
        succ: dict[LaneRef, set[LaneRef]] = defaultdict(set)
        pred: dict[LaneRef, set[LaneRef]] = defaultdict(set)
        for (ra, ea), (rb, eb) in self.contacts:
            exit_a = ea == ("end" if self.m.direction(ra.road, ra.lane) > 0 else "start")
            exit_b = eb == ("end" if self.m.direction(rb.road, rb.lane) > 0 else "start")
            if exit_a and not exit_b:
                succ[ra].add(rb)
                pred[rb].add(ra)
            elif exit_b and not exit_a:
                succ[rb].add(ra)
                pred[ra].add(rb)
        turns, jl = self.turns()
        return LaneGraph({k: tuple(sorted(v)) for k, v in succ.items()},
                         {k: tuple(sorted(v)) for k, v in pred.items()}, turns, jl)

    def turns(self):
        turns: dict[LaneRef, str] = {}
        out = []
        for road in self.m.roads.values():
            if road.junction is None:
                continue
            s = np.linspace(0.0, road.length, max(2, int(road.length) + 2))
            heading = np.unwrap(road.plan_view.evaluate(s)[2])
            change = float(heading[-1] - heading[0])
            for k, sec in enumerate(road.lanes.sections):
                for lid in sec.ids:
                    dh = change * self.m.direction(road.id, lid)
                    ref = LaneRef(road.id, k, lid)
                    turns[ref] = classify_turn(dh)
                    out.append(JunctionLane(road.junction, ref, turns[ref], dh))
        return turns, tuple(out)


def build_lane_graph(m: OpenDriveMap) -> LaneGraph:
    b = _Builder(m)
    for road in m.roads.values():
        b.sections(road)
        b.road_links(road)
    b.junctions()
    b.infer()
    return b.graph()
