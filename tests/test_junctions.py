"""Junctions (issue 9, item 3): gap acceptance at a conflict area, the commit rule and the
``RoadView.conflict`` stations (the stop rule of Sec. 3.1.4), on the real envs; and closed loop
with the real planner: the ego never comes to rest inside a connector and does not collide."""
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import hmpc_env  # noqa: F401
from hmpc_env.adapter import PlannerAdapter
from hmpc_env.cli import _make_env
from hmpc_env.junction import JunctionDecision
from hmpc_env.runner import run_episode
from hmpc_env.shared_control import PlannerController
from hmpc_env.vehicles import ConstantSpeedVehicle
from planners.lower.envelope import Limits, state_bounds

HALF = 4.7 / 2  # half the ego's length [m]


def _left_turn(**config):
    env = gym.make("HMPCLeftTurn-v0", config={"randomize": False, **config})
    env.reset(seed=0)
    return env, env.unwrapped, PlannerAdapter(env)


def _grid():
    """The grid's first junction (A, a right turn for the ego) with no traffic."""
    env = gym.make("HMPCGrid-v0", config={"randomize": False, "traffic": 0, "ego_speed": 0.0})
    env.reset(seed=0)
    base = env.unwrapped
    base.road.vehicles = [base.vehicle]
    return env, base, PlannerAdapter(env)


def _step_until(env, adapter, stop, action=None, steps=400):
    """Step the env (the human's own proposal unless ``action``) until ``stop(junction state)``."""
    base = env.unwrapped
    for _ in range(steps):
        js = adapter.junction()
        if stop(js):
            return js
        _, _, term, trunc, _ = env.step(base._human_action if action is None else action)
        assert not (term or trunc)
    raise AssertionError("condition never met")


# ---- gap acceptance -----------------------------------------------------------------------
def test_a_slow_oncoming_car_near_the_junction_makes_the_ego_wait():
    # 1 m/s, 8 m before the junction (the old 6 s rule ignored it): its front reaches the
    # ego's turn in 11.7 s, within the margin of the ego's crossing (from rest 5 m before the
    # line, at the turn's envelope of about 2.7 m/s, clear after 11.4 s)
    env, base, adapter = _left_turn(oncoming_speed=1.0, oncoming_gap=8.0, ego_gap=6.0, ego_speed=0.0)
    js = adapter.junction()
    assert js.state is JunctionDecision.YIELD and js.wall is not None and not js.conflict.committed
    assert [b.ident for b in js.gap.blockers] == [id(base.oncoming)]
    assert 10.0 < js.gap.t_exit < 13.0
    inp = adapter.planning_input()
    assert inp.road.conflict == js.conflict and inp.road.stop_station == js.wall[0]
    assert inp.obstacles[0].ident == -1
    # held at the line, it waits until the car has crawled through the ego's turn
    js = _step_until(env, adapter, lambda j: j.state is not JunctionDecision.YIELD, action=np.zeros(2), steps=300)
    assert js.state is JunctionDecision.COMMIT and base.time > 15.0, base.time
    lon, _ = base.oncoming.lane.local_coordinates(base.oncoming.position)
    assert base.oncoming.lane_index[:2] == ("JNin", "JSout") and lon > 14.5 + HALF - 2.7 * 2.0, lon


def test_the_same_car_far_away_or_gone_leaves_the_gap_open():
    env, base, adapter = _left_turn(oncoming_speed=1.0, oncoming_gap=55.0, ego_gap=6.0, ego_speed=0.0)
    js = adapter.junction()
    assert js.wall is None and js.state is JunctionDecision.COMMIT and js.conflict.committed  # at the line: it goes
    js = _left_turn(oncoming_speed=1.0, oncoming_gap=55.0, ego_gap=25.0, ego_speed=0.0)[2].junction()
    assert js.wall is None and js.state is JunctionDecision.GO and not js.conflict.committed  # free, not yet committed
    env, base, adapter = _left_turn(oncoming_speed=1.0, oncoming_gap=10.0, ego_gap=6.0, ego_speed=0.0)
    base.road.vehicles.remove(base.oncoming)
    assert adapter.junction().state is JunctionDecision.COMMIT


