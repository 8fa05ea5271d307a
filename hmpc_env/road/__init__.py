"""Roads with OpenDRIVE-like lane metadata on highway-env's RoadNetwork."""
from hmpc_env.road.lanes import LaneMeta, SampledLane, Steps
from hmpc_env.road.network import DrivingArea, LaneNetwork, LaneSpan
from hmpc_env.road.opendrive import OpenDriveError, load_xodr

__all__ = ["DrivingArea", "LaneMeta", "LaneNetwork", "LaneSpan", "OpenDriveError", "SampledLane", "Steps",
           "load_xodr"]
