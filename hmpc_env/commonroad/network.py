"""A CommonRoad lanelet network as hmpc's :class:`~hmpc_env.road.network.LaneNetwork`.

One highway-env edge per *row*: the lanelets side by side in one driving direction
(``adj_left`` / ``adj_right`` with ``adj_*_same_direction``), ordered left to right, so lane
i - 1 is lane i's left neighbour as everywhere in hmpc. ``successor`` / ``predecessor`` become
lane-level links (``LaneNetwork.connect``); edge ends are shared through the links as in the
OpenDRIVE reader, so highway-env's own route following works too. Lanelets of one row need not
line up in s (a merge, a slip road beside a long lanelet): the adapter projects every lane onto
the route lane's stations, and a neighbour is only one while the marks between them allow it.

Per lanelet: the centre line and width from the left/right bounds (resampled by arc length),
lane changes from the line markings (solid kinds forbid, Sec. 2.1.4), the speed limit from the
traffic signs (``TrafficSignInterpreter``) carried along successors until another sign, and the
junction and turn kind from the ``Intersection`` incomings (inferred from forks that cross
where a file has none).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType, LineMarking
from highway_env.road.lane import LineType

from hmpc_env.commonroad.errors import CommonRoadError
from hmpc_env.road.lanes import LaneMeta, SampledLane, Steps
from hmpc_env.road.network import LaneNetwork
from hmpc_env.road.opendrive.links import classify_turn
from hmpc_env.road.opendrive.network import _Nodes

# lanelets a car does not drive in
NOT_DRIVABLE = frozenset({LaneletType.SIDEWALK, LaneletType.CROSSWALK, LaneletType.BICYCLE_LANE,
                          LaneletType.BORDER, LaneletType.PARKING, LaneletType.RESTRICTED_AREA})
# markings a lane change may not cross
SOLID = frozenset({LineMarking.SOLID, LineMarking.SOLID_SOLID, LineMarking.BROAD_SOLID, LineMarking.CURB})
SPACING = 1.0  # largest distance between centre samples [m]
MIN_WIDTH = 0.5  # tapered lanelet ends [m]

_LINES = {LineMarking.DASHED: LineType.STRIPED, LineMarking.BROAD_DASHED: LineType.STRIPED,
          LineMarking.DASHED_DASHED: LineType.STRIPED, LineMarking.NO_MARKING: LineType.NONE,
          LineMarking.UNKNOWN: LineType.STRIPED}


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))))
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])])


def centre_and_width(lanelet: Lanelet) -> tuple[np.ndarray, np.ndarray]:
    """Centre samples (n, 2) at most SPACING apart and the width (n,) between the bounds."""
    left, right = np.asarray(lanelet.left_vertices, float), np.asarray(lanelet.right_vertices, float)
    length = float(np.hypot(*np.diff(0.5 * (left + right) if len(left) == len(right) else left, axis=0).T).sum())
    n = max(int(np.ceil(length / SPACING)) + 1, 2)
    left, right = _resample(left, n), _resample(right, n)
    return 0.5 * (left + right), np.maximum(np.hypot(*(left - right).T), MIN_WIDTH)


def drivable(lanelet: Lanelet) -> bool:
    return not (set(lanelet.lanelet_type) & NOT_DRIVABLE) or LaneletType.INTERSECTION in lanelet.lanelet_type


def rows(ln: LaneletNetwork, keep: set[int]) -> list[list[int]]:
    """The lanelets of ``keep`` grouped side by side in one direction, each row left to right."""
    by_id = {lan.lanelet_id: lan for lan in ln.lanelets}

    def left_of(lan: Lanelet) -> int | None:
        j = lan.adj_left if lan.adj_left_same_direction else None
        return j if j in keep and by_id[j].adj_right == lan.lanelet_id else None

    def right_of(lan: Lanelet) -> int | None:
        j = lan.adj_right if lan.adj_right_same_direction else None
        return j if j in keep and by_id[j].adj_left == lan.lanelet_id else None

    out, seen = [], set()
    for lid in sorted(keep):
        if lid in seen:
            continue
        cur, guard = lid, 0
        left = left_of(by_id[cur])
        while left is not None and left not in seen and guard < len(keep):
            cur, guard = left, guard + 1
            left = left_of(by_id[cur])
        row: list[int] = []
        nxt: int | None = cur
        while nxt is not None and nxt not in seen:
            row.append(nxt)
            seen.add(nxt)
            nxt = right_of(by_id[nxt])
        out.append(row)
    return out


def check_references(ln: LaneletNetwork, file: str | None = None) -> None:
    """Every successor, predecessor and neighbour a lanelet names exists."""
    ids = {lan.lanelet_id for lan in ln.lanelets}
    for lan in ln.lanelets:
        for what, refs in (("successor", lan.successor), ("predecessor", lan.predecessor),
                           ("adjacentLeft", [lan.adj_left] if lan.adj_left is not None else []),
                           ("adjacentRight", [lan.adj_right] if lan.adj_right is not None else [])):
            for ref in refs:
                if ref not in ids:
                    raise CommonRoadError(f"{what} {ref} is not in the lanelet network", file=file,
                                          element=f"lanelet {lan.lanelet_id}")


def speed_limits(ln: LaneletNetwork, country) -> dict[int, float]:
    """Each lanelet's speed limit [m/s] from its signs, carried along successors to the next sign."""
    from commonroad.scenario.traffic_sign import SupportedTrafficSignCountry
    from commonroad.scenario.traffic_sign_interpreter import TrafficSignInterpreter

    try:
        country = SupportedTrafficSignCountry(country)
    except ValueError:
        country = SupportedTrafficSignCountry.ZAMUNDA
    interp = TrafficSignInterpreter(country, ln)
    own: dict[int, float] = {}
    for lan in ln.lanelets:
        if lan.traffic_signs:
            v = interp.speed_limit(frozenset({lan.lanelet_id}))
            if v is not None and np.isfinite(v) and v > 0:
                own[lan.lanelet_id] = float(v)
    limits = dict(own)
    stack = list(own)
    while stack:
        lid = stack.pop()
        for nxt in ln.find_lanelet_by_id(lid).successor:
            if nxt not in own and limits.get(nxt, np.inf) > limits[lid]:
                limits[nxt] = limits[lid]
                stack.append(nxt)
    return limits


