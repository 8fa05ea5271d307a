"""Convert an :class:`OpenDriveMap` into the foundation's :class:`LaneNetwork`.

One highway-env edge per (road, lane section, driving direction), its lanes ordered left to
right in the driving direction. Nodes are shared so that the end node of an edge is the start
node of each edge that succeeds it (lane links, including junction connectors); when that
would give two edges the same (from, to) pair, the later one gets a node of its own and only
its lane-level links (``connect``) join it. ``net.opendrive_lanes`` maps each
:class:`LaneRef` to its highway-env lane index.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from highway_env.road.lane import LineType

from hmpc_env.road.lanes import DRIVABLE, LaneMeta, SampledLane, Steps
from hmpc_env.road.network import LaneNetwork
from hmpc_env.road.opendrive.lanes import mark_at, mark_owner
from hmpc_env.road.opendrive.links import LaneRef

if TYPE_CHECKING:
    from hmpc_env.road.opendrive.map import OpenDriveMap

EdgeKey = tuple[str, int, int]  # road, section, direction

MAX_LANE_POINTS = 200_000  # centre samples of one section-lane
MIN_STEP = 0.01  # m of reference s between samples at the finest
UNIFORM_MAX = 4.0  # refinement factor up to which the whole lane is resampled evenly
MAX_LANE_LENGTH = 1e5  # m of lane centre (jumps between geometries included), as parser.MAX_LENGTH

_LINE = {"solid": LineType.CONTINUOUS_LINE, "solid solid": LineType.CONTINUOUS_LINE, "curb": LineType.CONTINUOUS,
         "broken": LineType.STRIPED, "broken broken": LineType.STRIPED, "none": LineType.NONE}


def sample_lane(m: OpenDriveMap, ref: LaneRef, spacing: float = 1.0, max_turn: float = 0.05):
    """Centre points (n, 2), widths (n,) and reference s (n,) of a section-lane, in s order.

    Points are at most ``spacing`` apart and turn at most ``max_turn`` rad between chords.
    """
    road = m.road(ref.road)
    s0, s1 = m.section_range(ref)
    n = max(2, math.ceil((s1 - s0) / (0.5 * spacing)) + 1)
    if n > MAX_LANE_POINTS:
        raise m.error(f"sampling the lane every {0.5 * spacing:g} m would take {n} points (at most "
                      f"{MAX_LANE_POINTS})", element="laneSection", road=ref.road, lane=ref.lane,
                      line=road.lanes.sections[ref.section].line)
    # refine where chords are long or turn fast: the whole lane evenly while that takes at most
    # UNIFORM_MAX times the points (every sample map), else only the intervals that need it (a kink
    # or a jump in the reference line, which no sampling resolves), never below MIN_STEP of s
    n_max = min(MAX_LANE_POINTS, max(n, math.ceil((s1 - s0) / MIN_STEP) + 1))
    s = np.linspace(s0, s1, n)
    uniform = True
    for k in range(3):
        t, w = road.lanes.centre_t(ref.section, ref.lane, s)
        x, y, h = road.plan_view.evaluate(s)
        pts = np.column_stack([x - t * np.sin(h), y + t * np.cos(h)])
        d = np.diff(pts, axis=0)
        chord = np.hypot(d[:, 0], d[:, 1])
        turn = np.abs(np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0]))))
        need = chord / spacing  # per interval; a vertex's turn counts for the intervals either side
        need[:-1] = np.maximum(need[:-1], turn / max_turn)
        need[1:] = np.maximum(need[1:], turn / max_turn)
        need = np.nan_to_num(need, nan=np.inf)
        factor = float(need.max())
        if factor <= 1.0 or len(s) >= n_max or k == 2:
            break
        if uniform and factor <= UNIFORM_MAX:
            s = np.linspace(s0, s1, min(n_max, math.ceil((len(s) - 1) * factor * 1.1) + 1))
            continue
        uniform = False
        ds = np.diff(s)
        pieces = np.where(need > 1.0, np.ceil(np.minimum(need, 64.0) * 1.1), 1.0)
        pieces = np.maximum(1.0, np.minimum(pieces, np.floor(ds / MIN_STEP))).astype(int)
        if pieces.sum() == len(ds) or pieces.sum() + 1 > n_max:
            break
        start = np.repeat(np.arange(len(ds)), pieces)
        j = np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        s = np.append(s[start] + ds[start] * j / pieces[start], s1)
    arc = float(chord.sum())
    if not arc <= MAX_LANE_LENGTH:
        raise m.error(f"the lane centre runs {arc:.4g} m (at most {MAX_LANE_LENGTH:g}) over {s1 - s0:.4g} m of "
                      "reference line: its offset or the reference line jumps", element="laneSection",
                      road=ref.road, lane=ref.lane,
                      line=road.lanes.sections[ref.section].line)
    return pts, w, s


def _steps_along(ref_starts, values, s_samples, arc, direction: int) -> Steps:
    """Re-express a step function of reference s as one of the lane's own driven arc length."""
    ends = list(ref_starts[1:]) + [s_samples[-1]]
    length = arc[-1]
    pieces = []
    for a, b, v in zip(ref_starts, ends, values):
        la, lb = np.interp([a, b], s_samples, arc)
        pieces.append((la if direction > 0 else length - lb, bool(v)))
    pieces.sort()
    merged = [(0.0, pieces[0][1])]
    for start, value in pieces[1:]:
        if value != merged[-1][1]:
            merged.append((float(start), value))
    return Steps(tuple(p[0] for p in merged), tuple(p[1] for p in merged))


