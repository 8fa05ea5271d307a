"""CommonRoad: the KS state conversion against the checker, the reader (rows, marks, bad files),
and a recorded scenario driven end to end with its solution file accepted by the checker.

The shared scenarios: $HMPC_COMMONROAD_DIR, else ../shared/commonroad beside the repository when
it is there (.ci/run exports it); they never ship with hmpc."""
import json
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("commonroad_dc")

from commonroad.common.solution import VehicleType
from commonroad.scenario.trajectory import Trajectory
from commonroad_dc.feasibility.feasibility_checker import trajectory_feasibility
from commonroad_dc.feasibility.vehicle_dynamics import VehicleDynamics

from hmpc_env.commonroad.errors import CommonRoadError
from hmpc_env.commonroad.sample import SAMPLE
from hmpc_env.commonroad.scenario import load
from hmpc_env.commonroad.solution import ks_state
from hmpc_env.frames import map_to_sim
from hmpc_env.vehicles import EgoVehicle
from planners.types import vehicle_preset

ROOT = Path(__file__).resolve().parents[1]


def commonroad_dir() -> Path | None:
    folder = os.environ.get("HMPC_COMMONROAD_DIR")
    path = Path(folder) if folder else ROOT.parent / "shared" / "commonroad"
    return path if path.is_dir() and any(path.glob("*.xml")) else None


@pytest.fixture
def shared_scenario():
    def get(name: str) -> Path:
        folder = commonroad_dir()
        if folder is None or not (folder / name).is_file():
            pytest.skip(f"{name} absent (set HMPC_COMMONROAD_DIR)")
        return folder / name

    return get


def _drive(params, steps=40, dt=0.1):
    """The env's ego (eq. (1), RK4 at 20 Hz, the steering actuator) under changing commands: a
    tight turn at 5 m/s (KS's friction circle, 11.5 m/s^2, bounds speed times yaw rate)."""
    sx, sy, sh = map_to_sim(0.0, 0.0, 0.3)
    ego = EgoVehicle(None, np.array([sx, sy]), float(sh), 5.0, params=params, command_period=dt)
    states = [ego.state]
    for k in range(steps):
        ego.act({"acceleration": 0.5 if k < 20 else -1.0, "steering": 0.6 if k < 25 else -0.3})
        for _ in range(2):
            ego.step(dt / 2)
        states.append(ego.state)
    return states


def _feasible(states, params, **kw):
    ks = [ks_state(z, params, k, **kw) for k, z in enumerate(states)]
    dyn = VehicleDynamics.KS(VehicleType.BMW_320i)
    ok, _ = trajectory_feasibility(Trajectory(0, ks), dyn, 0.1)
    return ok


def test_ks_conversion_meets_the_checker_tolerance_and_the_naive_ones_do_not():
    bmw = vehicle_preset("bmw_320i")
    states = _drive(bmw)
    assert max(abs(z[4]) for z in states) > 0.55  # steered hard enough for the slip angle to matter
    assert _feasible(states, bmw)
    # the position taken for the rear axle (KS shifts it by b): off by l_r on the turns
    assert not _feasible(states, bmw, b=0.0)
    # the centroid's speed taken for the rear axle's (no cos(beta)): 3 cm per step at 0.6 rad and 5 m/s
    from hmpc_env.commonroad import solution

    naive = [solution.ks_state(z, bmw, k) for k, z in enumerate(states)]
    for s, z in zip(naive, states):
        s.velocity = float(z[2])
    assert not trajectory_feasibility(Trajectory(0, naive), VehicleDynamics.KS(VehicleType.BMW_320i), 0.1)[0]


def test_sample_network_rows_marks_and_route():
    problem = load(SAMPLE)
    assert problem.unusable is None and problem.tag == "highway"
    net = problem.network(16.67)
    left, right = net.commonroad_lanes[2], net.commonroad_lanes[1]
    assert left[:2] == right[:2] and (left[2], right[2]) == (0, 1)  # one row, left to right
    assert net.may_change(right, "left", 10.0) and net.may_change(left, "right", 10.0)  # dashed between
    assert net.neighbour(left, "left") is None and net.neighbour(right, "right") is None
    assert net.lane(left).width_at(5.0) == pytest.approx(3.5, abs=1e-3)
    assert problem.route() == [1]
    car = problem.obstacles()[0]  # 10 m/s along the right lane from x = 50 m
    assert len(problem.obstacles()) == 1 and car.at(np.array([10.0]))[0, 3] == pytest.approx(10.0)
    assert np.isnan(car.at(np.array([-1.0]))[0, 0])  # not there before its recording
    assert np.isnan(car.at(np.array([len(car.states) + 0.5]))[0, 0])  # nor after it


