"""The lower level (Sec. 3.2): the shared-control MPCC of eq. (17).

* :mod:`model` - eq. (1) and its RK4 step, eqs. (2)-(3), for CasADi and numpy
* :mod:`problem` - the OCP: costs (7)-(12), constraints (13)-(17), parameters
* :mod:`solvers` - backends: Gauss-Newton SQP with hpipm, its real-time iteration, ipopt
* :mod:`codegen` - generated C compiled once and cached on disk
* :mod:`fallback` - shifted previous plan, braking along the reference path
* :mod:`mpcc` - :class:`MPCCConfig` and :class:`MPCC`, the per-cycle entry point
* :mod:`paths` - reference paths from polylines (tests, benchmarks, simple users)
"""
from planners.lower.model import rk4_step, rollout
from planners.lower.mpcc import MPCC, MPCCConfig, MPCCWeights
from planners.lower.paths import reference_from_polyline
from planners.lower.solvers import SolverOptions

__all__ = ["MPCC", "MPCCConfig", "MPCCWeights", "SolverOptions", "reference_from_polyline", "rk4_step", "rollout"]
