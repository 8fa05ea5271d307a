"""The upper level end to end (Sec. 3.1): lane choice, forbidden marks, the junction's left turn,
the fitted reference path and its boundaries, and the reference speed."""

import numpy as np
import pytest
from roadviews import lane_point, left_turn_view, multilane_view, stationary

from planners.types import EgoState, PlanningInput
from planners.upper.planner import UpperConfig, plan_reference, plan_upper
from planners.upper.speed import reference_speed
from planners.upper.spiral import SpiralOptions, sample_spirals


def crooked(s):
    """Scenario I-like: gentle bends, then a sharp turn (radius 25 m) from 70 m."""
    return 0.015 * np.sin(s / 12.0) + np.where((s > 70.0) & (s < 100.0), 0.04, 0.0)


def scenario_one(obstacle_station=25.0, forbid=(), v0=6.0):
    view = multilane_view(crooked, n_lanes=2, ego_lane=0, width=3.75, speed_limit=12.0, forbid=forbid)
    obs = (stationary(1, *lane_point(view, 0, obstacle_station)),)
    return view, PlanningInput(ego=EgoState(v=v0), road=view, obstacles=obs)


def lateral_in_lane(view, lane, x, y):
    """Signed lateral offset of points from a lane's centre polyline (nearest sample, refined)."""
    ln = view.lanes[lane]
    d2 = (x[:, None] - ln.x) ** 2 + (y[:, None] - ln.y) ** 2
    i = np.argmin(d2, axis=1)
    h = ln.heading[i]
    return -(x - ln.x[i]) * np.sin(h) + (y - ln.y[i]) * np.cos(h), ln.station[i]


def spiral_part(plan):
    """Dense samples of the chosen spirals: (s, x, y, heading)."""
    chosen = plan.spirals.subset(np.asarray(plan.search.edges))
    s, x, y, h, _ = sample_spirals(chosen, 101)
    s = s + np.concatenate(([0.0], np.cumsum(chosen.sf)[:-1]))[:, None]
    return s.ravel(), x.ravel(), y.ravel(), h.ravel()


def test_changes_lane_to_pass_a_stationary_vehicle():
    view, inp = scenario_one()
    plan = plan_upper(inp)
    path = plan.path
    assert path.status == "ok"
    assert -1 in path.lane_ids and path.lane_ids[0] == -2  # leaves the ego lane (-2) for -1
    s = np.linspace(0.0, 45.0, 400)
    x, y = path.evaluate(s)[:2]
    ox, oy = inp.obstacles[0].position
    assert np.min(np.hypot(x - ox, y - oy)) > 3.0  # passes beside it, not through it
    lat, st = lateral_in_lane(view, 0, x, y)
    assert lat[np.argmin(np.abs(st - 25.0))] > 3.0  # in the left lane beside the obstacle
    # without the obstacle it keeps its lane
    free = plan_upper(PlanningInput(ego=EgoState(v=6.0), road=view))
    assert set(free.path.lane_ids) == {-2}


def test_never_crosses_a_mark_that_forbids_the_change():
    # a solid mark up to 18 m, the stationary vehicle at 38 m: the change must wait for 18 m
    view, inp = scenario_one(obstacle_station=38.0, forbid=[(0, "left", -10.0, 18.0)])
    path = plan_upper(inp).path
    assert -1 in path.lane_ids  # it does change lane, to pass
    s = np.linspace(-5.0, 60.0, 800)
    x, y = path.evaluate(s)[:2]
    lat, st = lateral_in_lane(view, 0, x, y)
    mark = 3.75 / 2
    assert np.all(lat[st <= 18.0] < mark - 0.9)  # the ego body (half width 0.9 m) stays right of it
    assert np.min(lat[(st > 33.0) & (st < 43.0)]) > mark + 0.9  # and is across, beside the vehicle
    # the same case without the mark changes earlier, before 18 m
    free = plan_upper(scenario_one(obstacle_station=38.0)[1]).path
    lat_free, st_free = lateral_in_lane(view, 0, *free.evaluate(s)[:2])
    assert np.max(lat_free[st_free <= 18.0]) > mark