def test_a_file_is_parsed_once_however_its_path_is_spelled(monkeypatch):
    """`hmpc commonroad scenarios/` names files by relative paths: load read them under the resolved
    path, the problem's network, obstacles and road boundary under the path as given, a second parse."""
    from commonroad.common.reader.file_reader_xml import XMLFileReader

    from hmpc_env.commonroad import scenario

    opened = []
    real = XMLFileReader.open
    monkeypatch.setattr(XMLFileReader, "open", lambda self, *a, **k: opened.append(1) or real(self, *a, **k))
    for cached in (scenario._parse, scenario._network, scenario._boundary, scenario._obstacles):
        cached.cache_clear()
    monkeypatch.chdir(SAMPLE.parent)
    problem = load(SAMPLE.name)  # its start is checked against the road boundary
    problem.network(16.67)
    problem.obstacles()
    load(SAMPLE)
    assert len(opened) == 1


def test_bad_files_name_the_file_and_the_element(tmp_path):
    text = SAMPLE.read_text()
    bad = tmp_path / "not.xml"
    bad.write_text("<html><body>no scenario</body></html>")
    with pytest.raises(CommonRoadError, match=r"not\.xml: <commonRoad>: not a CommonRoad scenario file"):
        load(bad)
    missing = tmp_path / "missing.xml"
    missing.write_text(text.replace('<adjacentLeft ref="2"', '<successor ref="999"/>\n    <adjacentLeft ref="2"', 1))
    with pytest.raises(CommonRoadError, match=r"missing\.xml: <lanelet 1>: successor 999 is not in the lanelet network"):
        load(missing)
    with pytest.raises(CommonRoadError, match=r"no such file"):
        load(tmp_path / "absent.xml")


def test_a_file_without_a_planning_problem_is_reported_not_counted(shared_scenario):
    assert load(shared_scenario("DEU_Starnberg-1_1_T-1.xml")).unusable == "no planning problem"
    assert load(shared_scenario("DEU_TestIntersectionInteract-3_1_T-1.xml")).unusable == "the start is on no lanelet"


@pytest.mark.slow
def test_hmpc_commonroad_writes_a_solution_the_checker_accepts(shared_scenario, tmp_path, capsys):
    from commonroad.common.solution import CommonRoadSolutionReader
    from commonroad_dc.feasibility.solution_checker import valid_solution

    from hmpc_env.cli import main

    path = shared_scenario("USA_US101-3_3_T-1.xml")  # recorded NGSIM traffic, 12 vehicles, a lane change
    assert main(["commonroad", str(path), "--out", str(tmp_path)]) == 0
    assert "solved 1 of 1" in capsys.readouterr().out
    row = json.loads((tmp_path / "results.json").read_text())["rows"][0]
    assert row["solved"] and row["tag"] == "highway" and row["cost"] > 0
    problem = load(path)
    solution = CommonRoadSolutionReader.open(row["solution"])  # the file, not hmpc's objects
    assert valid_solution(problem.scenario, problem.problems, solution)[0]


def test_a_recording_predicts_nothing_past_its_end_and_the_goal_lies_on_the_route():
    import gymnasium as gym

    import hmpc_env  # noqa: F401

    env = gym.make("HMPCCommonRoad-v0")  # the shipped sample: one recorded car
    env.reset(seed=0)
    base = env.unwrapped
    car = next(v for v in base.road.vehicles if hasattr(v, "predict_map"))
    last = (car.record.first + len(car.record.states) - 1 - car.step_now) * car.dt
    st = car.predict_map(np.array([0.0, last - 0.05, last + 0.2]))
    assert np.isfinite(st[:2]).all() and np.isnan(st[2]).all()  # absent past its end, as in the simulation
    g = base.goal_on_route  # the sample's goal is a lanelet region on the route, open from step 0
    assert g is not None and g["start"] >= g["end"] >= 0.0 and g["opens"] == 0.0
    env.close()


