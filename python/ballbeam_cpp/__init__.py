"""ballbeam-cpp: reference solver for the ball-and-beam optimal control problem.

The problem is the fixed-final-time ball-and-beam problem of Palmer & Feng (1999): drive
``x = [r, r', theta, theta']`` from ``x0`` to ``xf`` in time ``T`` minimising
``J = int_0^T sum_i Q_i (x_i - xf_i)^2 + R u^2 dt``. The numerical work is done by the
private C++ extension ``ballbeam_cpp._core``; this package is its public face.

Examples
--------
>>> import ballbeam_cpp
>>> solution = ballbeam_cpp.solve(ballbeam_cpp.Problem())
>>> solution.status
<Status.converged: 'converged'>
"""

from __future__ import annotations

from . import _core
from .batch import solve_many
from .compare import ComparisonReport, compare
from .problem import Problem
from .rating import RatingMap, rate_controllers, read_rating_map
from .solution import Solution, Status
from .solve import CancelToken, solve
from .sweep import SweepResult, read_sweep, run_sweep

__all__ = [
    "CancelToken",
    "ComparisonReport",
    "Problem",
    "RatingMap",
    "Solution",
    "Status",
    "SweepResult",
    "__version__",
    "compare",
    "rate_controllers",
    "read_rating_map",
    "read_sweep",
    "run_sweep",
    "solve",
    "solve_many",
]

__version__: str = _core.__version__
