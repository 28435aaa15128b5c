"""Cross-check of ``ballbeam_cpp.solve`` against an independent scipy ``solve_bvp`` solver.

``scipy_reference.py`` (beside this file) restates the problem from the paper and solves
its state/costate BVP by collocation, sharing no code with the C++ core. Agreement of
the two on z(0), J* and the trajectory, on problems other than the paper's, checks the
core's model (dynamics, costate equations, cost) as well as its numerics.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import ballbeam_cpp as bb
from ballbeam_cpp import _core


def _load_reference():
    # Loaded by path so the test does not depend on pytest's import mode or sys.path.
    name = "scipy_reference"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


ref = _load_reference()

#: Tolerance of both solves. For ours it bounds the boundary and segment-matching
#: defects; for solve_bvp the relative collocation residual, which leaves scipy's z(0)
#: within 1e-12 absolute, 1e-13 relative, of the exact solution on these cases
#: (Richardson estimate, see ref.CASES; our solve at tol = 1e-12 agrees with it to 1e-13).
TOL = 1e-10

# All three comparisons are relative to max(1, |reference|_inf), since the costates
# reach |lambda| ~ 110 while some states are exactly 0. The differences are ours' error
# at tol = 1e-10 (ours at tol = 1e-12 agrees with scipy to 1e-13), measured at most 2e-11
# on z(0), on J* and on the trajectory (CVODES' dense output against scipy's C1 cubic
# interpolant, at 2001 times), the largest on the short horizon and the R = 0.1 cases.
# 1e-9, nine digits (the accuracy the paper asks of z(0), Section 4), leaves a margin of
# 50x for changes in segmentation and Newton path, and still catches a model error as
# small as a relative 1e-6 in alpha, beta or R (which moves z(0) and J* by ~1e-7).
Z0_RTOL = 1e-9
COST_RTOL = 1e-9
TRAJECTORY_RTOL = 1e-9

#: Fractions of T at which the trajectories are compared.
TIME_FRACTIONS = (0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0)


@functools.cache
def reference(name: str) -> dict:
    result = ref.reference_solve(**ref.CASES[name], tol=TOL)
    assert result["success"], result["message"]
    return result


@functools.cache
def ours(name: str) -> bb.Solution:
    problem = bb.Problem(**ref.CASES[name])
    return bb.solve(problem, method="shooting", tol=TOL)


def _scale(values: np.ndarray) -> float:
    return max(1.0, float(np.max(np.abs(values))))


@pytest.mark.parametrize("name", list(ref.CASES))
def test_core_model_matches_the_reference_model(name: str) -> None:
    # The same vector field, Jacobian and running cost, written independently in C++ and
    # here; they differ only by rounding (measured <= 3e-16 relative). 1e-14 allows a
    # few ulps of reordering on values of size ~100 and nothing more.
    case = ref.CASES[name]
    model = ref._Model(case["alpha"], case["beta"], case["x0"], case["xf"], case["Q"], case["R"])
    core = bb.Problem(**case).to_core()
    rng = np.random.default_rng(20260512)
    for z in rng.normal(scale=3.0, size=(10, 8)):
        column = z[:, None]
        expected_rhs = model.fun(0.0, column)[:, 0]
        expected_jac = model.fun_jac(0.0, column)[:, :, 0]
        expected_cost = model.running_cost(column)[0]
        np.testing.assert_allclose(
            _core.hamiltonian_rhs(core, z),
            expected_rhs,
            rtol=0.0,
            atol=1e-14 * _scale(expected_rhs),
        )
        np.testing.assert_allclose(
            _core.hamiltonian_jacobian(core, z),
            expected_jac,
            rtol=0.0,
            atol=1e-14 * _scale(expected_jac),
        )
        assert _core.running_cost(core, z) == pytest.approx(expected_cost, rel=1e-14, abs=0.0)


def test_reference_reproduces_the_paper() -> None:
    # The paper prints z(0) to 13 significant digits (rounding <= 5e-12 on lambda3 = -22.5)
    # and J* to 12 (<= 5e-12); solve_bvp at tol = 1e-10 is measured to match both to
    # 1.6e-12. 1e-11 is that rounding plus scipy's own <= 1e-12 error, with a margin.
    result = reference("paper")
    np.testing.assert_allclose(result["z0"], ref.PAPER_Z0, rtol=0.0, atol=1e-11)
    assert result["cost"] == pytest.approx(ref.PAPER_COST, rel=0.0, abs=1e-11)


@pytest.mark.parametrize("name", list(ref.CASES))
def test_initial_state_and_costate(name: str) -> None:
    solution, expected = ours(name), reference(name)
    assert solution.converged, solution.message
    z0 = expected["z0"]
    np.testing.assert_allclose(solution.z0, z0, rtol=0.0, atol=Z0_RTOL * _scale(z0))


@pytest.mark.parametrize("name", list(ref.CASES))
def test_cost(name: str) -> None:
    solution, expected = ours(name), reference(name)
    assert solution.converged, solution.message
    assert solution.cost == pytest.approx(expected["cost"], rel=COST_RTOL, abs=0.0)


@pytest.mark.parametrize("name", list(ref.CASES))
def test_trajectory(name: str) -> None:
    solution, expected = ours(name), reference(name)
    assert solution.converged, solution.message
    times = np.array(TIME_FRACTIONS) * ref.CASES[name]["T"]
    theirs = expected["sol"].sol(times)
    assert solution(times).shape == theirs.shape
    np.testing.assert_allclose(
        solution(times), theirs, rtol=0.0, atol=TRAJECTORY_RTOL * _scale(theirs)
    )
