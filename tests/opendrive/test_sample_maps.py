"""The sample maps (packaged, and $HMPC_MAPS_DIR's) load fast, route, and convert to a LaneNetwork
(no carla needed)."""
import time

import numpy as np
import pytest
from xodr_samples import sample_map, sample_maps

from hmpc_env.road.opendrive import load_xodr

MAPS = sample_maps()


def test_town01_loads_within_two_seconds():
    path = sample_map("Town01.xodr")
    if path is None:
        pytest.skip("Town01 absent (set HMPC_MAPS_DIR)")
    t = time.perf_counter()
    m = load_xodr(path)
    assert time.perf_counter() - t <= 2.0
    assert len(m.roads) == 122 and m.speed_limit("0", -1, 1.0) == pytest.approx(25 * 0.44704)  # 25 mph


def test_left_turn_route_on_multi_intersections():
    path = sample_map("multi_intersections.xodr")  # shipped with the package
    m = load_xodr(path)
    route = m.route_turns(("196", -1, 5.0), ["left"])
    assert route.turns(m) == ("left",)
    assert m.turn(route.lanes[-2].road, route.lanes[-2].lane) == "left"
    assert m.road(route.lanes[-1].road).junction is None
    # the shortest route to the same place takes the same way
    goal = route.lanes[-1]
    assert m.route(("196", -1, 5.0), (goal.road, goal.lane, None)).lanes == route.lanes


@pytest.mark.parametrize("path", MAPS, ids=[p.stem for p in MAPS])
def test_every_map_converts_with_chained_edges(path):
    m = load_xodr(path)
    net = m.to_network()
    assert net.lane_indices
    for idx in net.lane_indices:
        lane = net.get_lane(idx)
        assert np.all(np.diff(lane.s_samples) <= 1.0 + 1e-9)
        for nxt in net.successors(idx):
            assert nxt[0] == idx[1] or "~" in idx[1]  # the successor edge starts where this one ends
            gap = lane.position(lane.length, 0.0) - net.get_lane(nxt).position(0.0, 0.0)
            assert np.hypot(*gap) < 0.05
