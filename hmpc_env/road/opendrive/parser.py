"""Read the XML of a .xodr file into plain records (lxml; every error names file and line)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

from hmpc_env.road.opendrive.errors import OpenDriveError
from hmpc_env.road.opendrive.geometry import Arc, Line, ParamPoly3, PlanView, Segment, Spiral, poly3
from hmpc_env.road.opendrive.lanes import MPS_PER_UNIT, Cubic, Lane, LaneModel, LaneSection, RoadMark

_REQUIRED = object()
_ANNOTATIONS = {"userData", "include", "dataQuality"}  # children any element may carry
_NEGATIVE_WIDTH_TOL = 0.05  # m; cubic tapers of real maps overshoot zero by a little
# Plausibility bounds, checked at parse time so that no later stage loops, samples or allocates
# without bound (a lane id of 3.5e9 summed widths over 3.5e9 lanes; a 1e308 m road sampled 1e308 points).
MAX_LENGTH = 1e5  # m: road length, s, sOffset and geometry length (100 km)
MAX_COORD = 1e8  # m: |x|, |y| of a geometry
MAX_HEADING = 1e4  # rad
MAX_CURVATURE = 10.0  # 1/m: a 10 cm radius
MAX_COEF = 1e7  # |any other number|: poly3, paramPoly3, width and laneOffset coefficients, ...
MAX_LANE_ID = 100  # |lane id|: lanes per side
MAX_WIDTH = 100.0  # m: a lane's width anywhere in its section
MAX_OFFSET = 1e3  # m: |laneOffset| anywhere on the road
_S_TOL = 1e-6  # m: an s written as -1e-12 by a map tool's rounding is 0
_RANGES = {"length": (0.0, MAX_LENGTH), "s": (-_S_TOL, MAX_LENGTH), "sOffset": (-_S_TOL, MAX_LENGTH),
           "x": (-MAX_COORD, MAX_COORD), "y": (-MAX_COORD, MAX_COORD), "hdg": (-MAX_HEADING, MAX_HEADING),
           "curvature": (-MAX_CURVATURE, MAX_CURVATURE), "curvStart": (-MAX_CURVATURE, MAX_CURVATURE),
           "curvEnd": (-MAX_CURVATURE, MAX_CURVATURE)}
_SAMPLES_PER_CHECK = 4096  # points a width or offset check evaluates at most per piece


@dataclass(frozen=True)
class RoadLink:
    """A road's ``<predecessor>`` or ``<successor>``."""

    element_type: str  # "road" | "junction"
    element_id: str
    contact: str | None  # "start" | "end" (roads only)
    line: int | None = None


@dataclass(frozen=True, eq=False)
class Road:
    id: str
    length: float
    junction: str | None  # junction id when this is a connecting road
    rule: str  # "RHT" | "LHT"
    predecessor: RoadLink | None
    successor: RoadLink | None
    plan_view: PlanView
    lanes: LaneModel
    speeds: tuple[tuple[float, float | None], ...]  # road <type> records: (s, m/s or None)
    line: int | None = None

    def link(self, end: str) -> RoadLink | None:
        return self.predecessor if end == "start" else self.successor


@dataclass(frozen=True)
class Connection:
    id: str
    junction: str
    incoming: str
    connecting: str
    contact: str  # the connecting road's end that touches the incoming road
    lane_links: tuple[tuple[int, int], ...]  # (incoming lane, connecting lane)
    line: int | None = None


@dataclass(frozen=True)
class OpenDriveDocument:
    file: str
    roads: dict[str, Road]
    junctions: dict[str, tuple[Connection, ...]]
    warnings: tuple[str, ...] = ()


