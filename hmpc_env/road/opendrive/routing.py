"""Lane-level routes on an OpenDRIVE map: shortest by length (Dijkstra), or along given turns.

A route is a sequence of section-lanes, each reached by following a lane link or by a lane
change into the neighbour (where the road marks permit it somewhere in the section). Leaving
a lane along its successor costs the lane's centre-line length; a lane change costs
``change_cost`` metres.
"""
from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hmpc_env.road.lanes import DRIVABLE
from hmpc_env.road.opendrive.links import TURNS, LaneRef

if TYPE_CHECKING:
    from hmpc_env.road.opendrive.map import OpenDriveMap



@dataclass(frozen=True)
class RouteStep:
    lane: LaneRef
    action: str  # "start" | "follow" | "change_left" | "change_right"


@dataclass(frozen=True)
class Route:
    steps: tuple[RouteStep, ...]
    cost: float  # metres, lane changes included at change_cost

    @property
    def lanes(self) -> tuple[LaneRef, ...]:
        return tuple(step.lane for step in self.steps)

    def lane_indices(self, network) -> list[tuple]:
        """The route as highway-env lane indices of ``m.to_network()``: one per edge, lane None
        where the route changes lanes within the edge."""
        out: list[tuple] = []
        for step in self.steps:
            f, t, i = network.opendrive_lanes[step.lane]
            if out and out[-1][:2] == (f, t):
                out[-1] = (f, t, None)
            else:
                out.append((f, t, i))
        return out

    def turns(self, m: OpenDriveMap) -> tuple[str, ...]:
        """Turn kind of each junction entered, in order."""
        out, inside = [], False
        for step in self.steps:
            turn = m.graph.turns.get(step.lane)
            if turn is not None and not inside:
                out.append(turn)
            inside = turn is not None
        return tuple(out)


def lane_length(m: OpenDriveMap, ref: LaneRef) -> float:
    """Centre-line length of a section-lane (cached on the map's graph)."""
    cached = m.graph.lengths.get(ref)
    if cached is None:
        s0, s1 = m.section_range(ref)
        s = np.linspace(s0, s1, max(2, int(np.ceil(s1 - s0)) + 1))
        s[-1] = np.nextafter(s1, s0)  # stay in this section
        x, y = m.lane_position(ref.road, ref.lane, s)
        cached = m.graph.lengths[ref] = float(np.hypot(np.diff(x), np.diff(y)).sum())
    return cached


def neighbour(m: OpenDriveMap, ref: LaneRef, side: str, lane_types=DRIVABLE) -> LaneRef | None:
    """The same-direction lane to the driver's ``side`` ("left" | "right") in the same section."""
    d = m.direction(ref.road, ref.lane)
    step = d if side == "left" else -d  # +1: towards higher ids
    other = ref.lane + step
    if other == 0:
        other += step
    sec = m.road(ref.road).lanes.sections[ref.section]
    lane = sec.lanes.get(other)
    if lane is None or lane.type not in lane_types or m.direction(ref.road, other) != d:
        return None
    return LaneRef(ref.road, ref.section, other)


def _changes(m: OpenDriveMap, ref: LaneRef, lane_types) -> Iterable[tuple[str, LaneRef]]:
    _, perms = m.lane_change_steps(ref)
    for k, side in enumerate(("left", "right")):
        if any(p[k] for p in perms):
            other = neighbour(m, ref, side, lane_types)
            if other is not None:
                yield f"change_{side}", other


def _dijkstra(start: Hashable, is_goal: Callable, expand: Callable) -> tuple[list, float] | None:
    """Shortest path over states; ``expand(state)`` yields (cost, action, next_state)."""
    tie = itertools.count()
    queue = [(0.0, next(tie), start)]
    best = {start: 0.0}
    back: dict = {start: (None, "start")}
    while queue:
        cost, _, state = heapq.heappop(queue)
        if cost > best.get(state, np.inf):
            continue
        if is_goal(state):
            path = []
            while state is not None:
                prev, action = back[state]
                path.append((state, action))
                state = prev
            return path[::-1], cost
        for step_cost, action, nxt in expand(state):
            c = cost + step_cost
            if c < best.get(nxt, np.inf):
                best[nxt] = c
                back[nxt] = (state, action)
                heapq.heappush(queue, (c, next(tie), nxt))
    return None


def _lane_moves(m: OpenDriveMap, ref: LaneRef, change_cost: float, lane_types):
    length = lane_length(m, ref)
    for nxt in m.graph.successors.get(ref, ()):
        if m.road(nxt.road).lanes.sections[nxt.section].lanes[nxt.lane].type in lane_types:
            yield length, "follow", nxt
    for action, other in _changes(m, ref, lane_types):
        yield change_cost, action, other


def route(m: OpenDriveMap, start: tuple, goal: tuple, *, change_cost: float = 10.0,
          lane_types=DRIVABLE) -> Route:
    """Shortest lane-level route from ``start`` = (road, lane, s) to ``goal`` = (road, lane, s).

    The goal's lane may be None (any lane of the road at s) and its s None (any section).
    Raises LookupError when the goal cannot be reached.
    """
    road, lane, s = start
    first = m.lane_at(road, lane, s)
    g_road, g_lane, g_s = goal
    g_road = str(g_road)
    sections = range(len(m.road(g_road).lanes.sections)) if g_s is None else \
        [m.road(g_road).lanes.section_index(float(g_s)).item()]
    targets = {LaneRef(g_road, k, i) for k in sections for i in m.road(g_road).lanes.sections[k].ids
               if g_lane is None or i == g_lane}
    found = _dijkstra(first, targets.__contains__, lambda r: _lane_moves(m, r, change_cost, lane_types))
    if found is None:
        raise LookupError(f"{m.file}: no route from {start} to {goal}")
    path, cost = found
    return Route(tuple(RouteStep(ref, action) for ref, action in path), cost)


def route_turns(m: OpenDriveMap, start: tuple, turns: Sequence[str], *, change_cost: float = 10.0,
                lane_types=DRIVABLE) -> Route:
    """Shortest route from ``start`` = (road, lane, s) that takes ``turns`` at the next junctions.

    ``turns`` like ("left", "straight"): one per junction entered, in order. The route ends on
    the first lane after the last of those junctions. Raises LookupError when impossible.
    """
    turns = tuple(turns)
    bad = [t for t in turns if t not in TURNS]
    if bad:
        raise ValueError(f"turns must be among {TURNS}, got {bad}")
    road, lane, s = start
    first = (m.lane_at(road, lane, s), 0)
    kinds = m.graph.turns

    def expand(state):
        ref, k = state
        for cost, action, nxt in _lane_moves(m, ref, change_cost, lane_types):
            if action != "follow":
                yield cost, action, (nxt, k)
            elif nxt in kinds and ref not in kinds:  # entering a junction
                if k < len(turns) and kinds[nxt] == turns[k]:
                    yield cost, action, (nxt, k + 1)
            else:
                yield cost, action, (nxt, k)

    def is_goal(state):
        ref, k = state
        return k == len(turns) and ref not in kinds

    found = _dijkstra(first, is_goal, expand)
    if found is None:
        raise LookupError(f"{m.file}: no route from {start} taking the turns {turns}")
    path, cost = found
    return Route(tuple(RouteStep(ref, action) for (ref, _), action in path), cost)