def test_a_stopped_car_in_the_area_blocks_it_a_stopped_one_before_it_does_not():
    env, base, adapter = _left_turn(oncoming_speed=0.0, oncoming_gap=10.0, ego_gap=6.0, ego_speed=0.0)
    assert adapter.junction().state is JunctionDecision.COMMIT  # waiting at its own entry: never arrives
    env, base, adapter = _left_turn(oncoming_speed=0.0, oncoming_gap=10.0, ego_gap=6.0, ego_speed=0.0)
    base.road.vehicles.remove(base.oncoming)
    stopped = base._add_vehicle(ConstantSpeedVehicle, ("JNin", "JSout", 0), 9.0, 0.0)  # across the ego's turn
    js = adapter.junction()
    assert js.state is JunctionDecision.YIELD and [b.ident for b in js.gap.blockers] == [id(stopped)]
    assert js.gap.blockers[0].t_in == 0.0 and js.gap.blockers[0].t_out == np.inf


def test_several_crossing_cars_on_the_grid_are_all_checked():
    env, base, adapter = _grid()
    through = base._add_vehicle(ConstantSpeedVehicle, ("AWfar", "AWin", 0), 10.0, 8.0,
                                route=[("AWin", "AEout", 0), ("AEout", "BWin", 0)])  # straight into the ego's exit
    turning = base._add_vehicle(ConstantSpeedVehicle, ("ANfar", "ANin", 0), 30.0, 4.0,
                                route=[("ANin", "AEout", 0), ("AEout", "BWin", 0)])  # left into the ego's exit
    away = base._add_vehicle(ConstantSpeedVehicle, ("ANfar", "ANin", 0), 5.0, 8.0,
                             route=[("ANin", "AWout", 0)])  # turns right, away from the ego
    behind = base._add_vehicle(ConstantSpeedVehicle, ("ASfar", "ASin", 0), 5.0, 6.0,
                               route=[("ASin", "ANout", 0)])  # from the ego's own entry
    adapter.reset()
    js = adapter.junction()
    assert js.state is JunctionDecision.YIELD
    assert {b.ident for b in js.gap.blockers} == {id(through), id(turning)}
    base.road.vehicles.remove(through)
    adapter.reset()
    assert {b.ident for b in adapter.junction().gap.blockers} == {id(turning)}
    base.road.vehicles.remove(turning)
    adapter.reset()
    js = adapter.junction()
    assert js.gap.ok and js.wall is None and away in base.road.vehicles and behind in base.road.vehicles


def test_a_traffic_car_without_a_route_counts_on_each_way_it_may_take():
    env, base, adapter = _grid()
    car = base._add_vehicle(ConstantSpeedVehicle, ("AWfar", "AWin", 0), 15.0, 8.0)  # no route: random at the end
    js = adapter.junction()
    assert js.state is JunctionDecision.YIELD and [b.ident for b in js.gap.blockers] == [id(car)]


def test_a_stopped_car_just_after_the_exit_keeps_the_ego_out():
    env, base, adapter = _grid()
    base._add_stationary(("AEout", "BWin", 0), 3.0)  # the ego would stop with its rear in the junction
    js = adapter.junction()
    assert js.state is JunctionDecision.YIELD and not js.gap.exit_free and not js.gap.blockers
    # too fast to stop before the line: it stops as soon as it can, not going on into the car
    env, base, adapter = _grid()
    base.vehicle.speed = 12.0
    for _ in range(15):
        env.step(np.zeros(2))  # straight on at 12 m/s for 1.5 s: about 10 m before the junction
    base._add_stationary(("AEout", "BWin", 0), 3.0)
    adapter.reset()
    js = adapter.junction()
    assert 8.0 < js.conflict.enter < 12.0, js.conflict
    assert js.state is JunctionDecision.HARD and js.wall is not None and not js.conflict.committed


