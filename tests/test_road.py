"""Lane metadata, lane lookup and driving-area queries on every road builder."""
import numpy as np
import pytest

from hmpc_env.road import builders
from hmpc_env.road.lanes import LaneMeta, SampledLane, Steps
from planners.geometry import body_corners, pure_pursuit_steer

# its module-scoped fixture is built once: under xdist every test of the module runs in one worker
pytestmark = pytest.mark.xdist_group("road")


@pytest.fixture(scope="module")
def roads():
    return {
        "overtake": builders.overtake_road(),
        "left_turn": builders.left_turn_road(),
        "straight": builders.straight_lane_road(),
        "multilane": builders.curved_multilane_road(),
        "grid": builders.intersection_grid(),
    }


def test_overtake_metadata(roads):
    net = roads["overtake"].network
    left, right = net.lane(("start", "end", 0)), net.lane(("start", "end", 1))
    assert (left.meta.lane_id, right.meta.lane_id) == (-1, -2)
    assert left.meta.speed_limit == right.meta.speed_limit == 12.0
    assert np.allclose(left.widths(np.array([0.0, 100.0])), 3.75)
    assert net.changeable_neighbours(("start", "end", 1), 50.0) == {"left": ("start", "end", 0)}
    assert net.changeable_neighbours(("start", "end", 0), 50.0) == {"right": ("start", "end", 1)}
    # one sharp turn of radius 25 m, to the left
    kappa = left.curvature_at(left.s_samples)
    assert np.isclose(kappa.max(), 1 / (25.0 + 0.5 * 3.75), rtol=0.05)


def test_left_turn_junction(roads):
    built = roads["left_turn"]
    net = built.network
    turns = {net.lane(i).meta.turn: i for i in net.successors(("JSfar", "JSin", 0))}
    assert set(turns) == {"left", "straight", "right"}
    for idx in net.lane_indices:
        lane = net.lane(idx)
        assert lane.meta.speed_limit == 12.0
        assert np.allclose(lane.widths(lane.s_samples), 5.0)
        assert not net.changeable_neighbours(idx, 1.0)  # no lane change anywhere
    # the left-turn connector ends heading west at the west arm's outgoing lane
    x, y, h = net.lane(turns["left"]).end_pose_map()
    assert np.isclose(h, np.pi, atol=1e-3) and np.isclose(y, 2.5, atol=0.01)


def test_driving_area_excludes_oncoming_lane(roads):
    built = roads["left_turn"]
    net = built.network
    area = net.driving_area(built.routes["left"])
    own = net.lane(("JSfar", "JSin", 0))
    p = own.position(30.0, 0.0)
    m = area.margins(np.array([p, own.position(30.0, -2.4), own.position(30.0, -2.6), own.position(30.0, -5.0)]))
    assert np.allclose(m[:3], [2.5, 0.1, -0.1], atol=1e-6)
    assert m[3] < 0  # centre of the oncoming lane: not our driving area
    assert not area.contains(np.array([own.position(30.0, -5.0)]))[0]
    left, right = area.boundary_distances(np.array([own.position(30.0, 1.0)]))  # 1 m right of centre
    assert np.allclose([left[0], right[0]], [3.5, 1.5])


def test_driving_area_spans_lanes_with_broken_marks(roads):
    built = roads["overtake"]
    area = built.network.driving_area(built.routes["main"])
    right = built.network.lane(("start", "end", 1))
    # centre of the right lane: the nearest boundary is its own right edge
    assert np.isclose(area.margins(np.array([right.position(30.0, 0.0)]))[0], 1.875)
    # a body straddling the broken mark is fully inside
    pos = right.position(30.0, -1.875)
    assert area.body_margin(pos, right.heading_at(30.0), 4.7, 1.8) > 0.9


