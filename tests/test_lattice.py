"""The state lattice (Sec. 3.1.1): Q and ds_c, Algorithm 1, endpoints, permitted changes; A*."""
import itertools

import numpy as np
import pytest
from roadviews import multilane_view

from planners.geometry import RoadGeometry
from planners.upper.astar import astar
from planners.upper.lattice import DIRECT, FULL, INDIRECT, algorithm1, build_lattice, choose_rows, connect


def test_rows_rule_covers_the_horizon_at_current_speed():
    for v0 in np.linspace(0.0, 16.67, 30):
        q, ds = choose_rows(v0)
        assert 6 <= q <= 10
        assert q * ds >= min(v0 * 5.0, 10 * 15.0)
    assert choose_rows(0.0)[0] == 6 and choose_rows(16.67)[0] == 10
    assert [choose_rows(v)[0] for v in (0, 3, 6, 9, 12)] == [6, 7, 8, 9, 10]


def test_algorithm1_as_printed_for_rho_12212():
    got = algorithm1((1, 2, 2, 1, 2))
    want = [
        (0, 1, FULL),  # rho_1 = 2 != rho_0 = 1        (rho_{-1} = 0: nothing to join)
        (1, 2, DIRECT), (0, 2, FULL),  # rho_2 == rho_1; rho_2 != rho_0
        (2, 3, FULL), (1, 3, FULL), (0, 3, INDIRECT),  # rho_3 != rho_2, != rho_1, == rho_0
        (3, 4, FULL), (2, 4, INDIRECT), (1, 4, INDIRECT),  # rho_4 != rho_3, == rho_2, == rho_1
    ]
    assert got == want


def test_connections_for_rho_12212_match_the_hand_worked_set():
    a, b = 0, 1  # lane a and its left neighbour b; changes permitted everywhere
    rows = [[a], [a, b], [a, b], [a], [a, b]]
    seg_left = np.array([[b] * 4, [-1] * 4])
    seg_right = np.array([[-1] * 4, [a] * 4])
    got = {((qa, rows[qa][ia]), (qb, rows[qb][ib])) for qa, ia, qb, ib, _ in connect(rows, seg_left, seg_right)}
    A, B = "ab"
    name = {a: A, b: B}
    got = {(f"{qa}{name[la]}", f"{qb}{name[lb]}") for (qa, la), (qb, lb) in got}
    want = {
        ("0a", "1a"), ("0a", "1b"),  # q=1 full 0-1
        ("1a", "2a"), ("1b", "2b"), ("0a", "2a"), ("0a", "2b"),  # q=2 direct 1-2, full 0-2
        ("2a", "3a"), ("2b", "3a"), ("1a", "3a"), ("1b", "3a"),  # q=3 full 2-3, full 1-3
        # q=3 indirect 0-3 joins different lanes only: 0a and 3a are the same lane -> nothing
        ("3a", "4a"), ("3a", "4b"),  # q=4 full 3-4
        ("2a", "4b"), ("2b", "4a"), ("1a", "4b"), ("1b", "4a"),  # q=4 indirect 2-4 and 1-4
    }
    assert got == want


def test_connections_only_between_adjacent_lanes():
    # three lanes 0 | 1 | 2: lane 0 and lane 2 are never joined
    rows = [[1]] + [[0, 1, 2]] * 4
    seg_left = np.array([[1] * 4, [2] * 4, [-1] * 4])
    seg_right = np.array([[-1] * 4, [0] * 4, [1] * 4])
    for qa, ia, qb, ib, _ in connect(rows, seg_left, seg_right):
        assert abs(rows[qa][ia] - rows[qb][ib]) <= 1


def test_lattice_endpoints_sit_on_lane_centres_with_lane_metadata():
    view = multilane_view(lambda s: 0.02 + 0 * s, n_lanes=3, ego_lane=1, speed_limit=12.0)
    geo = RoadGeometry.from_view(view)
    lat = build_lattice(geo, ego_kappa=0.01, rows=8, ds=6.0)
    assert lat.rho == (1,) + (3,) * 8
    assert lat.kappa[0] == 0.01 and lat.x[0] == 0 and lat.y[0] == 0
    for k in range(1, len(lat.row)):
        ln = view.lanes[lat.lane[k]]
        st = lat.row[k] * 6.0
        assert lat.station[k] == pytest.approx(st)
        assert lat.x[k] == pytest.approx(np.interp(st, ln.station, ln.x), abs=1e-9)
        assert lat.y[k] == pytest.approx(np.interp(st, ln.station, ln.y), abs=1e-9)
        assert lat.kappa[k] == pytest.approx(0.02 / (1 - 0.02 * (lat.lane[k] - 1) * 3.75))
        assert lat.lane_id[k] == ln.lane_id and lat.speed_limit[k] == 12.0


