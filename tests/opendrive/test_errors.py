"""Bad input raises OpenDriveError (a ValueError) naming the file, element, road, lane and line."""
import pytest
from xodr_samples import document, geometry, lane, road, section, tee_junction, write

from hmpc_env.road.opendrive import OpenDriveError, load_xodr

LINE = geometry("<line/>", 100)


def fails(tmp_path, text, *fragments, **kw):
    path = write(tmp_path, text, "bad.xodr")
    with pytest.raises(OpenDriveError) as info:
        load_xodr(path, **kw)
    msg = str(info.value)
    assert isinstance(info.value, ValueError)
    for frag in ("bad.xodr", *fragments):
        assert frag in msg, msg
    return info.value


def test_malformed_xml_names_the_line(tmp_path):
    err = fails(tmp_path, document(road("1", 100, LINE)).replace("</planView>", "</planVeiw>"), "malformed XML")
    assert err.line is not None and err.line >= 3


def test_not_an_opendrive_file(tmp_path):
    fails(tmp_path, "<osm/>", "expected <OpenDRIVE>")


def test_missing_plan_view(tmp_path):
    text = document(road("7", 100, LINE)).replace("<planView>", "<x>").replace("</planView>", "</x>")
    err = fails(tmp_path, text, "missing <planView>", "road 7", "<road>")
    assert err.road == "7" and err.line == 4


def test_missing_lane_section(tmp_path):
    text = document(road("7", 100, LINE, sections=""))
    fails(tmp_path, text, "missing <laneSection>", "road 7")


def test_missing_required_attribute(tmp_path):
    fails(tmp_path, document(road("7", 100, LINE)).replace(' length="100">', ">", 1), "'length'", "road 7")


def test_unknown_geometry(tmp_path):
    fails(tmp_path, document(road("3", 100, geometry("<clothoid/>", 100))), "unknown geometry <clothoid>",
          "<clothoid>", "road 3")


def test_nan_width(tmp_path):
    sec = section(right=lane(-2, '<width sOffset="0" a="nan" b="0" c="0" d="0"/>'))
    err = fails(tmp_path, document(road("5", 100, LINE, sec)), "not finite", "<width>", "road 5", "lane -2")
    assert err.lane == -2


def test_lane_without_width_is_zero_wide_or_strict(tmp_path):
    sec = section(right=lane(-1) + lane(-2, width=""))
    m = load_xodr(write(tmp_path, document(road("5", 100, LINE, sec)), "bad.xodr"))
    assert m.lane_width("5", -2, 10.0) == 0.0 and "missing <width>" in m.warnings[0]
    fails(tmp_path, document(road("5", 100, LINE, sec)), "missing <width>", "<lane>", "road 5", "lane -2",
          strict=True)


def test_negative_width(tmp_path):
    sec = section(right=lane(-1, '<width sOffset="0" a="3" b="-0.1" c="0" d="0"/>'))
    fails(tmp_path, document(road("5", 100, LINE, sec)), "width is negative", "<width>", "road 5", "lane -1")


def test_dangling_road_link(tmp_path):
    text = document(road("1", 100, LINE, link='<successor elementType="road" elementId="42" contactPoint="start"/>'))
    fails(tmp_path, text, "road '42'", "does not exist", "road 1", "<successor>")


def test_dangling_junction_link(tmp_path):
    text = document(road("1", 100, LINE, link='<successor elementType="junction" elementId="9"/>'))
    fails(tmp_path, text, "junction '9'", "does not exist", "road 1")


def test_connection_to_a_missing_road(tmp_path):
    text = tee_junction().replace('connectingRoad="S"', 'connectingRoad="nowhere"', 1)
    fails(tmp_path, text, "'nowhere'", "does not exist", "<connection>")


def test_dangling_lane_link_is_skipped_or_strict(tmp_path):
    text = tee_junction().replace('<laneLink from="-1" to="-1"/>', '<laneLink from="-1" to="-5"/>', 1)
    m = load_xodr(write(tmp_path, text, "bad.xodr"))
    assert len(m.warnings) == 1 and "lane -5" in m.warnings[0]
    fails(tmp_path, text, "lane link to lane -5", "road A", "lane -1", strict=True)


def test_lane_on_the_wrong_side(tmp_path):
    sec = section(left=lane(-1))
    fails(tmp_path, document(road("1", 100, LINE, sec)), "does not belong in <left>", "lane -1")


def test_unknown_speed_unit(tmp_path):
    types = '<type s="0" type="town"><speed max="50" unit="furlongs"/></type>'
    fails(tmp_path, document(road("1", 100, LINE, types=types)), "unknown speed unit", "<speed>", "road 1")


def test_huge_lane_id_is_refused_not_looped_over(tmp_path):
    for lid in ("-1e308", "-3.5e9", "-inf"):
        sec = section(right=lane(-1).replace('id="-1"', f'id="{lid}"'))
        fails(tmp_path, document(road("5", 100, LINE, sec)), "attribute id=", "<lane>", "road 5")


def test_a_million_metre_width_is_refused(tmp_path):
    sec = section(right=lane(-1, '<width sOffset="0" a="1e6" b="0" c="0" d="0"/>'))
    fails(tmp_path, document(road("5", 100, LINE, sec)), "width exceeds", "<width>", "road 5", "lane -1")


def test_out_of_range_geometry_numbers_name_the_geometry(tmp_path):
    geos = geometry("<line/>", 50) + geometry("<line/>", 50, x=50, s=50).replace('length="50"', 'length="1e308"')
    err = fails(tmp_path, document(road("3", 100, geos)), "geometry 1", "length=", "<geometry>", "road 3")
    assert err.road == "3"


def test_a_tiny_heading_loads_quickly(tmp_path):
    import time

    import hmpc_env.road.network  # noqa: F401  (to_network's highway-env: its first import, ~1 s, is not the map's time)
    t = time.perf_counter()
    load_xodr(write(tmp_path, document(road("3", 100, geometry("<line/>", 100, hdg=1e-300))))).to_network()
    assert time.perf_counter() - t < 1.0


def test_road_types_at_the_same_s_with_and_without_a_speed(tmp_path):
    types = ('<type s="0" type="town"><speed max="50" unit="km/h"/></type>'
             '<type s="0" type="town"><speed unit="km/h"/></type>')  # found by the fuzzer: a TypeError sorting
    m = load_xodr(write(tmp_path, document(road("1", 100, LINE, types=types))))
    assert len(m.road("1").speeds) == 2