def junctions(ln: LaneletNetwork) -> dict[int, tuple[str, str]]:
    """Lanelet id -> (intersection id, turn kind) for the lanelets leaving an incoming."""
    out: dict[int, tuple[str, str]] = {}
    for inter in ln.intersections:
        for inc in inter.incomings:
            for turn in ("right", "straight", "left"):
                for lid in getattr(inc, f"successors_{turn}") or ():
                    out.setdefault(lid, (str(inter.intersection_id), turn))
    return out


def inferred_junctions(ln: LaneletNetwork, min_overlap: float = 0.5) -> dict[int, tuple[str, str]]:
    """:func:`junctions` for a network without ``Intersection`` elements (CommonRoad 2018b files):
    a lanelet leaving a fork (its predecessor has other successors) whose area overlaps another
    such lanelet from another predecessor by ``min_overlap`` m^2 is a connector, the connectors
    that overlap one another one junction; the turn kind is the heading change along it
    (:func:`hmpc_env.road.opendrive.links.classify_turn`). ZAM_Tjunction-1_18's T-junction, the map of ZAM_Tjunction-1_42
    without its intersection, had no conflict area: the ego turned left without a gap check and
    stopped in an oncoming car's way."""
    by_id = {lan.lanelet_id: lan for lan in ln.lanelets if drivable(lan)}
    forks = [lid for lid, lan in by_id.items()
             if any(len(getattr(by_id.get(p), "successor", ())) > 1 for p in lan.predecessor)]
    shapes = {lid: by_id[lid].polygon.shapely_object for lid in forks}
    nodes = _Nodes()
    conflicting = set()
    for i, a in enumerate(forks):
        for b in forks[i + 1:]:
            if set(by_id[a].predecessor) & set(by_id[b].predecessor):
                continue  # one entry: its branches do not conflict
            if shapes[a].intersection(shapes[b]).area >= min_overlap:
                nodes.union(("end", (str(a), 0, 1)), ("end", (str(b), 0, 1)))
                conflicting |= {a, b}
    out: dict[int, tuple[str, str]] = {}
    for lid in conflicting:
        v = np.asarray(by_id[lid].center_vertices, float)
        a, b = v[min(1, len(v) - 1)] - v[0], v[-1] - v[max(len(v) - 2, 0)]
        kind = classify_turn(float(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))
        out[lid] = (f"inferred-{nodes.find(('end', (str(lid), 0, 1)))[1][0]}", kind)
    return out