def test_no_lane_change_across_a_forbidding_mark():
    # the mark between lane 0 and lane 1 forbids changing on stations 15..40
    view = multilane_view(n_lanes=2, ego_lane=0, forbid=[(0, "left", 15.0, 40.0)])
    geo = RoadGeometry.from_view(view)
    lat = build_lattice(geo, 0.0, rows=12, ds=5.0)
    changes = [(lat.station[a], lat.station[b]) for a, b in lat.edges if lat.lane[a] != lat.lane[b]]
    assert changes, "lane changes outside the forbidden stretch must remain"
    for sa, sb in changes:
        assert sb < 15.0 or sa > 40.0, (sa, sb)
    # changes end right before the mark and start right after it (stretches touching the
    # forbidden samples at 15 and 40 are excluded too)
    assert max(sb for _, sb in changes if sb < 15.0) == 10.0
    assert min(sa for sa, _ in changes if sa > 40.0) == 45.0


def test_lattice_stops_where_the_road_view_ends():
    view = multilane_view(n_lanes=2, length=32.0)
    lat = build_lattice(RoadGeometry.from_view(view), 0.0, rows=10, ds=5.0)
    assert lat.rows == 6 and lat.row.max() == 6


def _brute_force(row, edges, cost, goal_row):
    best = {0: 0.0}
    for k in np.argsort(row[edges[:, 0]], kind="stable"):
        a, b = edges[k]
        if a in best and np.isfinite(cost[k]):
            best[b] = min(best.get(b, np.inf), best[a] + cost[k])
    ends = [v for n, v in best.items() if row[n] == goal_row]
    return min(ends) if ends else np.inf


def test_astar_is_optimal_on_random_lattices():
    rng = np.random.default_rng(0)
    for trial in range(30):
        rho = (1,) + tuple(rng.integers(1, 4, 6))
        rows = [list(range(r)) for r in rho]
        seg = np.array([[l + 1] * 6 for l in range(3)]), np.array([[l - 1] * 6 for l in range(3)])
        conns = connect(rows, *seg)
        bounds = np.concatenate(([0], np.cumsum(rho)))
        edges = np.array([(bounds[qa] + ia, bounds[qb] + ib) for qa, ia, qb, ib, _ in conns])
        row = np.repeat(np.arange(len(rho)), rho)
        cost = rng.uniform(0.0, 3.0, len(edges))
        cost[rng.random(len(edges)) < 0.2] = np.inf
        res = astar(row, edges, cost, 0, len(rho) - 1)
        ref = _brute_force(row, edges, cost, len(rho) - 1)
        if np.isfinite(ref):
            assert res.status == "ok" and res.cost == pytest.approx(ref)
            assert sum(cost[list(res.edges)]) == pytest.approx(res.cost)
        else:
            assert res.status == "no_path" and res.nodes == ()


def test_astar_breaks_ties_deterministically():
    # two equal-cost paths 0 -> 1 -> 3 and 0 -> 2 -> 3 listed in either order
    row = np.array([0, 1, 1, 2])
    edges = np.array([[0, 1], [0, 2], [1, 3], [2, 3]])
    cost = np.ones(4)
    paths = set()
    for perm in itertools.permutations(range(4)):
        p = list(perm)
        res = astar(row, edges[p], cost[p], 0, 2)
        paths.add(res.nodes)
    assert paths == {(0, 1, 3)}


def test_astar_reports_no_path():
    row = np.array([0, 1, 2])
    res = astar(row, np.array([[0, 1], [1, 2]]), np.array([1.0, np.inf]), 0, 2)
    assert res.status == "no_path" and res.nodes == () and res.cost == np.inf


def test_road_beyond_a_lane_edge_widens_the_driving_area_only_where_no_change_leads_on():
    # LaneView.room_left / room_right (a junction connector's edges, which are no curb) move the
    # outermost edge out; where a permitted change continues into a neighbour, its edge rules
    from dataclasses import replace

    view = multilane_view(n_lanes=2, ego_lane=0, width=3.5)
    plain = RoadGeometry.from_view(view)
    inner = 0 if (view.lanes[0].left >= 0).all() else 1  # the lane with a left neighbour
    outer = 1 - inner
    n = [len(ln.station) for ln in view.lanes]
    lanes = list(view.lanes)
    lanes[inner] = replace(lanes[inner], room_left=np.full(n[inner], 0.3))  # a change leads on: ignored
    wide = RoadGeometry.from_view(replace(view, lanes=tuple(lanes)))
    np.testing.assert_allclose(wide.left_edge, plain.left_edge)
    lanes[outer] = replace(lanes[outer], room_left=np.full(n[outer], 0.1))  # the outermost edge: moved
    wide = RoadGeometry.from_view(replace(view, lanes=tuple(lanes)))
    np.testing.assert_allclose(wide.left_edge, plain.left_edge + 0.1)  # both lanes' edge is the outer one's
    np.testing.assert_allclose(wide.right_edge, plain.right_edge)
    with pytest.raises(ValueError, match="room_left must be >= 0"):
        RoadGeometry.from_view(replace(view, lanes=(replace(view.lanes[0], room_left=np.full(n[0], -1.0)),
                                                    *view.lanes[1:])))
