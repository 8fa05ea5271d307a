"""Beyond the paper, for recorded traffic and goal regions (CommonRoad): the ellipse of eq. (15)
without its growth for followers and exact predictions, the speed envelope behind a lead
vehicle, the route's end as a stop of the lower level, and a goal region's bounds; the closed
loop on the real solver."""
from __future__ import annotations

import math

import numpy as np
import pytest

from planners.hierarchical import road_limits
from planners.lower.envelope import EnvelopeConfig, Limits, follower_floor, lead_on_path, speed_envelope, state_bounds
from planners.lower.mpcc import MPCC
from planners.lower.paths import straight_path
from planners.lower.problem import ellipse_axes, track_axes
from planners.types import EgoState, Goal, Horizon, HumanInput, ObstacleTrack, PlanLevel, RoadView, VehicleParams
from tests.mpcc_checks import assert_plan_feasible
from tests.roadviews import multilane_view

VEH = VehicleParams()
DTS = Horizon().dts
TIMES = Horizon().times
LANE = 2.5


def car(x: float, y: float = 0.0, v: float = 0.0, **flags) -> ObstacleTrack:
    """A car driving along x at v from (x, y)."""
    st = np.zeros((len(TIMES), 4))
    st[:, 0], st[:, 1], st[:, 3] = x + v * TIMES, y, v
    return ObstacleTrack(ident=3, length=4.7, width=1.8, states=st, **flags)


def test_the_ellipse_grows_with_speed_except_for_exact_predictions() -> None:
    moving = car(20.0, v=10.0)
    grown, _ = track_axes(moving, moving.states, None, None)
    assert np.allclose(grown, ellipse_axes(moving.states[:, 3], 4.7 / math.sqrt(2), 1.8 / math.sqrt(2))[0])
    assert grown[0] > 4.7 / math.sqrt(2) + 10.0  # eq. (15): 3 (1 - e^-0.5) 10 = 11.8 m more
    exact = car(20.0, v=10.0, exact=True)
    assert np.allclose(track_axes(exact, exact.states, None, None)[0], 4.7 / math.sqrt(2))


def test_a_lead_on_the_path_caps_the_envelope_at_its_speed_before_its_ellipse() -> None:
    path = straight_path(150.0, LANE, -LANE, v_ref=15.0)
    lead = car(40.0, v=8.0)

    def axis(ob):
        return track_axes(ob, ob.states, None, None)[0]

    found = lead_on_path(path, (lead,), VEH, axis)
    assert found is not None
    d, v_l = found
    assert d[0] == pytest.approx(40.0 - axis(lead)[0] - VEH.length / 2, abs=1.0)
    assert np.allclose(v_l, 8.0)
    cfg = EnvelopeConfig()
    s, v = speed_envelope(path, VEH, cfg, None, 120.0, lead=found)
    assert v[s >= d[0]].max() <= 8.0 + 1e-6  # the lead's speed from its ellipse on
    i = int(np.searchsorted(s, 0.0))
    assert v[i] == pytest.approx(math.sqrt(64.0 + 2.0 * cfg.decel * d[0]), rel=0.02)  # reached braking comfortably
    # not a lead: beside the path (the next lane), behind the ego, or a follower
    for other in (car(40.0, y=3.5, v=8.0), car(-20.0, v=8.0), car(40.0, v=8.0, follower=True)):
        assert lead_on_path(path, (other,), VEH, axis) is None


def test_the_route_end_and_a_goal_region_bound_the_lower_level() -> None:
    view = multilane_view(n_lanes=2)
    assert road_limits(RoadView(view.lanes, view.ego_lane, stop_station=42.0)).stop == 42.0
    path = straight_path(150.0, LANE, -LANE, v_ref=10.0)
    goal = Goal(start=30.0, end=36.0, opens=3.0, v_max=4.0)
    b = state_bounds(path, VEH, EnvelopeConfig(), Limits(goal=goal), TIMES, 10.0, 10.0 * TIMES)
    early = (TIMES < goal.opens) & (TIMES > 0)
    # before the window opens the ego stays short of the region's end (where braking allows)
    assert np.all(b["s_hi"][early] <= goal.end - EnvelopeConfig().goal_margin + 1e-9)
    assert np.all(np.isinf(b["s_hi"][TIMES >= goal.opens]))
    s, v = speed_envelope(path, VEH, EnvelopeConfig(), None, 120.0, goal=goal)
    assert v[s >= goal.start].max() <= goal.v_max + 1e-9


