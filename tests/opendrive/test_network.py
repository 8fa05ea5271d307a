"""Conversion to the foundation's LaneNetwork: edges, order, chaining, metadata, frames."""
import math

import numpy as np
import pytest
from xodr_samples import document, geometry, lane, road, section, tee_junction, write

from hmpc_env.road.opendrive import LaneRef, load_xodr


@pytest.fixture
def tee(tmp_path):
    return load_xodr(write(tmp_path, tee_junction()))


def test_edges_chain_through_the_junction(tee):
    net = tee.to_network()
    idx = net.opendrive_lanes
    a_in, a_out = idx[LaneRef("A", 0, -1)], idx[LaneRef("A", 0, 1)]
    assert a_in[:2] != a_out[:2]  # one edge per driving direction
    succ = net.successors(a_in)
    assert sorted(succ) == sorted(idx[LaneRef(c, 0, -1)] for c in "LRS")
    assert all(s[0] == a_in[1] for s in succ)  # successor edges start at this edge's end node
    assert net.successors(idx[LaneRef("L", 0, -1)]) == [idx[LaneRef("C", 0, -1)]]
    assert net.get_lane(idx[LaneRef("L", 0, -1)]).meta.turn == "left"
    assert net.get_lane(idx[LaneRef("L", 0, -1)]).meta.junction == "9"


def test_lanes_are_sampled_in_the_driving_direction_in_the_sim_frame(tee):
    net = tee.to_network()
    lane = net.get_lane(net.opendrive_lanes[LaneRef("A", 0, 1)])  # drives west at y = +1.5
    assert lane.length == pytest.approx(100.0)
    assert lane.position(0.0, 0.0) == pytest.approx((100.0, -1.5))  # sim y is map -y
    assert lane.position(100.0, 0.0) == pytest.approx((0.0, -1.5))
    assert lane.meta.direction == -1 and lane.meta.lane_id == 1
    left = net.get_lane(net.opendrive_lanes[LaneRef("L", 0, -1)])
    assert np.all(np.diff(left.s_samples) <= 1.0 + 1e-9)
    assert left.length == pytest.approx(11.5 * math.pi / 2, rel=2e-4)  # lane -1 is outside the left turn
    assert left.map_points(np.array([left.length]))[0] == pytest.approx((111.5, 10.0), abs=1e-6)


def test_multi_lane_edge_order_and_lane_change_steps(tmp_path):
    def mark(kind, s=0.0):
        return f'<roadMark sOffset="{s}" type="{kind}"/>'

    types = '<type s="0" type="motorway"><speed max="100" unit="km/h"/></type>'
    sec = section(left=lane(1, marks=mark("solid")) + lane(2, marks=mark("solid")),
                  right=lane(-1, marks=mark("solid") + mark("broken", 30) + mark("solid", 70))
                  + lane(-2, marks=mark("solid")) + lane(-3, kind="sidewalk"), centre_marks=mark("solid"))
    m = load_xodr(write(tmp_path, document(road("1", 100, geometry("<line/>", 100), sec, types=types))))
    net = m.to_network()
    fwd = net.opendrive_lanes[LaneRef("1", 0, -1)][:2]
    back = net.opendrive_lanes[LaneRef("1", 0, 1)][:2]
    assert [ln.meta.lane_id for ln in net.graph[fwd[0]][fwd[1]]] == [-1, -2]  # leftmost first, no sidewalk
    assert [ln.meta.lane_id for ln in net.graph[back[0]][back[1]]] == [1, 2]
    inner = net.graph[fwd[0]][fwd[1]][0].meta
    assert inner.change_right.starts == pytest.approx((0.0, 30.0, 70.0))
    assert inner.change_right.values == (False, True, False)
    assert inner.change_left.values == (False,)
    outer = net.graph[fwd[0]][fwd[1]][1].meta
    assert outer.change_left.values == (False, True, False)  # the same mark seen from lane -2
    assert inner.speed_limit == pytest.approx(100 / 3.6)
    # lane 1 drives against s: the mark's steps appear mirrored along its own s
    sec_back = section(left=lane(1, marks=mark("solid") + mark("broken", 30) + mark("solid", 70)) + lane(2),
                       right=lane(-1))
    m = load_xodr(write(tmp_path, document(road("1", 100, geometry("<line/>", 100), sec_back)), "b.xodr"))
    meta = m.to_network().get_lane(m.to_network().opendrive_lanes[LaneRef("1", 0, 1)]).meta
    assert meta.change_right.starts == pytest.approx((0.0, 30.0, 70.0))
    assert meta.change_right.values == (False, True, False)


def test_route_converts_to_lane_indices(tee):
    net = tee.to_network()
    route = tee.route(("A", -1, 10.0), ("C", None, None))
    assert route.lanes == (LaneRef("A", 0, -1), LaneRef("L", 0, -1), LaneRef("C", 0, -1))
    assert route.lane_indices(net) == [net.opendrive_lanes[r] for r in route.lanes]
    right = tee.route_turns(("A", -1, 10.0), ["right"])
    assert right.lanes[-1] == LaneRef("D", 0, -1) and right.turns(tee) == ("right",)
    with pytest.raises(LookupError):
        tee.route(("A", -1, 10.0), ("A", 1, None))  # no U-turn
