"""Roads with OpenDRIVE-like lane metadata on highway-env's RoadNetwork.

The names below load on first use (PEP 562), so that importing a submodule such as
``hmpc_env.road.opendrive.errors`` does not import highway-env."""
from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hmpc_env.road.lanes import LaneMeta, SampledLane, Steps
    from hmpc_env.road.network import DrivingArea, LaneNetwork, LaneSpan
    from hmpc_env.road.opendrive import OpenDriveError, load_xodr

_WHERE = {
    "LaneMeta": "hmpc_env.road.lanes", "SampledLane": "hmpc_env.road.lanes", "Steps": "hmpc_env.road.lanes",
    "DrivingArea": "hmpc_env.road.network", "LaneNetwork": "hmpc_env.road.network",
    "LaneSpan": "hmpc_env.road.network",
    "OpenDriveError": "hmpc_env.road.opendrive", "load_xodr": "hmpc_env.road.opendrive",
}
__all__ = ["DrivingArea", "LaneMeta", "LaneNetwork", "LaneSpan", "OpenDriveError", "SampledLane", "Steps", "load_xodr"]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(import_module(_WHERE[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