def _line_types(m: OpenDriveMap, ref: LaneRef, direction: int):
    sec = m.road(ref.road).lanes.sections[ref.section]
    kinds = []
    for upward in (True, False):  # higher-id border, lower-id border
        mark = mark_at(sec.lanes.get(mark_owner(ref.lane, upward)), 0.0)
        kinds.append(_LINE.get(mark.type, LineType.STRIPED) if mark is not None else LineType.NONE)
    return kinds if direction > 0 else kinds[::-1]  # [left, right] in the driving direction


def _speed(m: OpenDriveMap, ref: LaneRef, default: float) -> float:
    road = m.road(ref.road)
    s0, s1 = m.section_range(ref)
    lane = road.lanes.sections[ref.section].lanes[ref.lane]
    probes = {s0} | {s0 + off for off, _ in lane.speeds if off < s1 - s0} | {s for s, _ in road.speeds if s0 < s < s1}
    values = [m.speed_limit(ref.road, ref.lane, min(p, np.nextafter(s1, s0))) for p in probes]
    finite = [v for v in values if math.isfinite(v)]
    return min(finite) if finite else default


class _Nodes:
    """Union-find over edge ends ("start" | "end", EdgeKey)."""

    def __init__(self):
        self.parent: dict = {}

    def find(self, x):
        self.parent.setdefault(x, x)
        while self.parent[x] != x:
            self.parent[x] = self.parent[self.parent[x]]
            x = self.parent[x]
        return x

    def union(self, a, b) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)

    def name(self, x) -> str:
        end, (road, section, direction) = self.find(x)
        return f"{road}.{section}{'+' if direction > 0 else '-'}.{end}"


def to_network(m: OpenDriveMap, *, lane_types=DRIVABLE, spacing: float = 1.0, default_speed: float = 13.89,
               min_width: float = 0.05) -> LaneNetwork:
    """A :class:`LaneNetwork` of the map's lanes of ``lane_types``, linked lane by lane.

    ``spacing``: largest distance between centre samples [m]; ``default_speed``: the speed limit
    [m/s] of lanes whose map gives none; widths are kept above ``min_width`` (tapered lane ends).
    """
    groups: dict[EdgeKey, list[LaneRef]] = {}
    for ref in m.lane_refs():
        road = m.road(ref.road)
        sec = road.lanes.sections[ref.section]
        if sec.lanes[ref.lane].type not in lane_types or sec.s1 - sec.s0 < 1e-3:
            continue
        groups.setdefault((ref.road, ref.section, m.direction(ref.road, ref.lane)), []).append(ref)
    edge_of = {ref: key for key, refs in groups.items() for ref in refs}
    nodes = _Nodes()
    links = [(a, b) for a, succ in m.graph.successors.items() if a in edge_of for b in succ if b in edge_of]
    for a, b in links:
        nodes.union(("end", edge_of[a]), ("start", edge_of[b]))

    net = LaneNetwork()
    index: dict[LaneRef, tuple[str, str, int]] = {}
    for key in sorted(groups):
        f, t = nodes.name(("start", key)), nodes.name(("end", key))
        if t in net.graph.get(f, {}):  # another edge already joins these nodes
            t = f"{t}~{key[0]}.{key[1]}{'+' if key[2] > 0 else '-'}"
        refs = sorted(groups[key], key=lambda r: -r.lane * key[2])  # leftmost first
        for i, ref in enumerate(refs):
            net.add_lane(f, t, _lane(m, ref, key[2], spacing, default_speed, min_width))
            index[ref] = (f, t, i)
    for a, b in links:
        net.connect(index[a], index[b])
    net.finalize(infer_links=False)
    net.opendrive_lanes = index
    return net


def _lane(m: OpenDriveMap, ref: LaneRef, direction: int, spacing: float, default_speed: float,
          min_width: float) -> SampledLane:
    pts, w, s = sample_lane(m, ref, spacing)
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))))
    starts, perms = m.lane_change_steps(ref)
    road = m.road(ref.road)
    meta = LaneMeta(
        road_id=ref.road, section=ref.section, lane_id=ref.lane,
        speed_limit=_speed(m, ref, default_speed),
        change_left=_steps_along(starts, [p[0] for p in perms], s, arc, direction),
        change_right=_steps_along(starts, [p[1] for p in perms], s, arc, direction),
        direction=direction,
        lane_type=road.lanes.sections[ref.section].lanes[ref.lane].type,
        junction=road.junction,
        turn=m.graph.turns.get(ref),
    )
    if direction < 0:
        pts, w = pts[::-1], w[::-1]
    return SampledLane(pts, np.maximum(w, min_width), meta, line_types=_line_types(m, ref, direction))
