"""Each plan-view shape at exact positions, through lane_position on a map the test writes."""
from math import atan, cos, pi, sin, sqrt

import numpy as np
import pytest
from scipy.special import fresnel
from xodr_samples import document, geometry, road, write

from hmpc_env.road.opendrive import load_xodr


def one_road(tmp_path, shape, length, **kw):
    return load_xodr(write(tmp_path, document(road("1", length, geometry(shape, length, **kw)))))


def test_line_lane_centres_lie_beside_the_reference(tmp_path):
    m = one_road(tmp_path, "<line/>", 100, x=10, y=5, hdg=pi / 2)  # northbound
    assert m.lane_position("1", -1, 30.0) == pytest.approx((12.0, 35.0), abs=1e-12)  # right lane is east
    assert m.lane_position("1", 1, 30.0) == pytest.approx((8.0, 35.0), abs=1e-12)
    x, y = m.lane_position("1", -1, np.array([0.0, 100.0]))
    np.testing.assert_allclose(np.column_stack([x, y]), [[12, 5], [12, 105]], atol=1e-12)


def test_arc_quarter_circle(tmp_path):
    m = one_road(tmp_path, '<arc curvature="0.01"/>', 50 * pi)
    assert m.reference("1", 50 * pi)[2] == pytest.approx(pi / 2)
    assert m.lane_position("1", -1, 50 * pi) == pytest.approx((102.0, 100.0), abs=1e-9)
    assert m.lane_position("1", 1, 25 * pi) == pytest.approx((98 * sin(pi / 4), 100 - 98 * cos(pi / 4)), abs=1e-9)


def test_zero_curvature_arc_is_a_line(tmp_path):
    m = one_road(tmp_path, '<arc curvature="0"/>', 10)
    assert m.lane_position("1", -1, 10.0) == pytest.approx((10.0, -2.0), abs=1e-12)


@pytest.mark.parametrize("rate_sign", [1, -1])
def test_clothoid_matches_fresnel_integrals(tmp_path, rate_sign):
    k1, length = rate_sign * 0.04, 150.0
    m = one_road(tmp_path, f'<spiral curvStart="0" curvEnd="{k1}"/>', length)
    a = sqrt(pi * length / abs(k1))
    s = np.linspace(0, length, 7)
    S, C = fresnel(s / a)
    x, y, h = m.reference("1", s)
    np.testing.assert_allclose(x, a * C, atol=1e-9)
    np.testing.assert_allclose(y, rate_sign * a * S, atol=1e-9)
    np.testing.assert_allclose(h, k1 * s**2 / (2 * length), atol=1e-12)


def test_spiral_of_constant_curvature_is_an_arc(tmp_path):
    m = one_road(tmp_path, '<spiral curvStart="0.01" curvEnd="0.01"/>', 50 * pi)
    assert m.lane_position("1", -1, 50 * pi) == pytest.approx((102.0, 100.0), abs=1e-9)


def test_spiral_between_curvatures_continues_an_arc(tmp_path):
    # a spiral from 0.01 to 0.03 over 100 m: heading 0.01 s + 1e-4 s^2
    m = one_road(tmp_path, '<spiral curvStart="0.01" curvEnd="0.03"/>', 100)
    s = np.linspace(0, 100, 100001)
    h = 0.01 * s + 1e-4 * s**2
    ref = np.trapezoid(np.cos(h), s), np.trapezoid(np.sin(h), s)
    assert m.reference("1", 100.0)[:2] == pytest.approx(ref, abs=1e-6)
    assert m.reference("1", 100.0)[2] == pytest.approx(2.0)


def test_poly3_is_placed_by_arc_length(tmp_path):
    m = one_road(tmp_path, '<poly3 a="0" b="0.75" c="0" d="0"/>', 100)  # a straight line at slope 3/4
    assert m.reference("1", 50.0)[:2] == pytest.approx((40.0, 30.0), abs=1e-9)
    assert m.reference("1", 50.0)[2] == pytest.approx(atan(0.75))
    m = one_road(tmp_path, '<poly3 a="0" b="0" c="0.01" d="0"/>', 40)  # v = u^2 / 100
    u = np.linspace(0, 40, 400001)
    arc = np.concatenate(([0], np.cumsum(np.hypot(np.diff(u), np.diff(0.01 * u**2)))))
    u30 = np.interp(30.0, arc, u)
    assert m.reference("1", 30.0)[:2] == pytest.approx((u30, 0.01 * u30**2), abs=1e-6)


