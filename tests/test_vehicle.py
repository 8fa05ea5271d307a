"""The paper's ego: eq. (1) with RK4, the bounds of Sec. 4.1.3 and the steering actuator."""
from math import radians

import numpy as np
from highway_env.road.road import Road
from scipy.integrate import solve_ivp

from hmpc_env.road import builders
from hmpc_env.vehicles import EgoVehicle
from planners.lower.model import bicycle_rhs, rk4_step
from planners.types import VehicleParams

P = VehicleParams()


def test_rk4_matches_dense_integration():
    z0 = [0.0, 0.0, 8.0, 0.3, radians(10), 0.0]
    u = (radians(5), 1.0)
    sol = solve_ivp(lambda t, z: bicycle_rhs(z, u, P), (0, 0.2), z0, rtol=1e-11, atol=1e-12)
    assert np.allclose(rk4_step(np.array(z0), np.array(u), 0.2, P), sol.y[:, -1], atol=1e-6)


def _ego(speed=5.0):
    net = builders.straight_lane_road().network
    road = Road(network=net)
    lane = net.lane(("start", "end", 0))
    ego = EgoVehicle(road, lane.position(10, 0), lane.heading_at(10), speed, command_period=0.1)
    road.vehicles.append(ego)
    return ego


def test_steering_actuator_rate_limit_and_exact_small_steps():
    ego = _ego()
    ego.act({"acceleration": 0.0, "steering": radians(36)})
    for _ in range(20):  # 1 s at 20 Hz, command held
        ego.step(0.05)
    assert np.isclose(ego.delta, radians(10), atol=1e-9)  # 10 deg/s bound
    target = ego.delta + radians(0.5)
    ego.act({"acceleration": 0.0, "steering": target})
    ego.step(0.05), ego.step(0.05)
    assert np.isclose(ego.delta, target, atol=1e-12)  # reachable within one 0.1 s step: exact
    for sign in (1.0, -1.0):  # held past its period, the actuator stops at the command on both sides
        ego.act({"acceleration": 0.0, "steering": sign * radians(0.5)})
        for _ in range(40):
            ego.step(0.05)
        assert np.isclose(ego.delta, sign * radians(0.5), atol=1e-12)


def test_bounds_of_section_4_1_3():
    ego = _ego(speed=1.0)
    ego.act({"acceleration": -50.0, "steering": 3.0})
    assert np.allclose(ego.command, [-7.0, radians(36)])
    for _ in range(10):
        ego.step(0.05)
    assert ego.speed == 0.0  # no reversing
    ego.act({"acceleration": 50.0, "steering": 0.0})
    for _ in range(200):
        ego.step(0.05)
    assert np.isclose(ego.speed, 16.67)


def test_left_steer_turns_left_on_the_map():
    ego = _ego()
    ego.act({"acceleration": 0.0, "steering": radians(5)})
    for _ in range(20):
        ego.step(0.05)
    x, y, v, phi, delta, s = ego.state
    assert phi > 0 and y > 0 and delta > 0  # map frame: counter-clockwise, to the left
    assert np.isclose(s, 5.0, atol=1e-9)


def test_traffic_braking_for_a_stopped_car_stops_and_never_reverses():
    """An IDM car closing fast on a stopped car brakes to a stop and stays there (highway-env's
    vehicles may reach -40 m/s: one braked into reverse and backed into the stopped ego)."""
    from hmpc_env.vehicles import ConstantSpeedVehicle, TrafficVehicle

    net = builders.straight_lane_road().network
    road = Road(network=net)
    lane = net.lane(("start", "end", 0))
    stopped = ConstantSpeedVehicle(road, lane.position(30, 0), lane.heading_at(30), 0.0)
    car = TrafficVehicle(road, lane.position(14, 0), lane.heading_at(14), 10.0)
    road.vehicles += [stopped, car]
    lowest, back = car.speed, 0.0
    x = car.position[0]
    for _ in range(100):  # 10 s
        road.act()
        road.step(0.1)
        lowest = min(lowest, car.speed)
        back = max(back, x - car.position[0])
        x = max(x, car.position[0])
    assert car.crashed or car.speed == 0.0
    assert lowest >= 0.0 and back <= 1e-9