# ---- the commit rule ----------------------------------------------------------------------
def test_once_committed_the_conflict_stays_committed_until_the_rear_has_left():
    env, base, adapter = _left_turn(oncoming_speed=3.0, oncoming_gap=55.0, ego_gap=25.0, ego_speed=5.0)
    seen = []
    spawned = False
    for _ in range(300):
        c = adapter.planning_input().road.conflict
        seen.append(None if c is None else c.committed)
        if c is not None and c.committed and not spawned:
            # a fast car appears on the oncoming lane: too late to change the decision
            base._add_vehicle(ConstantSpeedVehicle, ("JNfar", "JNin", 0), 45.0, 12.0,
                              route=[("JNin", "JSout", 0), ("JSout", "JSend", 0)])
            spawned = True
            assert adapter.junction().state is JunctionDecision.COMMIT
        if c is None and spawned:
            break
        _, _, term, trunc, _ = env.step(base._human_action)
        assert not term and not trunc
    first = seen.index(True)
    last = len(seen) - 1 - seen[::-1].index(True)
    assert all(s is False for s in seen[:first]) and all(seen[first:last + 1]), seen
    assert seen[last + 1:] == [None]  # the conflict ends when the rear has left: nothing after
    assert base.route_position.index[:2] == ("JWout", "JWend")


def test_the_dangerous_case_stops_hard_before_the_line_or_short_of_the_crossing_path():
    # 12 m/s, 20 m before the junction: the line is out of reach at 2 m/s^2, not at 7
    env, base, adapter = _left_turn(oncoming_speed=3.0, oncoming_gap=5.0, ego_gap=20.0, ego_speed=12.0)
    js = adapter.junction()
    assert js.state is JunctionDecision.YIELD and js.wall is not None
    assert js.wall[0] == pytest.approx(20.0 - 1.0 - HALF - 1.0)
    # 12 m/s, 12 m before: not even at 7 m/s^2, but the ego's front stops before the oncoming lane
    env, base, adapter = _left_turn(oncoming_speed=3.0, oncoming_gap=5.0, ego_gap=12.0, ego_speed=12.0)
    js = adapter.junction()
    assert js.state is JunctionDecision.HARD and js.wall is not None and not js.conflict.committed
    stop, wall = js.wall
    block = js.gap.blockers[0]
    assert stop + HALF < js.conflict.enter + HALF + block.ego_from  # front short of the oncoming path
    assert stop > 12.0 ** 2 / (2 * 7.0)  # reachable at full braking
    # ... and it keeps waiting there at rest, then goes once the car has passed
    js = _step_until(env, adapter, lambda j: j.state is JunctionDecision.COMMIT, action=np.array([-7.0, 0.0]), steps=200)
    assert base.oncoming.lane_index[:2] != ("JNfar", "JNin")


def test_the_dangerous_case_goes_when_the_ego_passes_first():
    # 10 m/s, 4 m before the junction: no stop before the line, nor before the oncoming lane;
    # the oncoming car (30 m out at 5 m/s) reaches the ego's path within the ordinary margin of
    # the ego's crossing, but the ego's rear has passed that path before, even on the turn
    env, base, adapter = _left_turn(oncoming_speed=5.0, oncoming_gap=30.0, ego_gap=4.0, ego_speed=10.0)
    js = adapter.junction()
    assert js.gap.blockers and js.gap.blockers[0].t_in < js.gap.t_exit  # not an acceptable gap
    assert js.state is JunctionDecision.COMMIT and js.wall is None and js.conflict.committed


# ---- conflict stations and episodes ---------------------------------------------------------
def test_conflict_stations_span_the_connector_and_the_body():
    env, base, adapter = _left_turn(oncoming_gap=55.0, oncoming_speed=0.5, ego_gap=25.0)
    net = base.road.network
    connector = net.lane(("JSin", "JWout", 0))
    c = adapter.planning_input().road.conflict
    assert c.enter < c.exit
    assert c.enter == pytest.approx(25.0 - HALF, abs=1e-6)
    assert c.exit - c.enter == pytest.approx(connector.length + 2 * HALF, abs=1e-6)
    # inside the connector: the ego is between enter and exit, committed
    _step_until(env, adapter, lambda j: base.route_position.index == connector.index)
    c = adapter.planning_input().road.conflict
    assert c.enter < 0.0 < c.exit and c.committed
    lon = base.route_position.longitudinal
    assert c.exit == pytest.approx(connector.length - lon + HALF, abs=1e-6)