def test_param_poly3_normalized_is_placed_by_arc_length(tmp_path):
    shape = '<paramPoly3 aU="0" bU="80" cU="0" dU="0" aV="0" bV="60" cV="0" dV="0" pRange="normalized"/>'
    m = one_road(tmp_path, shape, 100)
    assert m.reference("1", 50.0) == pytest.approx((40.0, 30.0, atan(0.75)), abs=1e-9)
    # uneven speed along p: u = 50 p + 50 p^2 is 100 m long, s = 24 m lies at u = 24 (not at p = 0.24)
    shape = '<paramPoly3 aU="0" bU="50" cU="50" dU="0" aV="0" bV="0" cV="0" dV="0" pRange="normalized"/>'
    m = one_road(tmp_path, shape, 100)
    assert m.reference("1", 24.0)[:2] == pytest.approx((24.0, 0.0), abs=1e-9)


def test_param_poly3_arc_length_range(tmp_path):
    shape = '<paramPoly3 aU="0" bU="0.8" cU="0" dU="0" aV="0" bV="0.6" cV="0" dV="0" pRange="arcLength"/>'
    m = one_road(tmp_path, shape, 100, x=1, y=2)
    assert m.lane_position("1", -1, 50.0) == pytest.approx((41 + 2 * 0.6, 32 - 2 * 0.8), abs=1e-9)
    # a curve: a quarter circle of radius 20 approximated by a cubic, checked against a dense polyline
    shape = '<paramPoly3 aU="0" bU="1" cU="0" dU="-0.000833" aV="0" bV="0" cV="0.025" dV="0" pRange="arcLength"/>'
    m = one_road(tmp_path, shape, 30)
    p = np.linspace(0, 40, 400001)
    u, v = p - 0.000833 * p**3, 0.025 * p**2
    arc = np.concatenate(([0], np.cumsum(np.hypot(np.diff(u), np.diff(v)))))
    p20 = np.interp(20.0, arc, p)
    assert m.reference("1", 20.0)[:2] == pytest.approx((p20 - 0.000833 * p20**3, 0.025 * p20**2), abs=1e-6)


def test_geometry_shorter_than_its_road_continues_along_the_tangent(tmp_path):
    doc = document(road("1", 120, geometry('<arc curvature="0.01"/>', 50 * pi)))
    m = load_xodr(write(tmp_path, doc))
    assert m.reference("1", 50 * pi + 10)[:2] == pytest.approx((100.0, 110.0), abs=1e-9)


def test_zero_length_geometry_is_skipped(tmp_path):
    geo = geometry("<line/>", 0.0, x=99, y=99) + geometry("<line/>", 10.0, x=0, y=0)
    m = load_xodr(write(tmp_path, document(road("1", 10, geo))))
    assert m.reference("1", 5.0)[:2] == pytest.approx((5.0, 0.0))


def test_spiral_winding_many_times_is_fast_and_exact(monkeypatch):
    import time

    from hmpc_env.road.opendrive import geometry

    spiral = geometry.Spiral(0.2, 0.3, 1000.0)  # 250 rad of turn: the Fresnel form
    ds = np.linspace(0, 1000, 1001)
    t0 = time.perf_counter()
    x, y, h = spiral.local(ds)
    assert time.perf_counter() - t0 < 0.5
    monkeypatch.setattr(geometry, "_FRESNEL_TURN", np.inf)  # the quadrature, as a reference
    xq, yq, hq = spiral.local(ds)
    np.testing.assert_allclose(np.hypot(x - xq, y - yq), 0.0, atol=1e-8)
    np.testing.assert_allclose(h, hq)
