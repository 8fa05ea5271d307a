"""The lane-level successor graph: road links, junction connections, inference, turns, LHT."""
import math

import pytest
from xodr_samples import document, geometry, lane, road, section, tee_junction, write

from hmpc_env.road.opendrive import LaneRef, classify_turn, load_xodr


def refs(*items):
    return [LaneRef(r, 0, i) for r, i in items]


@pytest.fixture
def tee(tmp_path):
    return load_xodr(write(tmp_path, tee_junction()))


def test_junction_successors_and_predecessors(tee):
    assert tee.successors("A", -1, 50.0) == refs(("L", -1), ("R", -1), ("S", -1))
    assert tee.successors("S", -1, 5.0) == refs(("B", -1))
    assert tee.predecessors("C", -1, 5.0) == refs(("L", -1))


def test_positive_lanes_run_against_s(tee):
    # lane 1 of A drives west, away from the junction: its predecessors are the connectors
    assert tee.successors("A", 1, 50.0) == []
    assert tee.predecessors("A", 1, 50.0) == refs(("L", 1), ("R", 1), ("S", 1))
    assert tee.successors("B", 1, 10.0) == refs(("S", 1))
    assert tee.successors("L", 1, 1.0) == refs(("A", 1))


def test_turn_kinds_from_heading_change(tee):
    assert tee.turn("L", -1) == "left" and tee.turn("R", -1) == "right" and tee.turn("S", -1) == "straight"
    assert tee.turn("L", 1) == "right"  # from C back to A: south then west
    assert tee.turn("A", -1) is None
    lane = next(j for j in tee.junction_lanes if j.lane == LaneRef("L", 0, -1))
    assert lane.junction == "9" and lane.heading_change == pytest.approx(math.pi / 2, abs=1e-9)
    assert [classify_turn(a) for a in (0.3, -0.3, 1.0, -1.0)] == ["straight", "straight", "left", "right"]


def test_missing_lane_links_are_inferred_from_geometry(tmp_path):
    m = load_xodr(write(tmp_path, tee_junction(infer_left=True)))
    assert LaneRef("L", 0, -1) in m.successors("A", -1, 50.0)
    assert m.successors("L", -1, 1.0) == refs(("C", -1))
    assert m.successors("C", 1, 10.0) == refs(("L", 1))
    assert m.successors("L", 1, 1.0) == refs(("A", 1))


def test_left_hand_traffic(tmp_path):
    m = load_xodr(write(tmp_path, tee_junction(rule="LHT")))
    assert m.successors("A", 1, 50.0) == refs(("L", 1), ("R", 1), ("S", 1))
    assert m.successors("A", -1, 50.0) == []
    assert m.turn("L", 1) == "left" and m.turn("L", -1) == "right"


def test_sections_and_road_links_without_junction(tmp_path):
    # road 1 (two sections, lanes renumbered by links) ends at the end of road 2 (which runs back west)
    secs = (section(0, left=lane(1), right=lane(-1, link='<successor id="-2"/>'))
            + section(50, left=lane(1), right=lane(-1) + lane(-2, link='<predecessor id="-1"/>')))
    r1 = road("1", 100, geometry("<line/>", 100), secs,
              '<successor elementType="road" elementId="2" contactPoint="end"/>')
    r2 = road("2", 100, geometry("<line/>", 100, x=200, hdg=math.pi), None,
              '<successor elementType="road" elementId="1" contactPoint="end"/>')
    m = load_xodr(write(tmp_path, document(r1, r2)))
    assert m.successors("1", -1, 10.0) == [LaneRef("1", 1, -2)]
    # no lane link across 1 -> 2: inferred, the lanes meet head to head (-1 continues as 1)
    assert m.successors("1", -1, 60.0) == [LaneRef("2", 0, 1)]
    assert m.successors("2", -1, 10.0) == [LaneRef("1", 1, 1)]
