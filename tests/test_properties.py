"""Property tests of the planner (issue 9): on random valid roads, obstacles and human inputs it
never raises, always commands finite values within the actuator bounds, and every plan an MPCC
solve produced keeps the rollover bound (17e) and the boundaries (14) within tolerance."""
from dataclasses import replace
from functools import lru_cache

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners import HierarchicalPlanner, PlannerConfig
from planners.lower.fallback import boundary_margin
from planners.lower.model import yaw_rate
from planners.types import EgoState, HumanInput, PlanLevel, PlanningInput
from tests.roadviews import lane_point, left_turn_view, multilane_view, stationary

PROPERTY_SETTINGS = settings(max_examples=15, deadline=None, derandomize=True, database=None,
                             suppress_health_check=[HealthCheck.too_slow])


@lru_cache(maxsize=1)
def planner() -> HierarchicalPlanner:
    # built once (it prepares the compiled solvers); a generous wall-clock budget, so that which
    # level serves an example does not depend on the machine's load
    return HierarchicalPlanner(replace(PlannerConfig(), budget_ms=1000.0, lower=replace(PlannerConfig().lower, budget_ms=1000.0)))


@st.composite
def roads(draw):
    if draw(st.booleans()):
        n_lanes = draw(st.integers(1, 3))
        curvature = draw(st.floats(-1 / 40, 1 / 40))
        return multilane_view(lambda s: curvature + 0.0 * s, n_lanes=n_lanes,
                              ego_lane=draw(st.integers(0, n_lanes - 1)), width=draw(st.floats(3.0, 5.0)),
                              length=draw(st.floats(60.0, 200.0)), speed_limit=draw(st.floats(5.0, 16.0)))
    return left_turn_view(approach=draw(st.floats(10.0, 40.0)), radius=draw(st.floats(8.0, 25.0)),
                          with_straight=True)  # without, the builder names a right neighbour it lacks


@st.composite
def planning_inputs(draw):
    view = draw(roads())
    obstacles = []
    for k in range(draw(st.integers(0, 3))):
        lane = draw(st.integers(0, len(view.lanes) - 1))
        top = float(view.lanes[lane].station[-1]) - 5.0
        station = draw(st.floats(8.0, max(top, 9.0)))
        x, y = lane_point(view, lane, station)
        heading = float(np.interp(station, view.lanes[lane].station, view.lanes[lane].heading))
        obstacles.append(stationary(k + 1, x, y, heading))
    # a valid start keeps (17e): |v^2 tan(delta) / L| <= lat_max
    vehicle = planner().config.lower.vehicle
    v = draw(st.floats(0.0, 15.0))
    delta_max = min(0.3, float(np.arctan(0.9 * vehicle.lat_max * vehicle.wheelbase / max(v * v, 1e-6))))
    ego = EgoState(v=v, delta=draw(st.floats(-1.0, 1.0)) * delta_max)
    # the human's command may lie outside the actuator bounds (a drifting driver's does)
    human = HumanInput(accel=draw(st.floats(-9.0, 5.0)), steer=draw(st.floats(-1.2, 1.2)))
    return PlanningInput(ego=ego, road=view, obstacles=tuple(obstacles), human=human)


@PROPERTY_SETTINGS
@given(inp=planning_inputs())
def test_planner_never_raises_and_commands_within_bounds(inp):
    p = planner()
    p.reset()
    vehicle = p.config.lower.vehicle
    res = p.plan(inp)
    accel, steer = res.command
    assert np.isfinite(accel) and np.isfinite(steer), res.command
    assert vehicle.accel_min - 1e-6 <= accel <= vehicle.accel_max + 1e-6, (accel, res.status)
    assert abs(steer) <= vehicle.steer_max + 1e-6, (steer, res.status)
    assert isinstance(PlanLevel(res.status), PlanLevel)


@PROPERTY_SETTINGS
@given(inp=planning_inputs())
def test_solved_plans_keep_rollover_and_boundaries(inp):
    p = planner()
    p.reset()
    lower = p.config.lower
    vehicle = lower.vehicle
    res = p.plan(inp)
    plan = res.plan
    if plan is None or not PlanLevel(plan.status).solved:
        return  # only a solve promises (17e) and (14); fallbacks are checked by the bound test above
    z = plan.z
    assert np.all(np.isfinite(z))
    tol = max(lower.slack_tol, lower.safety_tol) + 1e-3
    lat = np.abs(z[1:, 2] * yaw_rate(z[1:, 2], z[1:, 4], vehicle))
    assert lat.max() <= vehicle.lat_max + tol, (lat.max(), plan.status)
    margin = boundary_margin(z[1:], res.path, vehicle, lower.body_corners)
    now = float(boundary_margin(z[:1], res.path, vehicle, lower.body_corners)[0])  # a plan is no worse than its start
    assert margin.min() >= min(now, 0.0) - tol, (margin.min(), now, plan.status)
