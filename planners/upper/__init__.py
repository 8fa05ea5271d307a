"""The upper level of the hierarchical planner: the reference path and speed (paper Sec. 3.1).

Entry point: :func:`plan_reference` (or :func:`plan_upper` for the lattice, spirals, costs
and timings as well), configured by the frozen :class:`UpperConfig`. The stages live in
``spiral`` (cubic spirals by Newton), ``lattice`` (rows of endpoints, Algorithm 1), ``cost``
(eq. (6)), ``astar``, ``path`` (composition, boundaries), ``fit`` (piecewise polynomials and
their CasADi evaluation) and ``speed`` (Sec. 3.1.4).

What the road view must satisfy: every LaneView's ``station`` is the reference-line station of
its samples (the ego at station 0 of ``RoadView.ego_lane``), samples about every metre (every
0.5 m on arcs tighter than 15 m radius: the lanes are linear between samples), ``left`` /
``right`` index the neighbour that lies there, and ``change_left`` / ``change_right`` are per
sample. The returned ReferencePath has ``status`` (:class:`planners.types.PathStatus`) "ok", "partial" (no spiral chain reached row
Q; the path follows the deepest reachable row's lane) or "no_path" (no spiral out of the ego
solved; the path follows the ego lane's centre and v_ref = 0).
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