def test_follows_the_left_turn_connection_through_the_junction():
    view = left_turn_view()
    plan = plan_upper(PlanningInput(ego=EgoState(v=5.0), road=view))
    path = plan.path
    assert path.status == "ok" and set(path.lane_ids) == {-1}
    route = view.lanes[0]
    s = np.linspace(0.0, 70.0, 500)
    x, y, phi = path.evaluate(s)[:3]
    d = np.min(np.hypot(x[:, None] - route.x, y[:, None] - route.y), axis=1)
    # on the turning lane: the spirals cut the centre line's curvature jumps by up to about half
    # a metre (Remark 3.2), well inside the 5 m lane with the 1.8 m wide ego
    assert d.max() < 0.6
    assert phi[-1] == pytest.approx(np.pi / 2, abs=0.02)  # heading north after the turn
    straight = view.lanes[1]
    ds = np.min(np.hypot(x[:, None] - straight.x, y[:, None] - straight.y), axis=1)
    assert ds[s > 45.0].min() > 5.0  # never goes straight on


@pytest.mark.parametrize("case", ["overtake", "left_turn", "three_lanes_fast"])
def test_fit_stays_within_5cm_of_the_spiral_path(case):
    if case == "overtake":
        inp = scenario_one()[1]
    elif case == "left_turn":
        inp = PlanningInput(ego=EgoState(v=5.0, delta=0.05), road=left_turn_view())
    else:
        view = multilane_view(crooked, n_lanes=3, ego_lane=1)
        inp = PlanningInput(ego=EgoState(v=14.0), road=view,
                            obstacles=(stationary(1, *lane_point(view, 1, 40.0)),))
    plan = plan_upper(inp)
    s, x, y, h = spiral_part(plan)
    e = plan.path.evaluate(s)
    assert np.max(np.hypot(e[0] - x, e[1] - y)) < 0.05
    # heading: measured 0.014 rad (overtake) and 0.037 rad (where the turn's curvature jumps)
    assert np.max(np.abs(e[2] - h)) < 0.05
    assert plan.path.fit_error < 0.05


def test_reference_path_domain_and_start():
    cfg = UpperConfig()
    for v0 in (0.0, 6.0, 16.0):
        path = plan_reference(PlanningInput(ego=EgoState(v=v0), road=multilane_view(n_lanes=3, ego_lane=1)), cfg)
        assert path.coeffs.shape == (5, cfg.fit_pieces, cfg.fit_order + 1)  # fixed: solver built once
        assert path.breaks[0] <= -cfg.back_length + 1e-9
        assert path.breaks[-1] >= cfg.vehicle.speed_max * cfg.horizon
        np.testing.assert_allclose(path.evaluate(0.0)[:3], [0.0, 0.0, 0.0], atol=0.02)
        back = path.evaluate(np.linspace(-cfg.back_length, 0.0, 20))
        np.testing.assert_allclose(back[1], 0.0, atol=0.02)  # straight run behind the ego
        d = path.derivative(np.linspace(0.0, 80.0, 200))
        np.testing.assert_allclose(np.hypot(d[0], d[1]), 1.0, atol=0.01)  # s_r is arc length


def test_boundaries_bound_the_driving_area():
    view = multilane_view(n_lanes=2, ego_lane=0, forbid=[(0, "left", 40.0, 200.0)])
    plan = plan_upper(PlanningInput(ego=EgoState(v=6.0), road=view))
    path = plan.path
    s = np.linspace(-5.0, path.length, 300)
    e = path.evaluate(s)
    bl, br = e[3], e[4]
    assert np.all(bl > 0) and np.all(br < 0)
    width = bl - br
    early, late = (s > 2.0) & (s < 30.0), (s > 45.0) & (s < path.length - 5.0)
    np.testing.assert_allclose(width[early], 7.5, atol=0.1)  # both lanes: change permitted
    np.testing.assert_allclose(width[late], 3.75, atol=0.1)  # the solid mark bounds the area
    np.testing.assert_allclose(br[late], -3.75 / 2, atol=0.1)  # the path keeps the lane centre
    # the fitted edges never lie outside the true ones by more than 2 cm
    smp = plan.samples
    fit = path.evaluate(smp[:, 0])
    assert np.max(fit[3] - smp[:, 4]) < 0.02 and np.max(smp[:, 5] - fit[4]) < 0.02


