"""The sample scenario shipped with hmpc (``scenarios/ZAM_HMPC-1_1_T-1.xml``), written here by
``python -m hmpc_env.commonroad.sample``: a gently bent two-lane road, 300 m, a car replaying 10 m/s
in the ego's lane 40 m ahead, the ego at 12 m/s with a goal 230-290 m down the road. It is
``HMPCCommonRoad-v0``'s default ``scenario_file``; real recorded scenarios come from CommonRoad."""
from __future__ import annotations

from pathlib import Path

import numpy as np

SAMPLE = Path(__file__).resolve().parent / "scenarios" / "ZAM_HMPC-1_1_T-1.xml"
LENGTH, WIDTH, STEPS, BEND = 300.0, 3.5, 300, 8.0  # road, lane [m], time steps of 0.1 s, bend [m]


def build():
    from commonroad.common.util import AngleInterval, Interval
    from commonroad.geometry.shape import Rectangle
    from commonroad.planning.goal import GoalRegion
    from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType, LineMarking
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType
    from commonroad.scenario.scenario import Scenario, ScenarioID, Tag
    from commonroad.scenario.state import CustomState, InitialState, KSState
    from commonroad.scenario.trajectory import Trajectory

    # a gentle bend (8 m over the 300 m): the checker's road boundary triangulates the convex hull
    # of the road minus the road, which a straight rectangle leaves empty
    x = np.linspace(0.0, LENGTH, 61)
    yc, slope = BEND * np.sin(np.pi * x / LENGTH), BEND * np.pi / LENGTH * np.cos(np.pi * x / LENGTH)
    nx, ny = -slope / np.hypot(1.0, slope), 1.0 / np.hypot(1.0, slope)

    def line(y):  # the line y metres left of the road's centre
        return np.column_stack([x + y * nx, yc + y * ny])

    def on_right_lane(px):
        k = np.interp(px, x, np.arange(len(x)))
        p = np.array([np.interp(k, np.arange(len(x)), c) for c in line(-WIDTH / 2).T])
        return p, float(np.arctan(np.interp(px, x, slope)))

    right = Lanelet(line(-WIDTH), line(-WIDTH / 2), line(0.0), 1, adjacent_left=2, adjacent_left_same_direction=True,
                    line_marking_left_vertices=LineMarking.DASHED, line_marking_right_vertices=LineMarking.SOLID,
                    lanelet_type={LaneletType.HIGHWAY})
    left = Lanelet(line(0.0), line(WIDTH / 2), line(WIDTH), 2, adjacent_right=1, adjacent_right_same_direction=True,
                   line_marking_left_vertices=LineMarking.SOLID, line_marking_right_vertices=LineMarking.DASHED,
                   lanelet_type={LaneletType.HIGHWAY})
    scenario = Scenario(0.1, ScenarioID(country_id="ZAM", map_name="HMPC", map_id=1, configuration_id=1, obstacle_behavior="T",
                                        prediction_id=1), tags={Tag.HIGHWAY, Tag.LANE_CHANGE},
                        author="hmpc", affiliation="hmpc", source="hmpc (synthetic)")
    scenario.add_objects(LaneletNetwork.create_from_lanelet_list([right, left]))
    poses = [on_right_lane(50.0 + 1.0 * k) for k in range(STEPS + 1)]
    states = [KSState(time_step=k, position=poses[k][0], orientation=poses[k][1], velocity=10.0, steering_angle=0.0)
              for k in range(1, STEPS + 1)]
    car = DynamicObstacle(scenario.generate_object_id(), ObstacleType.CAR, Rectangle(4.5, 1.8),
                          InitialState(time_step=0, position=poses[0][0], orientation=poses[0][1],
                                       velocity=10.0, yaw_rate=0.0, slip_angle=0.0),
                          TrajectoryPrediction(Trajectory(1, states), Rectangle(4.5, 1.8)))
    scenario.add_objects(car)
    p0, h0 = on_right_lane(10.0)
    start = InitialState(time_step=0, position=p0, orientation=h0, velocity=12.0, yaw_rate=0.0, slip_angle=0.0)
    pg, hg = on_right_lane(260.0)
    goal = GoalRegion([CustomState(time_step=Interval(0, STEPS), orientation=AngleInterval(-0.5, 0.5),
                                   position=Rectangle(60.0, 3 * WIDTH, center=pg + 0.5 * WIDTH * np.array([-np.sin(hg), np.cos(hg)]),
                                                      orientation=hg))])
    problems = PlanningProblemSet([PlanningProblem(scenario.generate_object_id(), start, goal)])
    return scenario, problems


def write(path: Path = SAMPLE) -> Path:
    from commonroad.common.writer.file_writer_interface import OverwriteExistingFile
    from commonroad.common.writer.file_writer_xml import XMLFileWriter

    scenario, problems = build()
    path.parent.mkdir(parents=True, exist_ok=True)
    XMLFileWriter(scenario, problems, author="hmpc", affiliation="hmpc", source="hmpc (synthetic)").write_to_file(
        str(path), OverwriteExistingFile.ALWAYS)
    return path


if __name__ == "__main__":
    print(write())