def test_no_conflict_without_a_junction_in_view():
    env = gym.make("HMPCSharedControl-v0", config={"randomize": False})
    env.reset(seed=0)
    inp = PlannerAdapter(env).planning_input()
    assert inp.road.conflict is None


def test_a_new_episode_forgets_the_last_decision():
    env, base, adapter = _left_turn(oncoming_speed=1.0, oncoming_gap=55.0, ego_gap=6.0, ego_speed=0.0)
    assert adapter.junction().state is JunctionDecision.COMMIT
    env.unwrapped.configure({"oncoming_gap": 8.0})
    env.reset(seed=0)  # no step in between: env.time is 0 in both
    assert adapter.junction().state is JunctionDecision.YIELD
    adapter.reset()
    assert adapter.junction().state is JunctionDecision.YIELD


# ---- closed loop: the real planner ----------------------------------------------------------
class BrakingHuman:
    """Wraps a controller: the human's proposal becomes full braking once the ego is in a
    connector (a driver who panics in the middle of the junction)."""

    def __init__(self, inner):
        self.inner = inner

    def reset(self, env):
        self.env = env
        self.inner.reset(env)

    def act(self, obs, info):
        base = self.env.unwrapped
        if base.road.network.lane(base.route_position.index).meta.junction is not None:
            info = {**info, "human_action": np.array([-7.0, info["human_action"][1]], dtype=np.float32)}
        return self.inner.act(obs, info)


def _closed_loop(scenario, seed, human, brake=False, **overrides):
    env = _make_env(scenario, {"human": human, **overrides}, render=False)
    controller = PlannerController(env, mode="hmpc")
    ep = run_episode(env, BrakingHuman(controller) if brake else controller, seed)
    net = env.unwrapped.road.network
    # the centroid's lane at each recorded step (map-frame trajectory -> sim frame)
    inside = [net.lane(net.get_closest_lane_index(np.array([x, -y]), -phi)).meta.junction is not None
              for _, x, y, phi, _, _ in ep.ego]
    speeds = np.array([e[4] for e in ep.ego])
    return ep, np.array(inside), speeds


def _assert_crossed(ep, inside, speeds):
    assert not ep.metrics["collided"], ep.metrics
    assert inside.any(), "never entered the junction"
    assert speeds[inside].min() >= 0.1, f"at rest in the connector: {speeds[inside].min():.2f} m/s"


@pytest.mark.slow
@pytest.mark.parametrize("ego_speed,traffic", [(7.0, 4), (3.0, 4)])
def test_closed_loop_slow_oncoming_car(ego_speed, traffic):
    # the ego waits about 20 s for the 1 m/s car to crawl through its turn: 50 s to arrive
    ep, inside, speeds = _closed_loop("left-turn", 3000, "aggressive", oncoming_speed=1.0, ego_speed=ego_speed,
                                      traffic=traffic, duration=50.0)
    _assert_crossed(ep, inside, speeds)
    assert ep.metrics["arrived"], ep.metrics


@pytest.mark.slow
def test_closed_loop_human_brakes_in_the_middle_of_the_turn():
    ep, inside, speeds = _closed_loop("left-turn", 3001, "aggressive", brake=True, oncoming_speed=1.0,
                                      ego_speed=3.0, traffic=2)
    _assert_crossed(ep, inside, speeds)


@pytest.mark.slow
def test_closed_loop_grid_with_traffic():
    ep, inside, speeds = _closed_loop("grid", 3300, "aggressive")
    _assert_crossed(ep, inside, speeds)