def test_the_straight_run_behind_an_ego_in_a_turn_keeps_the_edges_at_the_ego():
    # a 3.2 m lane on an 8 m radius through the ego: the straight run behind it leaves the lane,
    # and its edge had moved the fitted right edge at the ego to -0.15 m (as in USA_Peach-4's left turn)
    view = multilane_view(lambda s: np.full_like(s, 1.0 / 8.0), n_lanes=1, width=3.2, length=20.0, behind=6.0)
    path = plan_upper(PlanningInput(ego=EgoState(v=4.0), road=view)).path
    bl, br = path.evaluate(np.array([-2.0, 0.0, 1.0]))[3:5]
    np.testing.assert_allclose(bl, 1.6, atol=0.1)
    np.testing.assert_allclose(br, -1.6, atol=0.1)


def test_reference_speed_rule():
    assert reference_speed(3.0, np.array([12.0, 12.0]), stop=False) == 9.0
    assert reference_speed(8.0, np.array([12.0, 10.0]), stop=False) == 10.0
    assert reference_speed(8.0, np.array([12.0]), stop=True) == 0.0
    view = multilane_view(n_lanes=2, speed_limit=12.0)
    assert plan_reference(PlanningInput(ego=EgoState(v=6.0), road=view)).v_ref == 12.0
    assert plan_reference(PlanningInput(ego=EgoState(v=3.0), road=view)).v_ref == 9.0
    stop = multilane_view(n_lanes=2, stop_station=30.0)
    # the paper's rule (stop_decel = inf): any stop ahead zeroes v_ref; ours caps it by the
    # speed from which the ego stops there at stop_decel
    assert plan_reference(PlanningInput(ego=EgoState(v=6.0), road=stop), UpperConfig(stop_decel=np.inf)).v_ref == 0.0
    cap = np.sqrt(2 * UpperConfig().stop_decel * 30.0)
    assert np.isclose(plan_reference(PlanningInput(ego=EgoState(v=6.0), road=stop)).v_ref, min(12.0, cap))
    assert reference_speed(8.0, np.array([12.0]), stop=True, stop_in=2.0, stop_decel=1.5) == np.sqrt(6.0)


def test_v_limit_is_the_lowest_limit_on_the_path():
    view = multilane_view(n_lanes=2, ego_lane=0)
    slow = view.lanes[1]
    lanes = (view.lanes[0], type(slow)(**{**slow.__dict__, "speed_limit": np.full(len(slow.station), 8.0)}))
    view = type(view)(lanes=lanes, ego_lane=0)
    inp = PlanningInput(ego=EgoState(v=6.0), road=view, obstacles=(stationary(1, *lane_point(view, 0, 25.0)),))
    path = plan_reference(inp)
    assert -1 in path.lane_ids and path.v_ref == 8.0


def test_no_path_is_reported_and_the_path_stays_usable():
    cfg = UpperConfig(spiral=SpiralOptions(max_iter=1, tol_pos=1e-13, miss_pos=1e-13, accept_pos=1e-13))
    view = multilane_view(crooked, n_lanes=2)  # curved: no spiral is exact at the first guess
    path = plan_reference(PlanningInput(ego=EgoState(v=6.0), road=view), cfg)
    assert path.status == "no_path" and path.v_ref == 0.0
    assert np.all(np.isfinite(path.coeffs))
    s = np.linspace(0.0, 50.0, 50)
    x, y = path.evaluate(s)[:2]
    lat, _ = lateral_in_lane(view, 0, x, y)
    np.testing.assert_allclose(lat, 0.0, atol=0.05)  # follows the ego lane's centre


def test_timings_are_reported():
    timings = {}
    plan_reference(scenario_one()[1], timings=timings)
    assert set(timings) == {"lattice", "spirals", "costs", "search", "fit", "total"}
    assert all(v >= 0 for v in timings.values())


@pytest.mark.parametrize("field,value", [("q_min", 0), ("ds_min", -1.0), ("alpha", (1.0, 2.0)),
                                         ("w", 1), ("fit_per_piece", 1), ("horizon", float("nan"))])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        UpperConfig(**{field: value})