def test_lane_lookup_uses_index_and_agrees_with_full_scan(roads):
    net = roads["grid"].network
    rng = np.random.default_rng(1)
    for _ in range(200):
        idx = net.lane_indices[int(rng.integers(len(net.lane_indices)))]
        lane = net.lane(idx)
        s = float(rng.uniform(0, lane.length))
        p = lane.position(s, float(rng.uniform(-1, 1)))
        h = lane.heading_at(s)
        assert len(net.candidates(p)) < len(net.lane_indices) / 2
        brute = min(net.lane_indices, key=lambda i: net.lane(i).distance_with_heading(p, h))
        assert net.lane(net.get_closest_lane_index(p, h)).distance_with_heading(p, h) <= \
            net.lane(brute).distance_with_heading(p, h) + 1e-9


def test_lanes_ahead_follow_the_route(roads):
    built = roads["grid"]
    net = built.network
    route = built.routes["east_then_left"]
    spans = net.chain_ahead(route[0], 10.0, 150.0, route)
    assert [s.index[:2] for s in spans] == [tuple(r[:2]) for r in route][: len(spans)]
    assert sum(s.s_to - s.s_from for s in spans) == pytest.approx(150.0)
    turns = [net.lane(s.index).meta.turn for s in spans if net.lane(s.index).meta.junction]
    assert turns == ["right", "left"]


def test_sampled_lane_matches_its_samples():
    theta = np.linspace(0, np.pi / 2, 200)
    centre = np.column_stack([20 * np.sin(theta), 20 * (1 - np.cos(theta))])  # left arc, R = 20
    meta = LaneMeta("r", 0, -1, 10.0, Steps.constant(False), Steps.constant(False))
    lane = SampledLane(centre, 4.0, meta)
    s = np.linspace(0, lane.length, 50)
    pts = lane.map_points(s)
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1] - 20), 20, atol=1e-2)
    assert np.allclose(lane.curvature_at(s[5:-5]), 1 / 20, rtol=0.02)
    # highway-env's local coordinates invert position(), lateral positive to the driver's right
    for si, lat in [(3.0, 1.0), (15.0, -1.5), (30.0, 0.5)]:
        lon, la = lane.local_coordinates(lane.position(si, lat))
        assert np.isclose(lon, si, atol=1e-2) and np.isclose(la, lat, atol=1e-2)
    left = lane.map_points(np.array([10.0]), 1.0)[0]
    assert np.hypot(left[0], left[1] - 20) < 20  # left of a left turn is inside the arc


def test_bad_lane_input_is_named():
    meta = LaneMeta("r7", 0, -2, 10.0, Steps.constant(False), Steps.constant(False))
    with pytest.raises(ValueError, match="r7/-2"):
        SampledLane(np.zeros((1, 2)), 3.0, meta)
    with pytest.raises(ValueError, match="r7/-2"):
        SampledLane(np.array([[0, 0], [1, 0]]), -1.0, meta)


def test_body_corners():
    c = body_corners((0.0, 0.0), 0.0, 4.0, 2.0)
    assert np.allclose(sorted(map(tuple, c)), sorted([(2, 1), (2, -1), (-2, -1), (-2, 1)]))


def test_pure_pursuit_steers_onto_the_circle_through_the_target_in_math_numpy_and_casadi():
    import math

    import casadi as ca

    radius, wheelbase, theta = 12.0, 2.7, 0.8  # the target on a left circle tangent to the heading at the pose
    x, y, phi = 3.0, -1.0, 0.4
    tx, ty = x + radius * (math.sin(phi + theta) - math.sin(phi)), y - radius * (math.cos(phi + theta) - math.cos(phi))
    ld = 2.0 * radius * math.sin(theta / 2)
    for lib in (math, np, ca):
        steer = float(pure_pursuit_steer(x, y, phi, tx, ty, ld, wheelbase, lib))
        assert math.isclose(steer, math.atan(wheelbase / radius), rel_tol=1e-12)
    assert pure_pursuit_steer(0.0, 0.0, 0.0, 5.0, 0.0, 5.0, wheelbase, math) == 0.0
    assert pure_pursuit_steer(0.0, 0.0, 0.0, 5.0, -1.0, 5.1, wheelbase, math) < 0.0  # right of the heading
