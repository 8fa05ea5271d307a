"""The upper level of the hierarchical planner: the reference path and speed (paper Sec. 3.1).

Entry point: :func:`plan_reference` (or :func:`plan_upper` for the lattice, spirals, costs
and timings as well), configured by the frozen :class:`UpperConfig`. The stages live in
``spiral`` (cubic spirals by Newton), ``lattice`` (rows of endpoints, Algorithm 1), ``cost``
(eq. (6)), ``astar``, ``path`` (composition, boundaries), ``fit`` (piecewise polynomials and
their CasADi evaluation) and ``speed`` (Sec. 3.1.4).
"""
from planners.upper.fit import casadi_evaluate, path_parameter_size, path_parameters
from planners.upper.planner import UpperConfig, UpperPlan, plan_reference, plan_upper
from planners.upper.spiral import SpiralOptions, SpiralStatus

__all__ = [
    "SpiralOptions",
    "SpiralStatus",
    "UpperConfig",
    "UpperPlan",
    "casadi_evaluate",
    "path_parameter_size",
    "path_parameters",
    "plan_reference",
    "plan_upper",
]
