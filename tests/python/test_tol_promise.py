"""`tol` is a promise: at tol 1e-10 the error of z(0) is at most tol (issue 24, item 4).

The error is max_i |z_i(0) - zref_i(0)| / max(|zref_i(0)|, 1), the norm `tol` is defined in,
against a solve at tol 1e-13 (1e-12 where that does not converge). That reference agrees with
COLNEW at tol 1e-12 to 1.4e-14 or better on the four cases of tools/bench.py, on 20 points of
the 41 x 21 value-function grid and on the range problems R = 0.01 at T = 6 and T = 60
(measured; docs/design-shooting.md, "Accuracy"). Each test counts the problems whose error
exceeds tol and bounds the count, so that one outlier shows up with the others' errors
beside it.
"""

from __future__ import annotations

import numpy as np
import pytest

from ballbeam_cpp import Problem, Solution, solve, solve_many

TOL = 1e-10
#: The reference's tolerances, tightest first: the first that converges is used (as
#: tools/bench_map.py does): the T = 2 range problem converges at 1e-12, not at 1e-13.
REFERENCE_TOLS = (1e-13, 1e-12)

#: T = 0.5 from x0_1 = 0.1, near the edge of reachability: the costates are about 3e5, and
#: neither our solve nor COLNEW converges at tol 1e-12 (ours stalls in the continuation after
#: 1-2 s, COLNEW runs out of mesh). Its reference is our tol 1e-11 solve, which agrees with
#: COLNEW at tol 1e-10 and 1e-11 to 3e-12.
REFERENCE_TOL_EXCEPTIONS = {repr({"T": 0.5, "x0": (0.1, 0.0, 0.0, 0.0)}): (1e-11,)}


def _reference(problem: Problem, tols: tuple[float, ...] = REFERENCE_TOLS) -> Solution:
    for tol in tols:
        reference = solve(problem, tol=tol)
        if reference.converged:
            break
    return reference


def _error(solution: Solution, reference: Solution) -> float:
    assert solution.converged and reference.converged, (solution.message, reference.message)
    scale = np.maximum(np.abs(reference.z0), 1.0)
    return float(np.max(np.abs(solution.z0 - reference.z0) / scale))


def _exceeding(errors: dict[str, float]) -> dict[str, float]:
    return {name: error for name, error in errors.items() if error > TOL}


def _range_cases() -> list[dict[str, object]]:
    import test_range

    cases = list(test_range.ONE_FACTOR) + test_range._random_cases(12, seed=2026)
    return [{**test_range.PAPER, **changes, "_name": repr(changes)} for changes in cases]


def test_tol_bounds_the_error_over_the_range_tests() -> None:
    # Measured over these 58 problems: none above tol, the worst 5.7e-11 (T = 10 and T = 20),
    # the median 1.2e-13. So none may exceed tol (K = 0, worst at most 1 x tol).
    errors = {}
    for case in _range_cases():
        name = str(case.pop("_name"))
        problem = Problem(**case)  # type: ignore[arg-type]
        reference = _reference(problem, REFERENCE_TOL_EXCEPTIONS.get(name, REFERENCE_TOLS))
        errors[name] = _error(solve(problem, tol=TOL), reference)
    assert len(errors) == 58
    assert _exceeding(errors) == {}, _exceeding(errors)


def _grid() -> list[Problem]:
    """The 41 x 21 grid of tools/bench_sweep.py: x0_1 in [-4, 4] by x0_3 in [-0.4, 0.4]."""
    return [
        Problem(x0=(float(a), 0.0, float(b), 0.0))
        for a in np.linspace(-4.0, 4.0, 41)
        for b in np.linspace(-0.4, 0.4, 21)
    ]


@pytest.fixture(scope="module")
def grid_references() -> list[Solution]:
    return [_reference(problem) for problem in _grid()]


def _grid_errors(solutions: list[Solution], references: list[Solution]) -> dict[str, float]:
    return {
        repr(tuple(float(v) for v in s.problem.x0)): _error(s, r)
        for s, r in zip(solutions, references)
    }


def test_tol_bounds_the_error_on_the_grid_cold(grid_references: list[Solution]) -> None:
    # Measured: none of the 861 points above tol, the worst 2.6e-11 at x0 = (+-3.6, 0, +-0.28,
    # 0), the median 1.5e-13. So none may exceed tol.
    errors = _grid_errors([solve(p, tol=TOL) for p in _grid()], grid_references)
    assert _exceeding(errors) == {}, max(errors.values())


@pytest.fixture(scope="module")
def warm_grid_errors(grid_references: list[Solution]) -> dict[str, float]:
    """solve_many's warm starts (serial: the sweep's order and chunks) over the same grid."""
    solutions = solve_many(_grid(), tol=TOL, workers=1, progress=False)
    return _grid_errors(solutions, grid_references)


def test_tol_bounds_the_error_on_the_grid_warm(warm_grid_errors: dict[str, float]) -> None:
    # Measured with the convergence test that trusts Deuflhard's estimate only with a fresh
    # Jacobian: none of the 861 above tol, the worst 4.5e-11 (before it: x0 = (3.6, 0, 0.16, 0)
    # at 3.4e-10, stopped on the estimate with a secant Jacobian 10 % off). None may exceed tol.
    assert _exceeding(warm_grid_errors) == {}, _exceeding(warm_grid_errors)
