"""Shared fixtures, and the order of the tests under pytest-xdist."""
from __future__ import annotations

import os

import pytest

from planners.lower.mpcc import MPCC, MPCCConfig


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``-n``), the tests marked ``slow`` go first, so that the workers do not
    end on one long test while the others wait (the longest first balances best); within each
    part the order is as written. A single process keeps the written order."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(scope="session", autouse=True)
def solvers_live_for_the_session():
    """The process's solver cache (``planners.lower.mpcc._SOLVERS``) keeps a solver only while some
    MPCC holds it, so each test's env built its planner's solvers again (CasADi's problem and
    the compiled library loaded: about 0.2 s a solver, 15 in one RL test). For the tests' process
    it holds them all: a solver keeps no state between solves, as every MPCC of a process already
    shares it. A test that needs solvers of its own (no compiler, a fresh cache folder) replaces
    the cache with monkeypatch, as before."""
    from planners.lower import mpcc as module

    patch = pytest.MonkeyPatch()
    patch.setattr(module, "_SOLVERS", dict(module._SOLVERS.items()))
    yield
    patch.undo()


@pytest.fixture(scope="session")
def mpcc() -> MPCC:
    """One MPCC per test process, solvers prepared, with no wall-clock budget: these tests check
    what each level solves, not the machine's load. Tests take it through ``planner`` (reset)."""
    m = MPCC(MPCCConfig(budget_ms=1000.0))
    m.prepare()
    return m


@pytest.fixture()
def planner(mpcc: MPCC) -> MPCC:
    mpcc.reset()
    return mpcc


@pytest.fixture(autouse=True)
def iteration_budget(request, monkeypatch):
    """Closed-loop tests check what the planner does, not how loaded CI's two cores are: every
    env's planner (hmpc_env.policy.planner_config_for) runs with ``planner.lower.budget:
    iterations``, the deterministic budget sweeps use. A test marked ``wall_budget`` keeps the
    scenario's wall-clock budget."""
    if request.node.get_closest_marker("wall_budget"):
        return
    import dataclasses

    from hmpc_env import policy

    original = policy.planner_config_for

    def with_iterations(env, mode=None, config=None):
        c = original(env, mode, config)
        return dataclasses.replace(c, lower=dataclasses.replace(c.lower, budget="iterations"))

    monkeypatch.setattr(policy, "planner_config_for", with_iterations)