def test_casadi_evaluation_matches_numpy():
    import casadi as ca

    from planners.upper.fit import casadi_evaluate, path_parameter_size, path_parameters

    cfg = UpperConfig()
    path = plan_reference(scenario_one()[1], cfg)
    n = path_parameter_size(cfg.fit_pieces, cfg.fit_order)
    s, prm = ca.SX.sym("s"), ca.SX.sym("p", n)
    expr = ca.vertcat(*casadi_evaluate(s, prm, cfg.fit_pieces, cfg.fit_order))
    f = ca.Function("ref", [s, prm], [expr, ca.jacobian(expr, s)])
    values = path_parameters(path.breaks, path.coeffs)
    assert values.shape == (n,)
    for si in np.linspace(-8.0, path.length + 5.0, 37):  # including extrapolation at both ends
        v, d = f(si, values)
        np.testing.assert_allclose(np.asarray(v).ravel(), path.evaluate(si), atol=1e-9)
        np.testing.assert_allclose(np.asarray(d).ravel(), path.derivative(si), atol=1e-9)


def test_random_views_give_usable_paths():
    """Random roads (1-4 lanes, bends, solid stretches, short views), an ego off its lane centre
    with a heading error and some steering, random parked vehicles: always a path, finite,
    B_l > 0 > B_r, and a fit within a few centimetres."""
    from planners.types import LaneView, RoadView

    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(60):
        nl = int(rng.integers(1, 5))
        ego = int(rng.integers(0, nl))
        a, f, c = rng.uniform(0, 0.03), rng.uniform(8, 30), rng.uniform(-0.03, 0.03)
        forbid = ([(int(rng.integers(0, nl)), str(rng.choice(["left", "right"])),
                    float(rng.uniform(0, 60)), float(rng.uniform(60, 150)))] if rng.random() < 0.5 else [])
        view = multilane_view(lambda s, a=a, f=f, c=c: a * np.sin(s / f) + c, n_lanes=nl, ego_lane=ego,
                              width=float(rng.uniform(3, 5)), forbid=forbid, length=float(rng.uniform(40, 160)))
        dy, dh = rng.uniform(-0.8, 0.8), rng.uniform(-0.1, 0.1)  # the ego's offset and heading error
        cs, sn = np.cos(-dh), np.sin(-dh)
        lanes = tuple(LaneView(**{**ln.__dict__, "x": cs * ln.x - sn * (ln.y - dy),
                                  "y": sn * ln.x + cs * (ln.y - dy), "heading": ln.heading - dh})
                      for ln in view.lanes)
        view = RoadView(lanes, ego)
        obs = tuple(stationary(i, *lane_point(view, int(rng.integers(0, nl)), float(rng.uniform(5, 80))))
                    for i in range(int(rng.integers(0, 5))))
        inp = PlanningInput(ego=EgoState(v=float(rng.uniform(0, 16.67)), delta=float(rng.uniform(-0.1, 0.1))),
                            road=view, obstacles=obs)
        path = plan_reference(inp)
        assert path.status == "ok"
        assert np.all(np.isfinite(path.coeffs))
        e = path.evaluate(np.linspace(path.breaks[0], path.breaks[-1], 300))
        assert np.all(e[3] > 0) and np.all(e[4] < 0)
        np.testing.assert_allclose(path.evaluate(0.0)[:2], 0.0, atol=0.05)  # starts at the ego
        worst = max(worst, path.fit_error)
    assert worst < 0.06


def test_heading_stays_continuous_when_lanes_disagree_by_a_full_turn():
    view, inp = scenario_one()
    left = view.lanes[1]
    lanes = (view.lanes[0], type(left)(**{**left.__dict__, "heading": left.heading + 2 * np.pi}))
    inp2 = PlanningInput(ego=inp.ego, road=type(view)(lanes=lanes, ego_lane=0), obstacles=inp.obstacles)
    a, b = plan_reference(inp), plan_reference(inp2)
    assert a.lane_ids == b.lane_ids and -1 in b.lane_ids
    s = np.linspace(-5.0, 90.0, 300)
    np.testing.assert_allclose(b.evaluate(s)[:3], a.evaluate(s)[:3], atol=1e-6)