def connector_continuations(ln: LaneletNetwork, turns: dict[int, tuple[str, str]],
                            min_overlap: float = 0.5) -> set[int]:
    """The lanelets that carry a junction connector on inside the junction: after a connector (every
    predecessor one, or one of these), no connector or incoming themselves, and overlapping by
    ``min_overlap`` m^2 a lanelet that is none of their predecessors, successors or neighbours
    (another connector crossing them). An intersection names the first lanelet of each turn only:
    USA_Peach's left turn goes on in an unmarked 15.6 m lanelet, a 5 m radius at its end."""
    by_id = {lan.lanelet_id: lan for lan in ln.lanelets if drivable(lan)}
    incoming = {lid for inter in ln.intersections for inc in inter.incomings for lid in inc.incoming_lanelets}
    ids = list(by_id)
    shapes = [by_id[i].polygon.shapely_object for i in ids]
    box = np.array([sh.bounds for sh in shapes]).reshape(-1, 4)  # min x, min y, max x, max y
    out: set[int] = set()
    frontier = [lid for lid in turns if lid in by_id]
    while frontier:
        for b in by_id[frontier.pop()].successor:
            lan = by_id.get(b)
            if lan is None or b in turns or b in out or b in incoming:
                continue
            if not all(p in turns or p in out for p in lan.predecessor):
                continue
            own = {b, *lan.predecessor, *lan.successor, lan.adj_left, lan.adj_right}
            k = ids.index(b)
            near = np.flatnonzero((box[:, 0] <= box[k, 2]) & (box[k, 0] <= box[:, 2])
                                  & (box[:, 1] <= box[k, 3]) & (box[k, 1] <= box[:, 3]))
            if any(ids[j] not in own and shapes[k].intersection(shapes[j]).area >= min_overlap for j in near):
                out.add(b)
                frontier.append(b)
    return out


def to_network(ln: LaneletNetwork, *, default_speed: float, country: str = "ZAM",
               file: str | None = None, extend: float = 0.0) -> LaneNetwork:
    """The lanelet network as a finalized LaneNetwork; ``net.commonroad_lanes`` maps each lanelet
    id to its highway-env lane index and ``net.commonroad_lanelets`` back.

    ``extend`` > 0: each row of lanelets without a successor (where the map ends) is carried on
    straight for that many metres, in the planner's view only (``net.commonroad_extensions``:
    lanelet id -> lane index of its extension): a recorded scene ends where its map does, not
    at a wall, and a goal at the map's end is reached at speed; the checker's road boundary
    (the env's off-road test) still ends there."""
    check_references(ln, file)
    by_id = {lan.lanelet_id: lan for lan in ln.lanelets}
    keep = {lid for lid, lan in by_id.items() if drivable(lan)}
    if not keep:
        raise CommonRoadError("no drivable lanelet", file=file, element="laneletNetwork")
    groups = rows(ln, keep)
    row_of = {lid: k for k, row in enumerate(groups) for lid in row}
    limits = speed_limits(ln, country)
    turns = junctions(ln) if ln.intersections else inferred_junctions(ln)
    passing = overtaking_lanes(ln, groups, keep, turns)
    nodes = _Nodes()
    key = [(f"L{row[0]}", 0, 1) for row in groups]
    links = [(a, b) for a in keep for b in by_id[a].successor if b in keep]
    for a, b in links:
        nodes.union(("end", key[row_of[a]]), ("start", key[row_of[b]]))
    net = LaneNetwork()
    index: dict[int, tuple[str, str, int]] = {}
    copies: dict[int, tuple[str, str, int]] = {}  # oncoming lanelet id -> its overtaking lane
    for k, row in enumerate(groups):
        f, t = nodes.name(("start", key[k])), nodes.name(("end", key[k]))
        if t in net.graph.get(f, {}) or f == t:
            t = f"{t}~{key[k][0]}"
        opposite = passing.get(row[0])
        shift = 0 if opposite is None else 1
        if opposite is not None:  # the oncoming lanelet, driven the row's way, as the row's leftmost lane
            speed = limits.get(row[0], default_speed)
            net.add_lane(f, t, _oncoming_lane(by_id[opposite], by_id[row[0]], len(row) + 1, speed, file))
            copies[opposite] = (f, t, 0)
        for i, lid in enumerate(row):
            net.add_lane(f, t, _lane(by_id[lid], i + shift, len(row) + shift, limits.get(lid, default_speed),
                                     turns.get(lid), file, left_open=opposite is not None))
            index[lid] = (f, t, i + shift)
    for a, b in links:
        net.connect(index[a], index[b])
    for a, lane_a in copies.items():  # an oncoming lanelet's predecessor lies ahead in the row's direction
        for b in by_id[a].predecessor:
            if b in copies and copies[b][0] == lane_a[1]:
                net.connect(lane_a, copies[b])
    extensions: dict[int, tuple[str, str, int]] = {}
    if extend > 0.0:
        for row in groups:
            if any(b in keep for lid in row for b in by_id[lid].successor):
                continue
            f, t = index[row[0]][:2]
            for i, lid in enumerate(row):
                extensions[lid] = (t, f"{t}+", i)
                net.add_lane(t, f"{t}+", _extension(net.lane(index[lid]), extend))
                net.connect(index[lid], extensions[lid])
    net.finalize(infer_links=False)
    net.commonroad_lanes = index
    net.commonroad_lanelets = {v: k for k, v in index.items()}
    net.commonroad_extensions = extensions
    net.commonroad_overtaking = copies
    # lanes that are no connector but carry one on inside its junction (CommonRoadEnv.edge_room)
    net.commonroad_in_junction = {index[lid] for lid in connector_continuations(ln, turns) if lid in index}
    return net


