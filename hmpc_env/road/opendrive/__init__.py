"""OpenDRIVE (.xodr) reader: lane queries in the map frame, a lane graph, routes, a LaneNetwork.

::

    from hmpc_env.road.opendrive import load_xodr

    m = load_xodr("multi_intersections.xodr")       # OpenDriveError (a ValueError) on bad input
    x, y = m.lane_position("196", -1, 60.0)          # lane centre, x east / y north
    m.lane_width("196", -1, s_array)                 # queries take scalars or arrays of s
    m.lane_change("196", -1, 60.0)                   # (left, right) in the driving direction
    m.successors("196", -1, 60.0)                    # [LaneRef(road, section, lane), ...]
    route = m.route_turns(("196", -1, 60.0), ["left"])
    net = m.to_network()                             # hmpc_env.road.LaneNetwork
    route.lane_indices(net)                          # the route as highway-env lane indices

Covered: line, arc, spiral, poly3, paramPoly3 (both pRange kinds, by true arc length);
laneOffset, lane sections, width polynomials, lane types, road marks with sOffset (laneChange
attribute, else the paint), lane and road-type speeds with units, lane/road/junction links
(inferred from geometry where missing), turn kinds, right- and left-hand traffic. Not read:
elevation and superelevation (positions are 2-D), ``<border>`` lanes (rejected), direct
junctions (``linkedRoad``), signals and objects.

Numbers are checked at parse time against plausible ranges (``parser.MAX_*``: lengths and s up
to 100 km, |lane id| up to 100, widths up to 100 m, curvature up to 10 1/m, ...), and lane
sampling is capped (``network.MAX_LANE_POINTS``), so a broken or hostile file gives an
:class:`OpenDriveError` naming the file and the element (road, lane, geometry index, line) instead
of a hang, a huge allocation or another exception type (``tests/opendrive/test_fuzz.py``).

The names below load on first use (PEP 562): importing one submodule (``errors``, ``lanes``)
does not import the rest, nor highway-env.
"""
from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hmpc_env.road.opendrive.errors import OpenDriveError
    from hmpc_env.road.opendrive.links import JunctionLane, LaneRef, classify_turn
    from hmpc_env.road.opendrive.map import OpenDriveMap, load_xodr
    from hmpc_env.road.opendrive.routing import Route, RouteStep

_WHERE = {
    "OpenDriveError": "errors", "JunctionLane": "links", "LaneRef": "links", "classify_turn": "links",
    "OpenDriveMap": "map", "load_xodr": "map", "Route": "routing", "RouteStep": "routing",
}
__all__ = ["JunctionLane", "LaneRef", "OpenDriveError", "OpenDriveMap", "Route", "RouteStep", "classify_turn", "load_xodr"]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