def test_boundary_fit_bounds_every_sample_and_follows_a_sloping_edge():
    """B_l, B_r of eq. (14) as continuous piecewise-linear fits (fit.conservative_linear): on
    random edges with steps every segment stays inside the samples; where the path crosses a
    lane (a smooth slope of the edge) the fit is within 0.15 m of it, not a piece's change of
    the edge inside (0.1-0.7 m, which moved with the breaks from cycle to cycle)."""
    from planners.upper.fit import conservative_linear, fit_breaks, fit_operator

    breaks = np.array(fit_breaks(-10.0, 95.0, 24, 2.5))
    s = fit_operator(breaks, 3, 6)[0]
    piece = np.clip(np.searchsorted(breaks, s, side="right") - 1, 0, len(breaks) - 2)

    def at_samples(c):
        return c[:, piece, 0] + c[:, piece, 1] * (s - breaks[piece])

    rng = np.random.default_rng(3)
    for k in range(200):
        left = 4.0 + np.cumsum(rng.normal(0.0, 0.15, len(s)))
        right = -1.0 - np.abs(np.cumsum(rng.normal(0.0, 0.15, len(s))))
        if k % 2:
            left[rng.integers(len(s)):] -= rng.uniform(0.5, 2.0)  # a mark turns solid
            right[rng.integers(len(s)):] += rng.uniform(0.2, 0.8)
        fl, fr = at_samples(conservative_linear(s, left, right, breaks, 3))
        assert np.all(fl <= left + 1e-9) and np.all(fr >= right - 1e-9)
    crossing = 1.75 + 1.5 * np.tanh((s - 30.0) / 8.0)
    fl, fr = at_samples(conservative_linear(s, crossing, -crossing, breaks, 3))
    assert np.max(crossing - fl) < 0.15 and np.max(fr + crossing) < 0.15


def test_the_path_back_to_the_route_lane_waits_until_the_passed_car_will_be_behind():
    """Eq. (6)'s J_dynamic counts the points near where a car is now. The ego in the left lane at
    14 m/s has nearly passed a car at 10 m/s in the route's lane to its right (its centre 2 m
    behind the ego's): the cheapest way back cut in where the car would be about when the ego got
    there (the CommonRoad sample, aggressive human: the lower level's ellipse of (16) kept every
    plan off that path, and braking beside the car ran the ego into it). With a moving vehicle's
    box moved on to the ego's arrival time, the path changes lanes once the car is behind."""
    from dataclasses import replace

    from planners.types import ObstacleTrack

    view = multilane_view(n_lanes=2, ego_lane=1, width=3.5, speed_limit=16.0, length=200.0)
    view = replace(view, lanes=(replace(view.lanes[0], lanes_to_route=np.zeros(len(view.lanes[0].station), int)),
                                replace(view.lanes[1], lanes_to_route=np.ones(len(view.lanes[1].station), int))))
    times = np.linspace(0.0, 5.0, 31)
    car = ObstacleTrack(ident=1, length=4.5, width=1.8,
                        states=np.column_stack([-2.0 + 10.0 * times, np.full(31, -3.5), np.zeros(31), np.full(31, 10.0)]))
    inp = PlanningInput(ego=EgoState(v=14.0), road=view, obstacles=(car,))

    def gap_at_cut_in(cfg: UpperConfig) -> float:
        """How far the ego's centre is ahead of the car's front bumper where the path's centre
        line crosses into the route's lane, the ego at 14 m/s and the car at 10."""
        s = np.arange(0.0, 120.0, 0.1)
        x, y = plan_upper(inp, cfg).path.evaluate(s)[:2]
        k = int(np.argmax(y < -1.75))
        assert y[k] < -1.75, "the path never returns to the route's lane"
        return float(x[k] - (-2.0 + 10.0 * x[k] / 14.0 + 2.25))

    assert gap_at_cut_in(UpperConfig()) > 2.25 + 2.0  # the ego's rear 2 m ahead of the car's front, at least
    assert gap_at_cut_in(UpperConfig(blocked_closing_time=0.0)) < 2.25  # eq. (6) alone: the ego's rear beside the car
