"""OpenDRIVE (.xodr) reader: lane queries in the map frame, a lane graph, routes, a LaneNetwork."""
from hmpc_env.road.opendrive.errors import OpenDriveError
from hmpc_env.road.opendrive.links import LaneRef, classify_turn
from hmpc_env.road.opendrive.map import JunctionLane, OpenDriveMap, load_xodr

__all__ = ["JunctionLane", "LaneRef", "OpenDriveError", "OpenDriveMap", "classify_turn", "load_xodr"]
