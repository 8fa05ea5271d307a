"""The ``filter`` planner mode: a minimal-intervention safety filter (only J_h as cost, every
constraint of eq. (17)). It passes a safe human command through and changes an unsafe one."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planners.hierarchical import HierarchicalPlanner, PlannerConfig
from planners.lower.mpcc import MPCCConfig
from planners.lower.solvers import SolverOptions
from planners.types import HumanInput, PlanLevel
from planners.warmup import straight_input

# its module-scoped fixture is built once: under xdist every test of the module runs in one worker
pytestmark = pytest.mark.xdist_group("filter_mode")


@pytest.fixture(scope="module")
def planners():
    lower = MPCCConfig(budget_ms=1000.0, solver=SolverOptions(backend="rti"))
    return {mode: HierarchicalPlanner(PlannerConfig(mode=mode, lower=lower, budget_ms=1000.0))
            for mode in ("filter", "hmpc")}


def _command(planner, human: HumanInput, speed: float = 5.0, obstacle: float | None = None, cycles: int = 3):
    """The command after a few cycles; ``obstacle``: a car parked this far ahead [m]."""
    planner.reset()
    inp = straight_input(planner.config.lower.horizon.times, speed=speed, obstacle=obstacle is not None)
    tracks = tuple(dataclasses.replace(t, states=t.states + [obstacle - 40.0, 0, 0, 0]) for t in inp.obstacles)
    inp = dataclasses.replace(inp, human=human, obstacles=tracks)
    for _ in range(cycles):  # a few cycles on the same input: warm started as in the loop
        out = planner.plan(inp)
    return out


def test_filter_passes_a_safe_human_command_through(planners):
    human = HumanInput(accel=0.5, steer=0.0)  # gentle throttle, straight on an empty straight lane
    filt = _command(planners["filter"], human)
    shared = _command(planners["hmpc"], human)
    assert filt.status is PlanLevel.SHARED and not filt.fallback
    assert abs(filt.command[0] - human.accel) < 0.05 and abs(filt.command[1]) < 0.01, filt.command
    # shared control also pulls toward the reference speed and path: it intervenes more
    gap = np.hypot(filt.command[0] - human.accel, filt.command[1] - human.steer)
    assert gap <= np.hypot(shared.command[0] - human.accel, shared.command[1] - human.steer) + 1e-6


def test_filter_changes_a_command_that_would_leave_the_road(planners):
    human = HumanInput(accel=0.0, steer=0.5)  # hard left at 8 m/s on a 3.5 m lane: off the road within 1 s
    out = _command(planners["filter"], human, speed=8.0)
    assert out.status.solved, out.status
    assert out.command[1] < 0.5 - 0.1, out.command  # the filter takes steering away
    lateral = out.plan.z[:, 1]
    assert np.all(np.abs(lateral) < 1.75), "the filtered plan stays inside the lane's boundaries"


def test_filter_brakes_for_a_parked_car_only_when_it_must(planners):
    human = HumanInput(accel=1.0, steer=0.0)  # throttle toward a parked car in the lane
    far = _command(planners["filter"], human, speed=12.0, obstacle=60.0)
    assert abs(far.command[0] - human.accel) < 0.05, far.command  # 60 m ahead: braking later is safe
    near = _command(planners["filter"], human, speed=12.0, obstacle=18.0)
    assert near.command[0] < 0.0, near.command  # 18 m at 12 m/s: it must slow down now