class _Reader:
    """Parsing state: the file name for messages."""

    def __init__(self, file: str, strict: bool = False):
        self.file = file
        self.strict = strict
        self.warnings: list[str] = []

    def error(self, problem: str, el=None, road: str | None = None, lane: int | None = None):
        return OpenDriveError(problem, file=self.file, element=None if el is None else el.tag,
                              road=road, lane=lane, line=None if el is None else el.sourceline)

    def num(self, el, name: str, default=_REQUIRED, road=None, lane=None, bounds=None) -> float:
        """The attribute as a finite float within its plausible range (``_RANGES``, else
        ``bounds``, else +/-``MAX_COEF``)."""
        raw = el.get(name)
        if raw is None:
            if default is _REQUIRED:
                raise self.error(f"missing required attribute {name!r}", el, road, lane)
            return default
        try:
            value = float(raw)
        except ValueError:
            raise self.error(f"attribute {name}={raw!r} is not a number", el, road, lane) from None
        if not math.isfinite(value):
            raise self.error(f"attribute {name}={raw!r} is not finite", el, road, lane)
        lo, hi = _RANGES.get(name, (-MAX_COEF, MAX_COEF)) if bounds is None else bounds
        if not lo <= value <= hi:
            raise self.error(f"attribute {name}={raw!r} is outside [{lo:g}, {hi:g}]", el, road, lane)
        return value

    def text(self, el, name: str, road=None, lane=None) -> str:
        raw = el.get(name)
        if raw is None or not raw.strip():
            raise self.error(f"missing required attribute {name!r}", el, road, lane)
        return raw.strip()

    def integer(self, el, name: str, road=None, lane=None, limit: int = MAX_LANE_ID) -> int:
        """A lane id: an integer (written as one or as a float like "-1.0") of at most ``limit``."""
        raw = self.text(el, name, road, lane)
        try:
            value = float(raw)
        except ValueError:
            raise self.error(f"attribute {name}={raw!r} is not an integer", el, road, lane) from None
        if not (math.isfinite(value) and value.is_integer()):
            raise self.error(f"attribute {name}={raw!r} is not an integer", el, road, lane)
        if abs(value) > limit:
            raise self.error(f"attribute {name}={raw!r} is outside [-{limit}, {limit}]", el, road, lane)
        return int(value)

    def speed(self, el, road=None, lane=None) -> float | None:
        raw = (el.get("max") or "").strip().lower()
        unit = (el.get("unit") or "m/s").strip().lower()
        if raw in ("no limit", "nolimit"):
            return math.inf
        if raw in ("", "undefined"):
            return None
        if unit not in MPS_PER_UNIT:
            raise self.error(f"unknown speed unit {unit!r}", el, road, lane)
        value = self.num(el, "max", road=road, lane=lane, bounds=(-math.inf, math.inf))
        if value < 0:
            raise self.error(f"negative speed {value}", el, road, lane)
        return value * MPS_PER_UNIT[unit]

    def cubic(self, records, s_name: str, road=None, lane=None) -> Cubic:
        if not records:
            return Cubic.zero()
        rows = sorted((self.num(r, s_name, 0.0, road, lane), *(self.num(r, k, 0.0, road, lane) for k in "abcd"))
                      for r in records)
        arr = np.array(rows)
        return Cubic(arr[:, 0].copy(), arr[:, 1:].copy())

    # ---- roads --------------------------------------------------------------------------
    def road(self, el) -> Road:
        rid = self.text(el, "id")
        length = self.num(el, "length", road=rid)
        junction = (el.get("junction") or "-1").strip()
        rule = (el.get("rule") or "RHT").strip().upper()
        if rule not in ("RHT", "LHT"):
            raise self.error(f"unknown traffic rule {rule!r}", el, rid)
        link = el.find("link")
        pred = succ = None
        if link is not None:
            pred = self.road_link(link.find("predecessor"), rid)
            succ = self.road_link(link.find("successor"), rid)
        speeds = tuple(sorted(((self.num(t, "s", 0.0, rid), self.speed(t.find("speed"), rid))
                               for t in el.findall("type") if t.find("speed") is not None),
                              key=lambda rec: rec[0]))  # by s alone: a speed may be None
        plan_view = self.plan_view(el, rid, length)
        lanes = self.lanes(el, rid, length)
        return Road(rid, length, None if junction == "-1" else junction, rule, pred, succ, plan_view, lanes,
                    speeds, el.sourceline)

    def road_link(self, el, rid: str) -> RoadLink | None:
        if el is None:
            return None
        kind = (el.get("elementType") or "road").strip()
        if kind not in ("road", "junction"):
            raise self.error(f"unknown elementType {kind!r}", el, rid)
        contact = el.get("contactPoint")
        if contact is not None and contact not in ("start", "end"):
            raise self.error(f"contactPoint must be start or end, got {contact!r}", el, rid)
        return RoadLink(kind, self.text(el, "elementId", rid), contact, el.sourceline)

    def plan_view(self, el, rid: str, length: float) -> PlanView:
        pv = el.find("planView")
        if pv is None:
            raise self.error("missing <planView>", el, rid)
        segments = []
        for k, g in enumerate(pv.findall("geometry")):
            try:
                seg = self.segment(g, rid)
            except OpenDriveError as e:  # name the geometry by its index too
                raise OpenDriveError(f"geometry {k}: {e.problem}", file=e.file, element=e.element, road=e.road,
                                     line=e.line) from None
            if seg.length > 1e-9:
                segments.append(seg)
        if not segments:
            raise self.error("<planView> has no geometry of positive length", pv, rid)
        segments.sort(key=lambda seg: seg.s)
        return PlanView(tuple(segments))

    def segment(self, g, rid: str) -> Segment:
        s, x, y, hdg, length = (self.num(g, k, road=rid) for k in ("s", "x", "y", "hdg", "length"))
        shapes = [c for c in g if isinstance(c.tag, str) and c.tag not in _ANNOTATIONS]
        if len(shapes) != 1:
            raise self.error(f"<geometry> must hold exactly one shape, found {[c.tag for c in shapes]}", g, rid)
        c = shapes[0]
        if c.tag == "line":
            shape = Line()
        elif c.tag == "arc":
            shape = Arc(self.num(c, "curvature", road=rid))
        elif c.tag == "spiral":
            shape = Spiral(self.num(c, "curvStart", road=rid), self.num(c, "curvEnd", road=rid), length)
        elif c.tag == "poly3":
            shape = poly3(*(self.num(c, k, 0.0, rid) for k in "abcd"), length)
        elif c.tag == "paramPoly3":
            p_range = (c.get("pRange") or "normalized").strip()
            if p_range not in ("normalized", "arcLength"):
                raise self.error(f"pRange must be normalized or arcLength, got {p_range!r}", c, rid)
            u = tuple(self.num(c, k, 0.0, rid) for k in ("aU", "bU", "cU", "dU"))
            v = tuple(self.num(c, k, 0.0, rid) for k in ("aV", "bV", "cV", "dV"))
            shape = ParamPoly3(u, v, p_range == "normalized", length)
        else:
            raise self.error(f"unknown geometry <{c.tag}>", c, rid)
        return Segment(s, x, y, hdg, length, shape)

    # ---- lanes --------------------------------------------------------------------------
    def lanes(self, el, rid: str, length: float) -> LaneModel:
        lanes_el = el.find("lanes")
        if lanes_el is None:
            raise self.error("missing <lanes>", el, rid)
        offset_els = lanes_el.findall("laneOffset")
        offset = self.cubic(offset_els, "s", rid)
        self.check_range(offset, offset_els, "s", length, -MAX_OFFSET, MAX_OFFSET, "laneOffset", rid, None)
        sec_els = sorted(lanes_el.findall("laneSection"), key=lambda e: self.num(e, "s", road=rid))
        if not sec_els:
            raise self.error("missing <laneSection>", lanes_el, rid)
        starts = [self.num(e, "s", road=rid) for e in sec_els]
        ends = starts[1:] + [max(length, starts[-1])]
        sections = tuple(self.section(e, rid, s0, s1) for e, s0, s1 in zip(sec_els, starts, ends))
        return LaneModel(offset, sections)

    def section(self, el, rid: str, s0: float, s1: float) -> LaneSection:
        lanes: dict[int, Lane] = {}
        for side, sign in (("left", 1), ("center", 0), ("right", -1)):
            group = el.find(side)
            if group is None:
                continue
            for lane_el in group.findall("lane"):
                lane = self.lane(lane_el, rid, s1 - s0)
                if (sign == 0) != (lane.id == 0) or lane.id * sign < 0:
                    raise self.error(f"lane id {lane.id} does not belong in <{side}>", lane_el, rid, lane.id)
                if lane.id in lanes:
                    raise self.error(f"duplicate lane id {lane.id} in the section at s={s0}", lane_el, rid, lane.id)
                lanes[lane.id] = lane
        if not any(i != 0 for i in lanes):
            raise self.error("lane section without lanes", el, rid)
        return LaneSection(s0, s1, lanes, el.sourceline)

    def lane(self, el, rid: str, sec_length: float) -> Lane:
        lid = self.integer(el, "id", rid)
        widths = el.findall("width")
        if lid != 0 and not widths:
            if el.find("border") is not None:
                raise self.error("<border> lanes are not supported", el, rid, lid)
            err = self.error("missing <width>: taken as 0", el, rid, lid)
            if self.strict:
                raise err
            self.warnings.append(str(err))
        width = self.cubic(widths, "sOffset", rid, lid)
        if lid != 0:
            self.check_width(width, widths, rid, lid, sec_length)
        marks = []
        for m in el.findall("roadMark"):
            change = m.get("laneChange")
            if change is not None and change not in ("increase", "decrease", "both", "none"):
                raise self.error(f"unknown laneChange {change!r}", m, rid, lid)
            kind = " ".join((m.get("type") or "none").replace("-", " ").replace("_", " ").lower().split())
            marks.append(RoadMark(self.num(m, "sOffset", 0.0, rid, lid), kind, change))
        marks.sort(key=lambda m: m.s)
        speeds = []
        for sp in el.findall("speed"):
            value = self.speed(sp, rid, lid)
            if value is not None:
                speeds.append((self.num(sp, "sOffset", 0.0, rid, lid), value))
        link = el.find("link")
        pred = succ = None
        if link is not None:
            p, s = link.find("predecessor"), link.find("successor")
            pred = None if p is None else self.integer(p, "id", rid, lid)
            succ = None if s is None else self.integer(s, "id", rid, lid)
        return Lane(lid, (el.get("type") or "none").strip(), width, tuple(marks), tuple(sorted(speeds)),
                    pred, succ, el.sourceline)

    def check_width(self, width: Cubic, records, rid, lid, sec_length: float) -> None:
        self.check_range(width, records, "sOffset", sec_length, -_NEGATIVE_WIDTH_TOL, MAX_WIDTH, "width", rid, lid)

    def check_range(self, cubic: Cubic, records, s_name: str, length: float, lo: float, hi: float, what: str,
                    rid, lid) -> None:
        """Each piece of ``cubic`` stays within [lo, hi] over its extent (sampled at most every metre,
        at most ``_SAMPLES_PER_CHECK`` points)."""
        if not records:
            return
        ordered = sorted(records, key=lambda r: self.num(r, s_name, 0.0, rid, lid))
        ends = np.append(cubic.starts[1:], max(length, cubic.starts[-1]))
        for k, (a, b) in enumerate(zip(cubic.starts, ends)):
            ds = np.linspace(a, b, int(min(_SAMPLES_PER_CHECK, max(2, b - a + 2))))
            w = cubic(ds)
            if np.min(w) < lo:
                i = int(np.argmin(w))
                problem = "is negative" if what == "width" else f"is below {lo:g} m"
                raise self.error(f"{what} {problem} ({w[i]:.3f} m at s={ds[i]:.2f})", ordered[k], rid, lid)
            if not np.max(w) <= hi:  # also nan
                i = int(np.nanargmax(w)) if np.any(np.isfinite(w)) else 0
                raise self.error(f"{what} exceeds {hi:g} m ({w[i]:.4g} m at s={ds[i]:.2f})", ordered[k], rid, lid)

    # ---- junctions ----------------------------------------------------------------------
    def junction(self, el) -> tuple[str, tuple[Connection, ...]]:
        jid = self.text(el, "id")
        conns = []
        for c in el.findall("connection"):
            if c.get("connectingRoad") is None:
                continue  # direct junctions (linkedRoad) carry no connecting road
            contact = (c.get("contactPoint") or "").strip()
            if contact not in ("start", "end"):
                raise self.error(f"contactPoint must be start or end, got {contact!r}", c)
            links = tuple((self.integer(ll, "from", c.get("incomingRoad")), self.integer(ll, "to", c.get("connectingRoad")))
                          for ll in c.findall("laneLink"))
            conns.append(Connection(str(c.get("id", len(conns))), jid, self.text(c, "incomingRoad"),
                                    self.text(c, "connectingRoad"), contact, links, c.sourceline))
        return jid, tuple(conns)


