"""Roads with OpenDRIVE-like lane metadata on highway-env's RoadNetwork."""
from hmpc_env.road.lanes import LaneMeta, SampledLane, Steps
from hmpc_env.road.network import DrivingArea, LaneNetwork, LaneSpan, body_corners

__all__ = ["DrivingArea", "LaneMeta", "LaneNetwork", "LaneSpan", "SampledLane", "Steps", "body_corners"]
