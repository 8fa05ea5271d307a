"""Shared fixtures."""
from __future__ import annotations

import pytest

from planners.lower.mpcc import MPCC, MPCCConfig


@pytest.fixture(scope="module")
def mpcc() -> MPCC:
    """One MPCC per test module, solvers prepared, with no wall-clock budget: these tests check
    what each level solves, not the machine's load."""
    m = MPCC(MPCCConfig(budget_ms=1000.0))
    m.prepare()
    return m


@pytest.fixture()
def planner(mpcc: MPCC) -> MPCC:
    mpcc.reset()
    return mpcc
