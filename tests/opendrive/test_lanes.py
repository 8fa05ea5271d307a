"""Lane offset, sections, widths, types, speeds and the lane-change permission of each mark kind."""
import math

import numpy as np
import pytest
from xodr_samples import document, geometry, lane, road, section, write

from hmpc_env.road.opendrive import load_xodr

LINE = geometry("<line/>", 100)


def mark(kind, s=0.0, change=None):
    attr = f' laneChange="{change}"' if change else ""
    return f'<roadMark sOffset="{s}" type="{kind}" weight="standard" color="standard" width="0.12"{attr}/>'


def test_lane_offset_and_width_polynomials(tmp_path):
    offset = '<laneOffset s="0" a="1" b="0.01" c="0" d="0"/>'
    widths = '<width sOffset="0" a="3" b="0" c="0" d="0"/><width sOffset="20" a="3" b="0.05" c="0" d="0"/>'
    sec = section(left=lane(1), right=lane(-1, widths) + lane(-2))
    m = load_xodr(write(tmp_path, document(road("1", 100, LINE, sec, offset=offset))))
    assert m.lane_width("1", -1, 10.0) == pytest.approx(3.0)
    assert m.lane_width("1", -1, 30.0) == pytest.approx(3.5)
    # s = 30: offset 1.3; lane -1 centre 1.3 - 1.75; lane -2 centre 1.3 - 3.5 - 2; lane 1 centre 1.3 + 2
    assert m.lane_position("1", -1, 30.0) == pytest.approx((30.0, 1.3 - 1.75))
    assert m.lane_position("1", -2, 30.0) == pytest.approx((30.0, 1.3 - 5.5))
    assert m.lane_position("1", 1, 30.0) == pytest.approx((30.0, 3.3))
    np.testing.assert_allclose(m.lane_width("1", -1, np.array([0.0, 20.0, 40.0])), [3.0, 3.0, 4.0])


def test_lane_sections_and_types(tmp_path):
    secs = (section(0, left=lane(1), right=lane(-1) + lane(-2, kind="shoulder"))
            + section(60, left=lane(1), right=lane(-1, '<width sOffset="0" a="5" b="0" c="0" d="0"/>')))
    m = load_xodr(write(tmp_path, document(road("1", 100, LINE, secs))))
    assert m.lane_type("1", -2, 10.0) == "shoulder"
    assert m.lane_type("1", -1, 70.0) == "driving"
    assert m.lane_position("1", -2, 59.0) == pytest.approx((59.0, -6.0))
    assert m.lane_position("1", -1, 60.0) == pytest.approx((60.0, -2.5))  # the later section at the boundary
    with pytest.raises(KeyError, match="no lane -2"):
        m.lane_position("1", -2, 80.0)


@pytest.mark.parametrize("unit, value, expected", [("km/h", 36, 10.0), ("mph", 30, 13.4112), ("m/s", 7, 7.0)])
def test_speed_from_road_type_with_units(tmp_path, unit, value, expected):
    types = f'<type s="0" type="town"><speed max="{value}" unit="{unit}"/></type><type s="50" type="rural"/>'
    m = load_xodr(write(tmp_path, document(road("1", 100, LINE, types=types))))
    assert m.speed_limit("1", -1, 10.0) == pytest.approx(expected)


def test_lane_speed_overrides_road_type(tmp_path):
    types = '<type s="0" type="town"><speed max="50" unit="km/h"/></type>'
    sec = section(left=lane(1), right=lane(-1, extra='<speed sOffset="40" max="20" unit="mph"/>'))
    m = load_xodr(write(tmp_path, document(road("1", 100, LINE, sec, types=types))))
    np.testing.assert_allclose(m.speed_limit("1", -1, np.array([10.0, 50.0])), [50 / 3.6, 20 * 0.44704])
    assert m.speed_limit("1", 1, 50.0) == pytest.approx(50 / 3.6)
    bare = load_xodr(write(tmp_path, document(road("1", 100, LINE)), "bare.xodr"))
    assert math.isnan(bare.speed_limit("1", -1, 0.0))