def test_time_to_a_conflict_for_a_vehicle_speeding_up():
    from hmpc_env.junction import _time_to

    assert _time_to(10.0, 2.0, 0.0, 12.0) == pytest.approx(5.0)  # constant speed
    assert _time_to(6.0, 0.5, 1.0, 12.0) == pytest.approx(-0.5 + np.sqrt(0.25 + 12.0))  # v t + t^2 / 2 = 6
    t1, d1 = 2.0, 0.5 * 2.0 + 0.5 * 4.0  # from 0.5 to 2.5 m/s at 1 m/s^2, then at 2.5
    assert _time_to(d1 + 5.0, 0.5, 1.0, 2.5) == pytest.approx(t1 + 2.0)


@pytest.mark.slow
def test_closed_loop_a_creeping_queue_that_moves_off():
    """The queue behind a 1.3 m/s car stops before the junction; the ego, at rest at its line, must
    not take the creeping car 7 m off the conflict (0.47 m/s) for a gap: it moved off at 1.4 m/s^2
    just after the ego committed, and the ego stopped in the turn at the road's edge."""
    ep, inside, speeds = _closed_loop("left-turn", 79007, "lane-keep", ego_speed=5.1, traffic=2, oncoming_speed=1.3,
                                      oncoming_gap=7.8, planner={"lower": {"budget": "iterations"}})
    assert not ep.metrics["collided"] and not ep.metrics["offroad"], ep.metrics
    assert ep.metrics["min_boundary_margin_m"] > 0.5 and ep.metrics["fallbacks"] <= 3, ep.metrics
    if inside.any():
        assert speeds[inside].min() >= 0.1, f"at rest in the connector: {speeds[inside].min():.2f} m/s"


@pytest.mark.slow
def test_closed_loop_a_car_waiting_in_the_way_of_the_committed_ego_stops_the_clearance_floor():
    """A car turning in beside the ego's right turn stops in its way and waits for it (a deadlock of
    the simulated traffic): the committed ego's clearance floor must end short of that car's ellipse
    (Limits.blocker), or every solve needs slack to keep it, and the safe stop served the rest of the
    episode (283 of 400 cycles)."""
    ep, _, _ = _closed_loop("grid", 53008, "drift", ego_speed=4.3, traffic=5, planner={"lower": {"budget": "iterations"}})
    assert not ep.metrics["collided"] and not ep.metrics["offroad"], ep.metrics
    assert ep.metrics["fallbacks"] <= 5, ep.metrics["levels"]


def test_the_clearance_floor_ends_before_a_vehicle_beside_the_path():
    from planners.lower.fallback import blocked_distance
    from planners.lower.mpcc import MPCCConfig
    from planners.lower.paths import straight_path
    from planners.lower.problem import obstacle_params
    from planners.types import Conflict, ObstacleTrack

    cfg = MPCCConfig()
    shape = cfg.shape(3, 1)
    path = straight_path(120.0, 2.0, -2.0, v_ref=8.0, order=3)
    m = cfg.horizon.m
    # a car at rest 12 m ahead, 1.5 m beside the path, facing the ego: not a lead, but in the way
    car = ObstacleTrack(ident=1, length=4.5, width=1.8, states=np.tile([12.0, 1.5, np.pi, 0.0], (m + 1, 1)))
    data, active = obstacle_params(shape, [car], cfg.ellipse_a_min, cfg.ellipse_b_min, cfg.ellipse_growth,
                                   cfg.ellipse_rate)
    block = blocked_distance(path, data, active, cfg.vehicle, cfg.n_circles, 30.0)
    assert np.all(block > 3.0) and np.all(block < 12.0), block
    far = blocked_distance(path, data, active, cfg.vehicle, cfg.n_circles, 2.0)
    assert np.all(np.isinf(far))  # nothing in [0, reach]
    committed = Limits(conflict=Conflict(enter=-1.0, exit=25.0, committed=True))
    times = cfg.horizon.times
    free = state_bounds(path, cfg.vehicle, cfg.envelope, committed, times, 3.0, 3.0 * times)
    bound = state_bounds(path, cfg.vehicle, cfg.envelope, replace(committed, blocker=block), times, 3.0, 3.0 * times)
    assert free["s_lo"].max() > block.min()  # the floor alone drives into the car
    assert np.all(bound["s_lo"][1:] <= block - cfg.envelope.blocker_gap + 1e-9)