def overtaking_lanes(ln: LaneletNetwork, groups: list[list[int]], keep: set[int],
                     turns: dict[int, tuple[str, str]]) -> dict[int, int]:
    """Row's leftmost lanelet id -> the oncoming lanelet beside it that may be driven to overtake:
    its ``adj_left`` of the opposite direction (each the other's left neighbour), drivable, with
    no solid marking between them and neither in a junction. ZAM_Over's two-lane road has a
    static obstacle across the ego's lane: the oncoming lane is the only way past it."""
    by_id = {lan.lanelet_id: lan for lan in ln.lanelets}
    out = {}
    for row in groups:
        lan = by_id[row[0]]
        j = lan.adj_left
        if j is None or lan.adj_left_same_direction or j not in keep or j in turns or row[0] in turns:
            continue
        opp = by_id[j]
        if opp.adj_left != lan.lanelet_id or opp.adj_left_same_direction:
            continue
        if lan.line_marking_left_vertices in SOLID or opp.line_marking_left_vertices in SOLID:
            continue
        out[row[0]] = j
    return out


def _oncoming_lane(opp: Lanelet, beside: Lanelet, n: int, speed: float, file: str | None) -> SampledLane:
    """The oncoming lanelet ``opp`` driven the other way, as lane 0 of a row of ``n`` lanes beside
    ``beside``: its centre line reversed, changes only back to the right; ``meta.oncoming``."""
    try:
        centre, width = centre_and_width(opp)
    except (ValueError, IndexError) as err:
        raise CommonRoadError(f"bad bounds: {err}", file=file, element=f"lanelet {opp.lanelet_id}") from None
    meta = LaneMeta(road_id=f"{opp.lanelet_id}-", section=0, lane_id=-1, speed_limit=speed,
                    change_left=Steps.constant(False), change_right=Steps.constant(n > 1),
                    junction=None, turn=None, oncoming=True)
    lines = [LineType.CONTINUOUS_LINE, _LINES.get(beside.line_marking_left_vertices, LineType.CONTINUOUS_LINE)]
    try:
        return SampledLane(centre[::-1].copy(), width[::-1].copy(), meta, line_types=lines)
    except ValueError as err:
        raise CommonRoadError(str(err), file=file, element=f"lanelet {opp.lanelet_id}") from None


def _extension(lane: SampledLane, length: float) -> SampledLane:
    """A straight lane of ``length`` from ``lane``'s end, at its end heading and width."""
    end = float(lane.length)
    x, y = (float(c) for c in lane.map_points(np.array(end)))
    h = float(lane.map_heading(np.array(end)))
    s = np.arange(0.0, length + SPACING, SPACING)
    centre = np.column_stack([x + s * np.cos(h), y + s * np.sin(h)])
    meta = dataclasses.replace(lane.meta, road_id=f"{lane.meta.road_id}+", junction=None, turn=None)
    return SampledLane(centre, float(lane.widths(np.array(end))), meta, line_types=lane.line_types)


def _lane(lan: Lanelet, i: int, n: int, speed: float, junction: tuple[str, str] | None,
          file: str | None, left_open: bool = False) -> SampledLane:
    try:
        centre, width = centre_and_width(lan)
    except (ValueError, IndexError) as err:
        raise CommonRoadError(f"bad bounds: {err}", file=file, element=f"lanelet {lan.lanelet_id}") from None
    # the left neighbour of the leftmost lanelet is the oncoming one (overtaking_lanes checked the marks)
    may_left = i > 0 and (left_open or lan.line_marking_left_vertices not in SOLID)
    may_right = i < n - 1 and lan.line_marking_right_vertices not in SOLID
    meta = LaneMeta(road_id=str(lan.lanelet_id), section=0, lane_id=-(i + 1), speed_limit=speed,
                    change_left=Steps.constant(bool(may_left)), change_right=Steps.constant(bool(may_right)),
                    junction=junction[0] if junction else None, turn=junction[1] if junction else None)
    lines = [_LINES.get(lan.line_marking_left_vertices, LineType.CONTINUOUS_LINE),
             _LINES.get(lan.line_marking_right_vertices, LineType.CONTINUOUS_LINE)]
    try:
        return SampledLane(centre, width, meta, line_types=lines)
    except ValueError as err:
        raise CommonRoadError(str(err), file=file, element=f"lanelet {lan.lanelet_id}") from None