def parse_xodr(source: str | Path, text: str | bytes | None = None, strict: bool = False) -> OpenDriveDocument:
    """Parse a .xodr file (or ``text`` given for it, ``source`` then only names it).

    ``strict``: what real maps get away with (a lane without width) raises instead of being
    listed in ``warnings``.
    """
    file = str(source)
    reader = _Reader(Path(file).name, strict)
    parser = etree.XMLParser(remove_comments=True, huge_tree=True, resolve_entities=False)
    try:
        if text is None:
            root = etree.parse(file, parser).getroot()
        else:
            root = etree.fromstring(text.encode() if isinstance(text, str) else text, parser)
    except etree.XMLSyntaxError as e:
        raise OpenDriveError(f"malformed XML: {e.msg}", file=reader.file, line=e.lineno) from None
    for el in root.iter():
        if isinstance(el.tag, str) and "}" in el.tag:
            el.tag = el.tag.split("}", 1)[1]
    if root.tag != "OpenDRIVE":
        raise reader.error(f"root element is <{root.tag}>, expected <OpenDRIVE>", root)
    roads: dict[str, Road] = {}
    for el in root.findall("road"):
        road = reader.road(el)
        if road.id in roads:
            raise reader.error(f"duplicate road id {road.id!r}", el, road.id)
        roads[road.id] = road
    if not roads:
        raise reader.error("no <road>", root)
    junctions = dict(reader.junction(el) for el in root.findall("junction"))
    return OpenDriveDocument(reader.file, roads, junctions, tuple(reader.warnings))