def marked_road(tmp_path, centre, inner, rule=None, lane_change_rule="attribute"):
    """Lanes 1 | 0 | -1 | -2 with ``centre`` on the centre line and ``inner`` between -1 and -2."""
    sec = section(left=lane(1, marks=mark("solid")), right=lane(-1, marks=inner) + lane(-2, marks=mark("solid")),
                  centre_marks=centre)
    return load_xodr(write(tmp_path, document(road("1", 100, LINE, sec, rule=rule))), lane_change_rule=lane_change_rule)


@pytest.mark.parametrize("kind, from_minus1, from_minus2", [
    ("broken", True, True),
    ("solid", False, False),
    ("solid solid", False, False),
    ("broken broken", True, True),
    ("curb", False, False),
    ("none", True, True),
    # double lines list from the inside out: the first line borders lane -1
    ("solid broken", False, True),
    ("broken solid", True, False),
])
def test_mark_types_give_the_lane_change_permission(tmp_path, kind, from_minus1, from_minus2):
    m = marked_road(tmp_path, mark("solid"), mark(kind))
    # lane -1 drives along s (right-hand traffic): lane -2 is on its right
    assert m.lane_change("1", -1, 10.0) == (False, from_minus1)
    assert m.lane_change("1", -2, 10.0) == (from_minus2, False)


def test_centre_line_double_marks_read_left_to_right(tmp_path):
    m = marked_road(tmp_path, mark("solid broken"), mark("solid"))
    # the centre's first (solid) line borders lane 1, the broken one lane -1
    assert m.lane_change("1", -1, 10.0) == (True, False)
    assert m.lane_change("1", 1, 10.0) == (False, False)  # lane 1 drives against s: the centre is on its left
    m = marked_road(tmp_path, mark("broken solid"), mark("solid"))
    assert m.lane_change("1", -1, 10.0) == (False, False)
    assert m.lane_change("1", 1, 10.0)[0] is True  # lane 1 drives against s: the centre is on its left


def test_lane_change_attribute_wins_over_the_type(tmp_path):
    m = marked_road(tmp_path, mark("solid"), mark("solid", change="both"))
    assert m.lane_change("1", -1, 10.0) == (False, True)
    m = marked_road(tmp_path, mark("solid"), mark("broken", change="none"))
    assert m.lane_change("1", -1, 10.0) == (False, False)
    # increase: towards the higher id only, i.e. from -2 into -1
    m = marked_road(tmp_path, mark("solid"), mark("broken", change="increase"))
    assert m.lane_change("1", -1, 10.0) == (False, False)
    assert m.lane_change("1", -2, 10.0) == (True, False)


def test_marks_change_along_the_lane_with_s_offset(tmp_path):
    m = marked_road(tmp_path, mark("solid"), mark("solid") + mark("broken", s=40) + mark("solid solid", s=70))
    assert [m.lane_change("1", -1, s)[1] for s in (10.0, 50.0, 80.0)] == [False, True, False]


def test_standard_rule_defaults_to_both_and_type_rule_ignores_attributes(tmp_path):
    m = marked_road(tmp_path, mark("solid"), mark("solid"), lane_change_rule="standard")
    assert m.lane_change("1", -1, 10.0) == (True, True)
    m = marked_road(tmp_path, mark("solid"), mark("broken", change="none"), lane_change_rule="type")
    assert m.lane_change("1", -1, 10.0) == (False, True)
    with pytest.raises(ValueError, match="lane_change_rule"):
        marked_road(tmp_path, mark("solid"), mark("solid"), lane_change_rule="paint")


def test_left_hand_traffic_swaps_directions_and_sides(tmp_path):
    m = marked_road(tmp_path, mark("solid"), mark("broken"), rule="LHT")
    assert m.direction("1", 1) == 1 and m.direction("1", -1) == -1
    # lane -1 now drives against s: lane -2 is on its left
    assert m.lane_change("1", -1, 10.0) == (True, False)
