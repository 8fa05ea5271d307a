"""Road builders for the paper's scenarios (Sec. 4.2-4.4) and larger test roads.

Every builder works in the map frame (right-handed, see :mod:`hmpc_env.frames`), uses
right-hand traffic and returns a :class:`BuiltRoad`: a finalized :class:`LaneNetwork` plus
named routes (lists of highway-env lane indices) that scenarios and tests refer to.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import pi

import numpy as np
from highway_env.road.lane import LineType

from hmpc_env.road.geometry import ReferenceLine, reference_line
from hmpc_env.road.lanes import LaneMeta, SampledLane, Steps
from hmpc_env.road.network import LaneNetwork


@dataclass
class BuiltRoad:
    network: LaneNetwork
    routes: dict[str, list] = field(default_factory=dict)


def add_road(net: LaneNetwork, road_id: str, ref: ReferenceLine, *, forward: tuple[str, str] | None,
             backward: tuple[str, str] | None = None, lanes_right: int = 1, lanes_left: int = 0,
             width: float = 3.5, speed_limit: float = 13.9, change_between: bool = True,
             junction: str | None = None, turn: str | None = None, section: int = 0) -> None:
    """Add a road: ``lanes_right`` lanes (ids -1, -2, ...) driving along the reference line as
    edge ``forward`` and ``lanes_left`` (ids 1, 2, ...) driving against it as edge ``backward``.

    ``change_between`` permits changes between lanes of one direction (broken marks); the
    centre line between the directions and the outer edges always forbid it (solid marks).
    """
    for side, count, nodes in ((-1, lanes_right, forward), (1, lanes_left, backward)):
        if count == 0:
            continue
        if nodes is None:
            raise ValueError(f"road {road_id}: {count} lanes on side {side} need an edge (from, to)")
        for k in range(count):  # k = 0 is next to the reference line = leftmost in driving direction
            lane_id = side * (k + 1)
            centre = ref.offset(side * (k + 0.5) * width)
            if side > 0:
                centre = centre[::-1]
            has_left, has_right = k > 0, k < count - 1
            meta = LaneMeta(
                road_id=road_id, section=section, lane_id=lane_id, speed_limit=speed_limit,
                change_left=Steps.constant(has_left and change_between),
                change_right=Steps.constant(has_right and change_between),
                direction=-side, junction=junction, turn=turn,
            )
            if junction is not None:
                lines = [LineType.NONE, LineType.NONE]
            else:
                left = LineType.STRIPED if has_left and change_between else LineType.CONTINUOUS
                right = LineType.NONE if has_right else LineType.CONTINUOUS
                lines = [left, right]
            net.add_lane(nodes[0], nodes[1], SampledLane(centre, width, meta, line_types=lines))


# ---- Scenario I (Sec. 4.2): a crooked two-lane road with one sharp turn ------------------
def overtake_road(lane_width: float = 3.75, speed_limit: float = 12.0, sharp_radius: float = 25.0) -> BuiltRoad:
    """Two lanes, lane change allowed, a gentle S-bend, then a sharp 90-degree turn."""
    k_gentle, k_sharp = 1.0 / 120.0, 1.0 / sharp_radius
    segments = [
        ("line", 60.0),
        ("spiral", 15.0, 0.0, k_gentle), ("arc", 25.0, k_gentle), ("spiral", 15.0, k_gentle, 0.0),
        ("spiral", 15.0, 0.0, -k_gentle), ("arc", 25.0, -k_gentle), ("spiral", 15.0, -k_gentle, 0.0),
        ("line", 30.0),
        ("spiral", 10.0, 0.0, k_sharp),
        ("arc", pi / 2 / k_sharp - 10.0, k_sharp),  # the two 10 m spirals turn 10 * k_sharp rad
        ("spiral", 10.0, k_sharp, 0.0),
        ("line", 40.0),
    ]
    ref = reference_line(segments, step=0.5)
    net = LaneNetwork()
    add_road(net, "main", ref, forward=("start", "end"), lanes_right=2, width=lane_width,
             speed_limit=speed_limit, change_between=True)
    net.finalize()
    return BuiltRoad(net, {"main": [("start", "end", None)]})


# ---- Scenario III (Sec. 4.4): a straight single lane -----------------------------------
def straight_lane_road(length: float = 300.0, lane_width: float = 5.0, speed_limit: float = 6.0) -> BuiltRoad:
    ref = reference_line([("line", length)], start=(0.0, 0.0, 0.0), step=5.0)
    net = LaneNetwork()
    # the lane is centred on y = 0: offset the reference half a lane to the left
    add_road(net, "lane", ReferenceLine(ref.s, ref.x, ref.y + 0.5 * lane_width, ref.heading, ref.kappa),
             forward=("start", "end"), lanes_right=1, width=lane_width, speed_limit=speed_limit)
    net.finalize()
    return BuiltRoad(net, {"main": [("start", "end", 0)]})


# ---- Scenario II (Sec. 4.3) and the grid: four-way junctions ----------------------------
ARMS = {"S": -pi / 2, "E": 0.0, "N": pi / 2, "W": pi}  # direction from the junction centre


def _turn_kind(arm_in: str, arm_out: str) -> str:
    order = ["S", "E", "N", "W"]  # counter-clockwise
    d = (order.index(arm_out) - order.index(arm_in)) % 4
    return {1: "right", 2: "straight", 3: "left"}[d]


def add_junction(net: LaneNetwork, name: str, centre: tuple[float, float], *, lane_width: float,
                 speed_limit: float, arm_length: float | dict[str, float], arms: str = "SENW",
                 inner: float | None = None, roads_for: dict[str, str] | None = None) -> None:
    """A four-way junction with one lane per direction on each arm and every connection.

    Arm A's incoming lane is edge ``(f"{name}{A}far", f"{name}{A}in")``, its outgoing lane
    ``(f"{name}{A}out", f"{name}{A}end")``; the connector from arm A to arm B is
    ``(f"{name}{A}in", f"{name}{B}out")``. ``roads_for`` lets two junctions share an arm road
    (the grid): arms listed there are not built here.
    """
    inner = inner if inner is not None else 2.0 * lane_width  # junction half-size
    cx, cy = centre
    roads_for = roads_for or {}
    for arm in arms:
        if arm in roads_for:
            continue
        a = ARMS[arm]
        length = arm_length[arm] if isinstance(arm_length, dict) else arm_length
        far = (cx + (inner + length) * np.cos(a), cy + (inner + length) * np.sin(a))
        # reference line from the far end towards the junction; incoming drives along it
        ref = reference_line([("line", length)], start=(far[0], far[1], a + pi), step=5.0)
        add_road(net, f"{name}{arm}", ref, forward=(f"{name}{arm}far", f"{name}{arm}in"),
                 backward=(f"{name}{arm}out", f"{name}{arm}end"), lanes_right=1, lanes_left=1,
                 width=lane_width, speed_limit=speed_limit, change_between=False)
    half = 0.5 * lane_width
    for arm_in in arms:
        for arm_out in arms:
            if arm_in == arm_out:
                continue
            kind = _turn_kind(arm_in, arm_out)
            h_in = ARMS[arm_in] + pi  # heading when driving into the junction
            # entry point: right of the incoming reference line
            entry = (cx + inner * np.cos(ARMS[arm_in]) + half * np.cos(h_in - pi / 2),
                     cy + inner * np.sin(ARMS[arm_in]) + half * np.sin(h_in - pi / 2))
            if kind == "straight":
                segs = [("line", 2 * inner)]
            else:
                sign = 1.0 if kind == "left" else -1.0
                radius = inner + sign * half
                segs = [("arc", radius * pi / 2, sign / radius)]
            ref = reference_line(segs, start=(entry[0], entry[1], h_in), step=0.5)
            # the connector's centre *is* the reference line
            meta = LaneMeta(road_id=f"{name}:{arm_in}{arm_out}", section=0, lane_id=-1, speed_limit=speed_limit,
                            change_left=Steps.constant(False), change_right=Steps.constant(False),
                            junction=name, turn=kind)
            net.add_lane(f"{name}{arm_in}in", f"{name}{arm_out}out",
                         SampledLane(np.column_stack([ref.x, ref.y]), lane_width, meta,
                                     line_types=[LineType.NONE, LineType.NONE]))


def left_turn_road(lane_width: float = 5.0, speed_limit: float = 12.0, arm_length: float = 60.0) -> BuiltRoad:
    """Scenario II: two straight roads crossing, one 5 m lane per direction, no lane change."""
    net = LaneNetwork()
    add_junction(net, "J", (0.0, 0.0), lane_width=lane_width, speed_limit=speed_limit, arm_length=arm_length)
    net.finalize()
    routes = {
        "left": [("JSfar", "JSin", 0), ("JSin", "JWout", 0), ("JWout", "JWend", 0)],
        "straight": [("JSfar", "JSin", 0), ("JSin", "JNout", 0), ("JNout", "JNend", 0)],
        "right": [("JSfar", "JSin", 0), ("JSin", "JEout", 0), ("JEout", "JEend", 0)],
        "oncoming": [("JNfar", "JNin", 0), ("JNin", "JSout", 0), ("JSout", "JSend", 0)],
    }
    return BuiltRoad(net, routes)


# ---- (d) a curved three-lane road and a grid of intersections ----------------------------
def curved_multilane_road(lanes: int = 3, lane_width: float = 3.5, speed_limit: float = 15.0) -> BuiltRoad:
    """A three-lane one-way road with alternating curves (the paper's multi-lane roads)."""
    k = 1.0 / 150.0
    segments = [("line", 60.0), ("spiral", 20.0, 0.0, k), ("arc", 60.0, k), ("spiral", 20.0, k, 0.0),
                ("line", 40.0), ("spiral", 20.0, 0.0, -k), ("arc", 60.0, -k), ("spiral", 20.0, -k, 0.0),
                ("line", 100.0)]
    ref = reference_line(segments, step=0.5)
    net = LaneNetwork()
    add_road(net, "main", ref, forward=("start", "end"), lanes_right=lanes, width=lane_width,
             speed_limit=speed_limit, change_between=True)
    net.finalize()
    return BuiltRoad(net, {"main": [("start", "end", None)]})


def intersection_grid(spacing: float = 90.0, lane_width: float = 4.0, speed_limit: float = 12.0,
                      arm_length: float = 50.0) -> BuiltRoad:
    """Two four-way junctions A (west) and B (east) joined by a shared two-way road."""
    net = LaneNetwork()
    inner = 3.0 * lane_width  # junction half-size: right turns of radius 2.5 lane widths
    link = spacing - 2 * inner
    add_junction(net, "A", (0.0, 0.0), lane_width=lane_width, speed_limit=speed_limit,
                 arm_length=arm_length, roads_for={"E": "link"}, inner=inner)
    add_junction(net, "B", (spacing, 0.0), lane_width=lane_width, speed_limit=speed_limit,
                 arm_length=arm_length, roads_for={"W": "link"}, inner=inner)
    # the link: eastbound from A's east exit into B's west entry, westbound back
    ref = reference_line([("line", link)], start=(inner, 0.0, 0.0), step=5.0)
    add_road(net, "link", ref, forward=("AEout", "BWin"), backward=("BWout", "AEin"),
             lanes_right=1, lanes_left=1, width=lane_width, speed_limit=speed_limit, change_between=False)
    net.finalize()
    routes = {
        # from A's south arm right into the link, then left at B
        "east_then_left": [("ASfar", "ASin", 0), ("ASin", "AEout", 0), ("AEout", "BWin", 0),
                           ("BWin", "BNout", 0), ("BNout", "BNend", 0)],
        "straight_through": [("AWfar", "AWin", 0), ("AWin", "AEout", 0), ("AEout", "BWin", 0),
                             ("BWin", "BEout", 0), ("BEout", "BEend", 0)],
    }
    return BuiltRoad(net, routes)
