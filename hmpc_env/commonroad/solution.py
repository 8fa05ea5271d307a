"""hmpc's ego as CommonRoad's kinematic single-track (KS) model; solution files and the checker.

KS (commonroad-vehicle-models) integrates the rear axle: x' = v cos(psi), psi' = v tan(delta) /
l_wb, with v the rear axle's speed. Its states carry the position of the body's centre, the
rear axle plus b along the heading (``commonroad_dc`` feasibility: ``_state_to_array``). hmpc's
ego (eq. (1)) carries its centroid, l_r ahead of the rear axle, and the centroid's speed, whose
direction is the heading plus the slip angle beta = atan(l_r tan(delta) / (l_f + l_r)). So:

- position = centroid + (b - l_r) along the heading (the same point when l_r = b, the BMW 320i preset);
- orientation = phi, steering angle = delta;
- velocity = v cos(beta): the rear axle moves along the heading at the centroid speed's projection.
"""
from __future__ import annotations

import numpy as np

from planners.lower.model import slip_angle
from planners.types import VehicleParams

KS_B = 1.4227170936  # CommonRoad's BMW 320i: centre to rear axle [m] (vehicle parameters 2, "b")


def ks_state(z, params: VehicleParams, time_step: int, b: float = KS_B):
    """The KSState of hmpc's map-frame state z = (x, y, v, phi, delta, s) at ``time_step``."""
    from commonroad.scenario.state import KSState

    x, y, v, phi, delta = (float(a) for a in z[:5])
    beta = slip_angle(delta, params)
    shift = b - params.l_r
    return KSState(time_step=int(time_step), position=np.array([x + shift * np.cos(phi), y + shift * np.sin(phi)]),
                   steering_angle=delta, velocity=float(v * np.cos(beta)), orientation=phi)


def solution_for(problem, states: list):
    """A CommonRoad ``Solution`` of the KS states (KS model, BMW_320i, cost function SM1)."""
    from commonroad.common.solution import CostFunction, PlanningProblemSolution, Solution, VehicleModel, VehicleType
    from commonroad.scenario.trajectory import Trajectory

    pps = PlanningProblemSolution(planning_problem_id=problem.problem.planning_problem_id,
                                  vehicle_model=VehicleModel.KS, vehicle_type=VehicleType.BMW_320i,
                                  cost_function=CostFunction.SM1,
                                  trajectory=Trajectory(states[0].time_step, states))
    return Solution(problem.scenario.scenario_id, [pps])


def write(solution, folder) -> str:
    """The solution file written with ``CommonRoadSolutionWriter``; returns its path."""
    from pathlib import Path

    from commonroad.common.solution import CommonRoadSolutionWriter

    Path(folder).mkdir(parents=True, exist_ok=True)
    writer = CommonRoadSolutionWriter(solution)
    writer.write_to_file(output_path=str(folder), overwrite=True)
    return str(Path(folder) / f"solution_{solution.benchmark_id}.xml")


def check(problem, solution) -> tuple[bool, str, float]:
    """(valid, failure reason or '', SM1 cost) by the drivability checker (``valid_solution``)
    and ``CostFunctionEvaluator``. The checker raises on the first failed check: its exception
    class and message are the reason."""
    import warnings

    from commonroad_dc.feasibility.solution_checker import valid_solution

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ok, results = valid_solution(problem.scenario, problem.problems, solution)
    except Exception as err:  # noqa: BLE001 - SolutionCheckerException and its kinds: the verdict, not a crash
        return False, f"{type(err).__name__}: {str(err).splitlines()[0]}", float("nan")
    if not ok:
        bad = [pp for pp, r in results.items() if not r[0]]
        return False, f"kinematically infeasible (planning problem {bad})", float("nan")
    return True, "", cost(problem, solution)


def cost(problem, solution) -> float:
    try:
        from commonroad_dc.costs.evaluation import CostFunctionEvaluator

        evaluator = CostFunctionEvaluator.init_from_solution(solution)
        result = evaluator.evaluate_solution(problem.scenario, problem.problems, solution)
        return float(result.total_costs)
    except Exception:  # noqa: BLE001 - the cost is a report, never a reason to lose the verdict
        return float("nan")