def test_the_scenario_vehicle_is_the_simulated_ego_and_the_planners():
    """CommonRoad's ego is its `vehicle` preset (bmw_320i) with the scenario's speed bound, lat_max,
    the KS acceleration bound and `vehicle_overrides`: one vehicle for the env and both levels."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.envs.configs import ks_accel_max
    from hmpc_env.policy import planner_config_for

    env = gym.make("HMPCCommonRoad-v0", config={"speed_bound": 20.0, "vehicle_overrides": {"steer_rate_max": 0.3}})
    env.reset(seed=0)
    base = env.unwrapped
    lat = base.scenario.lat_max
    ego = vehicle_preset("bmw_320i", speed_max=20.0, lat_max=lat, accel_max=ks_accel_max(20.0), steer_rate_max=0.3)
    config = planner_config_for(env)
    assert base.params == base.vehicle.params == config.upper.vehicle == config.lower.vehicle == ego
    base.configure({"vehicle": "paper", "vehicle_overrides": {"steer_rate_max": None}})
    assert base.params == vehicle_preset("paper", speed_max=20.0, lat_max=lat)
    env.close()


@pytest.mark.slow
def test_a_file_without_intersections_gets_its_junctions_from_the_forks_that_cross(shared_scenario):
    # ZAM_Tjunction-1_18 (CommonRoad 2018b) is the map of ZAM_Tjunction-1_42 without its intersection
    from hmpc_env.commonroad.network import inferred_junctions, junctions
    from hmpc_env.commonroad.scenario import load

    bare = load(shared_scenario("ZAM_Tjunction-1_18_T-1.xml")).scenario.lanelet_network
    marked = load(shared_scenario("ZAM_Tjunction-1_42_T-1.xml")).scenario.lanelet_network
    assert not bare.intersections and marked.intersections
    inferred, given = inferred_junctions(bare), junctions(marked)
    assert {lid: turn for lid, (_, turn) in inferred.items()} == {lid: turn for lid, (_, turn) in given.items()}
    assert len({j for j, _ in inferred.values()}) == 1
    assert inferred_junctions(load(shared_scenario("USA_US101-23_1_T-1.xml")).scenario.lanelet_network) == {}


@pytest.mark.slow
@pytest.mark.parametrize("name", [
    # the junction rule refuses a stop where its recorded follower would drive into the braking ego
    # (JunctionRule._run_into): the follower 11.7 m behind drove into it braking at 7 m/s^2
    "FRA_Anglet-1_1_T-1.xml",
    "ESP_Ceuta-5_1_T-1.xml",  # its curves at lat_max 8, ahead of its recorded follower
    "ZAM_Tjunction-1_42_T-1.xml",  # its left turn before the two crossing cars, into a two-step goal window
    "ZAM_Over-1_1.xml",  # the swerve past its 6 x 3.5 m obstacle into a goal 3 s away
    # its goal window paced at walking speed, ahead of the recorded follower (the follower floor)
    "USA_US101-4_1_T-1.xml",
    "DEU_Test-1_1_T-1.xml",  # past a parked car and back into the goal's lane before the goal's window
    "DEU_IV21-1_1_T-1.xml",  # behind a slower lead to the map's end
    "DEU_Ibbenbueren-10_2_T-1.xml",  # in a recorded platoon 8 m behind its leader
    "USA_US101-23_1_T-1.xml",  # three lane changes left, past its lane's off-ramp, into a 2 m goal
    # a 25 m left-turn connector: it goes before both crossing cars (they cross its far part later) and
    # through a 5 m radius in a 3.2 m lanelet (its edges are no curb); yielding reached the goal too late
    "ZAM_Tjunction-1_18_T-1.xml",
    # a left turn carried on in an unmarked lanelet (a 5 m radius in 3.0-3.4 m): crept through at 0.4 m/s
    # within the lanelet's own edges, short of its goal
    "USA_Peach-4_8_T-1.xml",
])
def test_recorded_scenes_are_solved_closed_loop(shared_scenario, tmp_path, name):
    from hmpc_env.commonroad.command import run_scenario

    row = run_scenario({"path": str(shared_scenario(name)), "controller": "auto", "out": str(tmp_path)})
    assert row["counted"] and row["solved"], row["reason"]


def test_a_recorded_follower_cut_by_the_selection_still_paces_the_goal_window(shared_scenario):
    """USA_US101-4's recorded follower (6-12 m behind, 3 m/s at the end) was the fifth vehicle by
    relevance, cut from the planner's input, and the ego paced to its goal window at 2.7 m/s; the
    nearest follower now comes along (it bounds no plan of the lower level) and the pace to the
    window keeps its front behind the ego until the window opens."""
    from dataclasses import replace

    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.adapter import PlannerAdapter
    from hmpc_env.policy import planner_config_for
    from planners.upper.planner import plan_reference

    env = gym.make("HMPCCommonRoad-v0", config={"scenario_file": str(shared_scenario("USA_US101-4_1_T-1.xml"))})
    env.reset(seed=0)
    base = env.unwrapped
    config = planner_config_for(env)
    adapter = PlannerAdapter(env, horizon=config.lower.horizon, config=base.scenario.adapter)
    inp = adapter.planning_input()
    assert len(inp.obstacles) > base.scenario.adapter.max_obstacles
    follower = next(o for o in inp.obstacles if o.follower)
    assert follower.states[0, 0] < -5.0 and np.all(np.isfinite(follower.states[:, 3]))
    goal = inp.road.goal
    pace = 0.5 * (goal.start + goal.end) / goal.opens
    alone = plan_reference(replace(inp, obstacles=tuple(o for o in inp.obstacles if not o.follower)), config.upper)
    assert alone.v_ref == pytest.approx(pace)
    paced = plan_reference(inp, config.upper)
    assert paced.v_ref > pace + 0.5  # the follower's mean predicted speed less what its gap allows
    env.close()


def test_a_junction_connectors_edges_that_are_no_curb_widen_the_driving_area(shared_scenario):
    """ZAM_Tjunction-1_18's left turn (a 5 m radius in a 3.2 m connector): where road goes on beyond
    the connector's edge (the checker's road boundary, any lanelet), the road view gives it
    junction_edge_room, so the MPCC's boundary_margin is kept from the road's edge; a curb (the
    approach road's right edge, continued into the connector) and the lanes before the junction
    keep their own edges."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.adapter import PlannerAdapter
    from planners.geometry import RoadGeometry

    # at the 0.1 m this test was written for: a wider room needs a wider strip clear beyond the edge,
    # which the crossing lanes' last metres do not have
    env = gym.make("HMPCCommonRoad-v0", config={"scenario_file": str(shared_scenario("ZAM_Tjunction-1_18_T-1.xml")),
                                                "adapter": {"junction_edge_room": 0.1}})
    env.reset(seed=0)
    base = env.unwrapped
    room = base.scenario.adapter.junction_edge_room
    assert room == 0.1
    view = PlannerAdapter(env, config=base.scenario.adapter).road_view()
    lane = view.lanes[view.ego_lane]
    assert lane.room_left is not None and lane.room_right is not None
    net = base.road.network
    spans = net.chain_ahead(base.route_position.index, base.route_position.longitudinal, 60.0, base.route_for_chain)
    conn = next(sp for sp in spans if net.lane(sp.index).meta.junction is not None)
    begins = -base.route_position.longitudinal + net.lane(spans[0].index).length  # the connector's first station
    inside = (lane.station > begins + 2.0) & (lane.station < begins + net.lane(conn.index).length - 2.0)
    assert np.all(lane.room_left[~inside & (lane.station < begins - 1.0)] == 0.0)  # the approach: its own edges
    assert np.all(lane.room_left[inside] == room)  # the junction's interior on the left of the left turn
    right = lane.room_right[inside]  # on the right the approach road's curb, then the crossing lanes
    assert (right[:5] == 0.0).all() and (right[-10:] == room).all()
    plain = RoadGeometry.from_view(replace_rooms(view))
    wide = RoadGeometry.from_view(view)
    k = wide.lane == view.ego_lane
    assert np.allclose(wide.left_edge[k] - plain.left_edge[k], lane.room_left)
    env.close()


def replace_rooms(view):
    from dataclasses import replace

    return replace(view, lanes=tuple(replace(ln, room_left=None, room_right=None) for ln in view.lanes))


def test_an_oncoming_lanelet_beside_the_route_is_an_overtaking_lane(shared_scenario):
    """ZAM_Over's two lanelets are each other's opposite-direction left neighbour: the oncoming one,
    driven the row's way, is the row's leftmost lane (``meta.oncoming``), changes allowed across the
    non-solid marking between them, so a static obstacle across the ego's lane can be passed; the
    route's length is still its own lane's."""
    from hmpc_env.road.route import RouteTracker

    problem = load(shared_scenario("ZAM_Over-1_1.xml"))
    net = problem.network(16.67)
    own = net.commonroad_lanes[1000]
    passing = net.commonroad_overtaking[1001]
    assert passing == (*own[:2], 0) and own[2] == 1
    lane, opp = net.lane(passing), problem.scenario.lanelet_network.find_lanelet_by_id(1001)
    assert lane.meta.oncoming and not net.lane(own).meta.oncoming
    start = lane.map_points(np.array([0.0]))[0]
    assert np.hypot(*(start - opp.center_vertices[-1])) < 0.5  # driven from 1001's end to its start
    assert net.may_change(own, "left", 30.0) and net.may_change(passing, "right", 30.0)
    assert not net.may_change(passing, "left", 30.0)
    assert RouteTracker(net, [(*own[:2], None)]).length == pytest.approx(net.lane(own).length)
    # a two-way street keeps the lanelet's own marks: an oncoming lane is no lane of a junction
    lohmar = load(shared_scenario("DEU_Lohmar-13_1_T-1.xml")).network(16.67)
    assert all(lohmar.lane(ix).meta.junction is None for ix in lohmar.commonroad_overtaking.values())


def test_the_oncoming_lane_is_in_the_road_view_only_to_pass_a_static_obstacle(shared_scenario):
    """The oncoming lane joins the road view while a static obstacle lies ahead in the ego's row
    (ZAM_Over's 6 x 3.5 m obstacle 30 m ahead), not on a two-way street without one (DEU_Lohmar's
    route runs beside oncoming lanelets): it is there to pass, not to drive."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.adapter import PlannerAdapter

    seen = {}
    for name in ("ZAM_Over-1_1.xml", "DEU_Lohmar-13_1_T-1.xml"):
        env = gym.make("HMPCCommonRoad-v0", config={"scenario_file": str(shared_scenario(name))})
        env.reset(seed=0)
        base = env.unwrapped
        net = base.road.network
        f, t, _ = base.route_position.index
        assert name != "DEU_Lohmar-13_1_T-1.xml" or any(
            net.lane((f_, t_, 0)).meta.oncoming for f_, t_, _ in base.route_for_chain)
        view = PlannerAdapter(env, config=base.scenario.adapter).road_view()
        seen[name] = [ln.key.endswith("-/0/-1") for ln in view.lanes]
        env.close()
    assert seen["ZAM_Over-1_1.xml"] == [True, False]
    assert not any(seen["DEU_Lohmar-13_1_T-1.xml"])


def test_the_reference_path_keeps_out_of_a_standing_obstacle(shared_scenario):
    """J_dynamic counts the points within sqrt(6) m of an obstacle's centre at 0.4 each: ZAM_Over's
    cheapest path changed lanes past the 6 x 3.5 m static obstacle's side (two points counted),
    the lower level took the obstacle for a lead on that path and braked. A point in a standing
    obstacle's box grown by ``blocked_clearance`` costs ``alpha_blocked``: the path changes lanes
    before it."""
    from dataclasses import replace

    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.adapter import PlannerAdapter
    from hmpc_env.policy import planner_config_for
    from planners.upper.cost import standing_boxes
    from planners.upper.planner import plan_upper

    env = gym.make("HMPCCommonRoad-v0", config={"scenario_file": str(shared_scenario("ZAM_Over-1_1.xml"))})
    env.reset(seed=0)
    base = env.unwrapped
    config = planner_config_for(env)
    inp = PlannerAdapter(env, horizon=config.lower.horizon, config=base.scenario.adapter).planning_input()
    (box,) = standing_boxes(inp.obstacles, 0.0)

    def clearance(upper) -> float:  # the path's least distance to the obstacle's box over 60 m
        x, y = plan_upper(inp, upper).path.evaluate(np.arange(0.0, 60.0, 0.25))[:2]
        c, s = np.cos(box[2]), np.sin(box[2])
        u = np.abs((x - box[0]) * c + (y - box[1]) * s) - box[3]
        v = np.abs((y - box[1]) * c - (x - box[0]) * s) - box[4]
        return float(np.min(np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0))))

    assert clearance(config.upper) > 1.2
    assert clearance(replace(config.upper, alpha_blocked=0.0)) < 0.8
    env.close()


def test_a_turn_carried_on_past_its_connector_gets_the_junctions_edge_room(shared_scenario):
    """An intersection names each turn's first lanelet: USA_Peach's left turn goes on in an unmarked
    15.6 m lanelet (43648) that the other connectors cross, ending in a 5 m radius 3.0-3.4 m wide.
    It is a connector's continuation, and its edges move out by junction_edge_room where road goes
    on beyond them, as a connector's do: within its own edges the body's front outer corner was
    pinned to the boundary margin and the ego crept through the turn at 0.4 m/s, short of its
    goal; the lanes before the junction and after it keep their edges."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.commonroad.network import connector_continuations, junctions

    problem = load(shared_scenario("USA_Peach-4_8_T-1.xml"))
    ln = problem.scenario.lanelet_network
    turns = junctions(ln)
    assert 43648 not in turns and turns[43834][1] == "left" and 43648 in ln.find_lanelet_by_id(43834).successor
    carried = connector_continuations(ln, turns)
    assert 43648 in carried and 43616 not in carried  # the turn goes on; the road after it is no junction
    env = gym.make("HMPCCommonRoad-v0", config={"scenario_file": str(shared_scenario("USA_Peach-4_8_T-1.xml"))})
    env.reset(seed=0)
    base = env.unwrapped
    net = base.road.network
    room = base.scenario.adapter.junction_edge_room
    turn = net.commonroad_lanes[43648]
    s = np.linspace(0.0, net.lane(turn).length, 20)
    left, right = base.edge_room(turn, s, room)
    assert (right == room).sum() > 5  # the outer edge of the turn's end: the crossing connectors
    assert base.edge_room(net.commonroad_lanes[43616], s[:5], room) is None
    env.close()



def test_the_episode_record_holds_only_vehicles_in_the_scene(shared_scenario):
    """A recorded vehicle before its first or after its last step waits far away (replay.PARKED);
    recorded there, it stretched the trajectory picture of DEU_Lohmar to a million metres."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401
    from hmpc_env.commonroad.replay import PARKED
    from hmpc_env.runner import run_episode
    from hmpc_env.shared_control import PlannerController

    # the ego gets 9 s into the scene, past some recordings' ends
    env = gym.make("HMPCCommonRoad-v0", config={"scenario_file": str(shared_scenario("DEU_Lohmar-13_1_T-1.xml")),
                                               "planner": {"lower": {"budget": "iterations"}}})
    controller = PlannerController(env, mode="auto")
    absent = []

    def note_absent(_episode) -> bool:
        absent.extend(v for v in env.unwrapped.road.vehicles if not getattr(v, "present", True))
        return True

    ep = run_episode(env, controller, 0, on_step=note_absent)
    assert absent  # some recorded vehicle was not in the scene at some step
    assert ep.others and all(abs(row[1]) < 0.5 * PARKED and abs(row[2]) < 0.5 * PARKED
                             for track in ep.others.values() for row in track)
    env.close()


@pytest.mark.slow
def test_shared_control_changes_lanes_through_dense_recorded_traffic(shared_scenario, tmp_path):
    """USA_US101-23 with a lane-keeping human: three lane changes left through dense recorded lanes.
    The upper level's moving boxes, lengthened by a headway times each car's own speed (22 m for a
    car at 15 m/s), left no gap there and the ego never changed lanes; lengthened by the closing
    time times the speed difference to the ego, the gaps of traffic at the ego's speed stay open."""
    from hmpc_env.commonroad.command import run_scenario

    row = run_scenario({"path": str(shared_scenario("USA_US101-23_1_T-1.xml")), "controller": "hmpc",
                        "overrides": {"human": "lane-keep"}, "out": str(tmp_path)})
    assert row["counted"] and row["solved"], row["reason"]
