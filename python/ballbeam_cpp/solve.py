"""Entry point of the solvers: :func:`solve`."""

from __future__ import annotations

import math
import numbers
from typing import Final

import numpy as np

from . import _core
from .problem import Problem
from .solution import Solution

__all__ = ["MAX_TOL", "METHODS", "OPTION_RULES", "solve"]

#: Names accepted by ``solve(method=...)``.
METHODS: Final[tuple[str, ...]] = ("shooting",)

#: Loosest tolerance accepted; the C++ core refuses looser ones.
MAX_TOL: Final[float] = 1.0e-2

# Integer options are C ints in the core.
_MAX_INT: Final[int] = 2**31 - 1

#: What each option must be, as used in the error messages ("<option> <rule>, got <value>").
OPTION_RULES: Final[dict[str, str]] = {
    "method": "must be one of " + ", ".join(repr(m) for m in METHODS),
    "tol": f"must be a finite number in (0, {MAX_TOL:g}]",
    "max_iter": f"must be an integer in [1, {_MAX_INT}]",
    "segments": f"must be None (automatic) or an integer in [1, {_MAX_INT}]",
    "output_points": f"must be None (automatic) or an integer in [2, {_MAX_INT}]",
    "continuation": "must be True or False",
    "verbose": "must be True or False",
}


def _invalid(name: str, value: object) -> ValueError:
    return ValueError(f"{name} {OPTION_RULES[name]}, got {value!r}")


def _tolerance(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _invalid("tol", value)
    tol = float(value)
    if not (math.isfinite(tol) and 0.0 < tol <= MAX_TOL):
        raise _invalid("tol", tol)
    return tol


def _integer(name: str, value: object, lowest: int, *, optional: bool) -> int:
    """Validate an integer option; ``None`` (automatic) becomes the core's 0."""
    if value is None and optional:
        return 0
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _invalid(name, value)
    number = int(value)
    if not lowest <= number <= _MAX_INT:
        raise _invalid(name, number)
    return number


def solve(
    problem: Problem | None = None,
    method: str = "shooting",
    tol: float = 1e-10,
    *,
    max_iter: int = 100,
    segments: int | None = None,
    output_points: int | None = None,
    continuation: bool = True,
    verbose: bool = False,
) -> Solution:
    """Solve the ball-and-beam optimal control problem.

    Parameters
    ----------
    problem : Problem, optional
        The problem; ``None`` means the paper's problem, ``Problem()``.
    method : {"shooting"}
        ``"shooting"``: multiple shooting on the state/costate system (paper eq. (11)),
        integrated by CVODES with forward sensitivities, solved by damped Newton.
    tol : float, default 1e-10
        Tolerance on the boundary and segment-matching residuals, in (0, 1e-2].
    max_iter : int, default 100
        Largest number of Newton iterations, >= 1.
    segments : int, optional
        Number of shooting segments; ``None`` lets the solver choose from ``T``.
    output_points : int, optional
        Size of the output grid ``Solution.t``, >= 2; ``None`` lets the solver choose.
    continuation : bool, default True
        Fall back to a homotopy in ``x0`` when Newton from the linear-quadratic initial
        guess fails.
    verbose : bool, default False
        Log each mesh, continuation step and Newton iteration to stderr.

    Returns
    -------
    Solution
        The result; check ``Solution.converged`` (a solve that fails to converge returns a
        solution with ``converged`` false rather than raising).

    Raises
    ------
    TypeError
        If ``problem`` is neither a :class:`Problem` nor ``None``.
    ValueError
        If an option is invalid; the message names it and its allowed values.
    ballbeam_cpp._core.BallBeamError
        On an internal failure of the C++ core.

    Examples
    --------
    >>> solution = solve()
    >>> solution.converged
    True
    """
    if problem is None:
        problem = Problem()
    elif not isinstance(problem, Problem):
        raise TypeError(f"problem must be a Problem or None, got {type(problem).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise _invalid("method", method)
    tolerance = _tolerance(tol)
    iterations = _integer("max_iter", max_iter, 1, optional=False)
    n_segments = _integer("segments", segments, 1, optional=True)
    n_points = _integer("output_points", output_points, 2, optional=True)
    if not isinstance(continuation, (bool, np.bool_)):
        raise _invalid("continuation", continuation)
    if not isinstance(verbose, (bool, np.bool_)):
        raise _invalid("verbose", verbose)

    options = _core.ShootingOptions()
    options.tol = tolerance
    options.max_iter = iterations
    options.segments = n_segments
    options.output_points = n_points
    options.continuation = bool(continuation)
    options.verbose = bool(verbose)

    result = _core.solve_shooting(problem.to_core(), options)
    return Solution(
        result,
        problem,
        method=method,
        tol=tolerance,
        options={
            "max_iter": iterations,
            "segments": n_segments or None,
            "output_points": n_points or None,
            "continuation": bool(continuation),
        },
    )
