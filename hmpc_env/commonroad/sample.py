"""The sample scenario shipped with hmpc (``scenarios/ZAM_HMPC-1_1_T-1.xml``), written here by
``python -m hmpc_env.commonroad.sample``: a straight two-lane road, 300 m, a car replaying 10 m/s
in the ego's lane 40 m ahead, the ego at 12 m/s with a goal 230-290 m down the road. It is
``HMPCCommonRoad-v0``'s default ``scenario_file``; real recorded scenarios come from CommonRoad."""
from __future__ import annotations

from pathlib import Path

import numpy as np

SAMPLE = Path(__file__).resolve().parent / "scenarios" / "ZAM_HMPC-1_1_T-1.xml"
LENGTH, WIDTH, STEPS = 300.0, 3.5, 300  # road [m], lane [m], time steps of 0.1 s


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

    x = np.linspace(0.0, LENGTH, 31)

    def line(y):
        return np.column_stack([x, np.full_like(x, y)])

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
    states = [KSState(time_step=k, position=np.array([50.0 + 1.0 * k, -WIDTH / 2]), orientation=0.0, velocity=10.0,
                      steering_angle=0.0) for k in range(1, STEPS + 1)]
    car = DynamicObstacle(scenario.generate_object_id(), ObstacleType.CAR, Rectangle(4.5, 1.8),
                          InitialState(time_step=0, position=np.array([50.0, -WIDTH / 2]), orientation=0.0,
                                       velocity=10.0, yaw_rate=0.0, slip_angle=0.0),
                          TrajectoryPrediction(Trajectory(1, states), Rectangle(4.5, 1.8)))
    scenario.add_objects(car)
    start = InitialState(time_step=0, position=np.array([10.0, -WIDTH / 2]), orientation=0.0, velocity=12.0,
                         yaw_rate=0.0, slip_angle=0.0)
    goal = GoalRegion([CustomState(time_step=Interval(0, STEPS), orientation=AngleInterval(-0.5, 0.5),
                                   position=Rectangle(60.0, 2 * WIDTH, center=np.array([260.0, 0.0])))])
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