def test_behind_a_slow_lead_the_plan_slows_to_its_speed_without_a_fallback(planner: MPCC) -> None:
    """10 m/s, the human on the throttle, towards a 6 m/s lead 20 m ahead whose prediction is
    exact: the plan brakes comfortably now instead of running into the ellipse and falling back."""
    path = straight_path(200.0, LANE, -LANE, v_ref=14.0)
    lead = car(20.0, v=6.0, exact=True)
    plan = planner.solve(EgoState(v=10.0), path, (lead,), HumanInput(accel=3.0))
    assert plan.status is PlanLevel.SHARED, plan.solver_status
    assert plan.command()[0] < 0.0  # against the human's throttle
    assert plan.z[-1, 2] <= 6.0 + EnvelopeConfig().tol
    gap = lead.states[:, 0] - plan.z[:, 0]
    assert gap.min() > 4.7 / math.sqrt(2) + VEH.length / 2 - 0.5  # never into the lead's ellipse
    assert_plan_feasible(plan, path, (lead,), VEH, DTS)


def test_a_goal_window_holds_the_plan_in_the_region_until_it_opens(planner: MPCC) -> None:
    path = straight_path(200.0, LANE, -LANE, v_ref=10.0)
    goal = Goal(start=20.0, end=26.0, opens=6.0)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput(), limits=Limits(goal=goal))
    assert plan.status.solved, plan.solver_status
    assert plan.z[:, 5].max() <= goal.end - EnvelopeConfig().goal_margin + 0.05


def test_a_follower_bounds_no_plan(planner: MPCC) -> None:
    """A recorded car 8 m behind at 15 m/s drives through the 8 m/s ego: as a follower it is its own
    duty and the plan is the first level's; as any other obstacle no plan keeps clear of it."""
    path = straight_path(200.0, LANE, -LANE, v_ref=8.0)
    follower = car(-8.0, v=15.0, follower=True, exact=True)
    plan = planner.solve(EgoState(v=8.0), path, (follower,), HumanInput())
    assert plan.status is PlanLevel.SHARED, plan.solver_status
    planner.reset()
    plan = planner.solve(EgoState(v=8.0), path, (car(-8.0, v=15.0, exact=True),), HumanInput())
    assert not plan.status.solved or plan.z[:, 2].max() > 12.0  # braking, or fleeing at speed


def test_a_follower_in_a_turn_is_off_the_ego_axis_but_on_its_way():
    """A car 10 m behind on the ego's lane through a turn (radius 20 m) is 3 m aside and
    turned 0.55 rad in the ego's frame; its track runs through the ego's position, so it
    follows. The same car on a track 4 m further aside does not."""
    from types import SimpleNamespace

    from hmpc_env.adapter import is_follower

    body = SimpleNamespace(LENGTH=4.5, WIDTH=1.8)
    r, ang = 20.0, np.linspace(-0.55, 0.2, 16)  # along a circle through the ego's origin, centre (0, r)
    x, y, h = r * np.sin(ang), r * (1.0 - np.cos(ang)), ang
    assert y[0] > 0.5 * (body.WIDTH * 2) and np.cos(h[0]) > 0.7
    assert is_follower(x, y, h, body, body)
    assert not is_follower(x, y + 4.0, h, body, body)
    assert not is_follower(x + 30.0, y, h, body, body)  # ahead


def test_a_simulated_car_behind_in_the_next_lane_is_an_obstacle_not_a_follower():
    """The ego 1.4 m off its 3 m lane's centre, toward the next lane: an IDM car behind it there
    passes within the ego's width of its position, yet keeps its distance only to what is in its
    own lane, so it bounds the plans (map-e6mini, stress seed 30005: counted as a follower, the ego
    drifted into it); the IDM car behind in the ego's own lane follows it."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.adapter import PlannerAdapter
    from hmpc_env.vehicles import TrafficVehicle

    env = gym.make("HMPCMultiLane-v0", config={"randomize": False, "traffic": 0, "lane_width": 3.0})
    env.reset(seed=0)
    base = env.unwrapped
    ego = base.vehicle
    net = base.road.network
    index = ego.lane_index
    lane = net.lane(index)
    nxt = (index[0], index[1], index[2] + 1)
    lon, _ = lane.local_coordinates(ego.position)
    lon += 40.0
    side = np.sign(lane.local_coordinates(net.lane(nxt).position(lon, 0.0))[1])
    ego.position = lane.position(lon, 1.4 * side)
    ego.speed = 4.8
    beside = base._add_vehicle(TrafficVehicle, nxt, lon - 8.0, 8.5)
    behind = base._add_vehicle(TrafficVehicle, index, lon - 9.0, 8.5)
    assert net.get_closest_lane_index(ego.position, ego.heading) == index
    tracks = {tr.ident: tr for tr in PlannerAdapter(env).obstacles()}
    assert not tracks[id(beside)].follower
    assert tracks[id(behind)].follower


def test_a_floor_keeps_a_recorded_follower_behind_where_the_ego_can() -> None:
    """A recording behind does not react: the floor on s keeps its front follower_gap behind the
    ego's rear, up to what full acceleration within v_hi reaches, and short of a stop; a simulated
    follower (not exact) gets none."""
    path = straight_path(150.0, LANE, -LANE, v_ref=2.0)
    cfg = EnvelopeConfig()
    follower = car(-6.0, v=3.0, follower=True, exact=True)
    floor = follower_floor(path, (follower,), VEH, cfg.follower_gap)
    assert floor is not None
    need = -6.0 + 3.0 * TIMES + 4.7 / 2 + VEH.rear_overhang + cfg.follower_gap
    assert np.allclose(floor, need, atol=0.05)
    b = state_bounds(path, VEH, cfg, Limits(follower=floor), TIMES, 2.0, 2.0 * TIMES)
    assert np.allclose(b["s_lo"][1:], np.maximum(need[1:], 0.0), atol=0.05)  # 2 m/s, 3 m/s^2: room enough
    stopped = state_bounds(path, VEH, cfg, Limits(follower=floor, stop=6.0), TIMES, 2.0, 2.0 * TIMES)
    assert stopped["s_lo"].max() < 6.0  # short of a stop: what stands ahead comes first
    fast = follower_floor(path, (car(-6.0, v=20.0, follower=True, exact=True),), VEH, cfg.follower_gap)
    reach = state_bounds(path, VEH, cfg, Limits(follower=fast), TIMES, 2.0, 2.0 * TIMES)["s_lo"]
    assert np.all(reach[1:] <= 2.0 * TIMES[1:] + 0.5 * VEH.accel_max * TIMES[1:] ** 2)  # never past full acceleration
    assert follower_floor(path, (car(-6.0, v=3.0, follower=True),), VEH, cfg.follower_gap) is None
    # the safe stop keeps it too: stopping in front of a recording is no safe stop (USA_US101-23, an
    # aggressive human: the safe stop braked to 5 m/s between a recorded car that cut in and the follower)
    stop = state_bounds(path, VEH, cfg, Limits(follower=floor), TIMES, 2.0, 2.0 * TIMES, safe_stop=True)
    assert np.allclose(stop["s_lo"][1:], b["s_lo"][1:])


def test_the_plan_stays_ahead_of_a_recorded_follower_faster_than_its_pace(planner: MPCC) -> None:
    """USA_US101-4: the ego paced its goal window at 2 m/s and its follower, recorded at 3 m/s behind
    the original driver, drove into it. The plan keeps ahead of the recording at every node."""
    path = straight_path(200.0, LANE, -LANE, v_ref=2.0)
    follower = car(-6.0, v=3.0, follower=True, exact=True)
    plan = planner.solve(EgoState(v=2.0), path, (follower,), HumanInput())
    assert plan.status is PlanLevel.SHARED, plan.solver_status
    front = follower.states[:, 0] + 4.7 / 2
    assert np.all(plan.z[:, 0] - VEH.rear_overhang - front > 0.5)
    planner.reset()
    plan = planner.solve(EgoState(v=2.0), path, (car(-6.0, v=3.0, follower=True),), HumanInput())
    assert np.any(plan.z[:, 0] - VEH.rear_overhang - front < 0.0)  # a simulated follower: its own duty


def test_no_wait_in_a_goal_region_that_a_recorded_follower_will_drive_through() -> None:
    """Before its window opens the ego waits in a goal region, unless the follower floor passes the
    region before then: braking to wait there in front of a recording, which does not react, is a
    collision (USA_US101-23, an aggressive human: the ego arrived early and was rear-ended)."""
    path = straight_path(150.0, LANE, -LANE, v_ref=15.0)
    cfg = EnvelopeConfig()
    goal = Goal(start=30.0, end=36.0, opens=4.0)
    slow = follower_floor(path, (car(-10.0, v=5.0, follower=True, exact=True),), VEH, cfg.follower_gap)
    fast = follower_floor(path, (car(-10.0, v=15.0, follower=True, exact=True),), VEH, cfg.follower_gap)
    early = (TIMES > 0) & (TIMES < goal.opens)
    waits = state_bounds(path, VEH, cfg, Limits(goal=goal, follower=slow), TIMES, 12.0, 12.0 * TIMES)
    assert np.all(waits["s_hi"][early] <= goal.end - cfg.goal_margin + 1e-9)  # the follower stays behind: wait
    goes = state_bounds(path, VEH, cfg, Limits(goal=goal, follower=fast), TIMES, 12.0, 12.0 * TIMES)
    assert np.all(np.isinf(goes["s_hi"][1:]))  # it would pass the region's end: no wait
    assert goes["s_lo"][early].max() > goal.end  # and the floor keeps the ego ahead of it
