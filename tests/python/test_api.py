"""Tests of the public Python API: Problem, solve, Solution and write_output.

The reference answer is the paper's (Palmer & Feng 1999, Section 4): COLNEW's z(0) to 13
significant digits and the optimal cost J*.
"""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from paper import COST_RTOL, DIAGNOSTIC_BOUND, PAPER_COST, PAPER_Z0, SUMMARY_KEYS, Z0_ATOL
from scipy.integrate import solve_ivp

import ballbeam_cpp
from ballbeam_cpp import Problem, Solution, Status, _core, solve
from ballbeam_cpp.io import CSV_HEADER, write_output
from ballbeam_cpp.problem import FIELD_RULES


@pytest.fixture(scope="module")
def paper() -> Solution:
    return solve(Problem())


# -- package ------------------------------------------------------------------------------


def test_public_names() -> None:
    assert set(ballbeam_cpp.__all__) == {
        "CancelToken",
        "ComparisonReport",
        "Problem",
        "RatingMap",
        "Solution",
        "Status",
        "SweepResult",
        "compare",
        "rate_controllers",
        "read_rating_map",
        "read_sweep",
        "run_sweep",
        "solve",
        "solve_many",
        "__version__",
    }
    assert isinstance(ballbeam_cpp.__version__, str)
    assert ballbeam_cpp.__version__ == _core.__version__


def test_status_mirrors_the_core_enum() -> None:
    assert {member.name for member in Status} == set(_core.Status.__members__)
    assert all(member.value == member.name for member in Status)
    assert Status.converged == "converged"
    assert str(Status.max_iterations) == "max_iterations"


# -- Problem ------------------------------------------------------------------------------


def test_problem_defaults_are_the_papers_problem() -> None:
    problem = Problem()
    assert problem.alpha == 0.7143
    assert problem.beta == 9.81
    assert problem.T == 6.0
    assert problem.R == 1.0
    np.testing.assert_array_equal(problem.x0, [2.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(problem.xf, [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(problem.Q, [1.0, 1.0, 1.0, 1.0])


def test_problem_vectors_are_read_only_float_arrays() -> None:
    problem = Problem(x0=[1, 2, 3, 4])
    for vector in (problem.x0, problem.xf, problem.Q):
        assert vector.dtype == np.float64
        assert vector.shape == (4,)
        assert not vector.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            vector[0] = 5.0


def test_problem_copies_its_inputs() -> None:
    x0 = np.array([1.0, 0.0, 0.0, 0.0])
    problem = Problem(x0=x0)
    x0[0] = 7.0
    assert problem.x0[0] == 1.0


def test_problem_is_immutable() -> None:
    problem = Problem()
    with pytest.raises(AttributeError, match="immutable"):
        problem.T = 3.0  # type: ignore[misc]
    with pytest.raises(AttributeError, match="immutable"):
        problem.new_field = 1
    with pytest.raises(AttributeError, match="immutable"):
        del problem.alpha


def test_problem_accepts_numpy_and_integer_scalars() -> None:
    problem = Problem(alpha=np.float64(0.5), beta=np.int64(10), T=3, R=np.float32(2.0))
    assert (problem.alpha, problem.beta, problem.T, problem.R) == (0.5, 10.0, 3.0, 2.0)
    assert all(type(v) is float for v in (problem.alpha, problem.beta, problem.T, problem.R))


def test_problem_scalar_q_means_four_equal_weights() -> None:
    np.testing.assert_array_equal(Problem(Q=2.5).Q, [2.5, 2.5, 2.5, 2.5])
    assert Problem(Q=1) == Problem()


def test_problem_largest_horizon_is_accepted() -> None:
    assert Problem(T=1e4).T == 1e4


def test_problem_equality_and_hash_are_by_value() -> None:
    assert Problem() == Problem(x0=np.array([2, 0, 0, 0]))
    assert hash(Problem()) == hash(Problem(x0=(2.0, 0.0, 0.0, 0.0)))
    assert Problem() != Problem(T=5.0)
    assert Problem() != Problem(Q=(1, 1, 1, 2))
    assert Problem() != "Problem()"
    assert len({Problem(), Problem(), Problem(R=2.0)}) == 2


def test_problem_replace() -> None:
    changed = Problem().replace(T=4.0, x0=(1, 0, 0, 0))
    assert changed == Problem(T=4.0, x0=(1, 0, 0, 0))
    with pytest.raises(TypeError, match="gamma"):
        Problem().replace(gamma=1.0)
    with pytest.raises(ValueError, match=r"^T must be"):
        Problem().replace(T=-1.0)


def test_problem_repr_evaluates_to_an_equal_problem() -> None:
    problem = Problem(alpha=0.5, T=2.5, x0=(-1.5, 0.4, 0.1, -0.2), Q=(1, 2, 3, 4), R=0.1)
    text = repr(problem)
    assert text.startswith("Problem(alpha=0.5, beta=9.81, T=2.5, x0=(-1.5, 0.4, 0.1, -0.2)")
    assert eval(text, {"Problem": Problem}) == problem


def test_problem_pickles() -> None:
    problem = Problem(T=3.0, Q=2.0)
    assert pickle.loads(pickle.dumps(problem)) == problem


def test_problem_as_dict_is_plain_json() -> None:
    problem = Problem(x0=np.array([1, 2, 3, 4]), Q=3)
    document = problem.as_dict()
    assert json.loads(json.dumps(document)) == document
    assert document == {
        "alpha": 0.7143,
        "beta": 9.81,
        "T": 6.0,
        "x0": [1.0, 2.0, 3.0, 4.0],
        "xf": [0.0, 0.0, 0.0, 0.0],
        "Q": [3.0, 3.0, 3.0, 3.0],
        "R": 1.0,
    }
    assert all(type(v) is float for v in document["x0"])  # type: ignore[union-attr]
    assert Problem(**document) == problem  # type: ignore[arg-type]


def test_problem_to_core_carries_every_field() -> None:
    problem = Problem(alpha=0.5, beta=9.0, T=3.0, x0=(1, 2, 3, 4), xf=(0, 1, 0, 0), Q=2, R=3)
    core = problem.to_core()
    assert (core.alpha, core.beta, core.T, core.R) == (0.5, 9.0, 3.0, 3.0)
    np.testing.assert_array_equal(core.x0, problem.x0)
    np.testing.assert_array_equal(core.xf, problem.xf)
    np.testing.assert_array_equal(core.Q, problem.Q)


_NAN, _INF = math.nan, math.inf

INVALID_FIELDS = [
    # positive scalars
    *[
        (name, value)
        for name in ("alpha", "beta", "R")
        for value in (0.0, -1.0, _NAN, _INF, -_INF, "1.0", None, True, [1.0], (1.0, 2.0), 1j)
    ],
    # final time: (0, 1e4]
    *[
        ("T", value)
        for value in (0.0, -1.0, 1e4 * (1 + 1e-15), 1e300, _NAN, _INF, "6", None, [6.0])
    ],
    # state vectors: 4 finite entries
    *[
        (name, value)
        for name in ("x0", "xf")
        for value in (
            (1.0, 2.0, 3.0),
            (1.0, 2.0, 3.0, 4.0, 5.0),
            (),
            2.0,
            (_NAN, 0.0, 0.0, 0.0),
            (0.0, _INF, 0.0, 0.0),
            (0.0, 0.0, 0.0, -_INF),
            "2,0,0,0",
            ("a", 0, 0, 0),
            [[1.0, 2.0], [3.0, 4.0]],
            [1.0, [2.0], 3.0, 4.0],
            (True, False, False, False),
            None,
        )
    ],
    # weights: a scalar or 4 entries, all finite and > 0
    *[
        ("Q", value)
        for value in (
            0.0,
            -1.0,
            _NAN,
            (1.0, 1.0, 1.0),
            (1.0, 0.0, 1.0, 1.0),
            (1.0, -1.0, 1.0, 1.0),
            (1.0, 1.0, 1.0, _INF),
            "1",
            None,
            [[1.0, 1.0], [1.0, 1.0]],
        )
    ],
]


@pytest.mark.parametrize(("name", "value"), INVALID_FIELDS)
def test_problem_rejects_invalid_field(name: str, value: object) -> None:
    with pytest.raises(ValueError) as info:
        Problem(**{name: value})  # type: ignore[arg-type]
    # The message names the field first and states the allowed range.
    assert str(info.value).startswith(f"{name} {FIELD_RULES[name]}, got ")


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"T": -1}, "T must be a finite number in (0, 10000], got -1.0"),
        ({"T": 2e4}, "T must be a finite number in (0, 10000], got 20000.0"),
        ({"alpha": 0}, "alpha must be a finite number > 0, got 0.0"),
        ({"R": math.nan}, "R must be a finite number > 0, got nan"),
        ({"x0": (1, 2, 3)}, "x0 must have 4 finite entries, got 3 entries"),
        ({"xf": (0, 0, math.inf, 0)}, "xf must have 4 finite entries, got inf at index 2"),
        ({"x0": "abc"}, "x0 must have 4 finite entries, got 'abc'"),
        ({"Q": (1, 1, 0, 1)}, "got 0.0 at index 2"),
    ],
)
def test_problem_error_messages_read_well(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError) as info:
        Problem(**fields)  # type: ignore[arg-type]
    assert message in str(info.value)


def test_problem_keyword_only() -> None:
    with pytest.raises(TypeError):
        Problem(0.7143)  # type: ignore[call-arg]


def test_core_validates_too() -> None:
    # The C++ core refuses what Problem refuses, so no path bypasses validation.
    with pytest.raises(ValueError, match="T"):
        _core.Problem(0.7143, 9.81, -1.0, np.zeros(4), np.zeros(4), np.ones(4), 1.0)


# -- solve: the paper's problem -----------------------------------------------------------


def test_paper_z0(paper: Solution) -> None:
    np.testing.assert_allclose(paper.z0, PAPER_Z0, rtol=0, atol=Z0_ATOL)
    np.testing.assert_array_equal(paper.costate0, paper.z0[4:])


def test_paper_cost(paper: Solution) -> None:
    assert paper.cost == pytest.approx(PAPER_COST, rel=COST_RTOL, abs=0)


def test_paper_outcome(paper: Solution) -> None:
    assert paper.converged is True
    assert paper.status is Status.converged
    assert paper.status == "converged"
    assert isinstance(paper.message, str) and paper.message
    assert paper.method == "shooting"
    assert paper.tol == 1e-10
    assert paper.problem == Problem()
    assert paper.iterations >= 1
    assert paper.segments >= 1
    assert paper.continuation_steps >= 0
    assert paper.solve_time_s > 0.0


def test_paper_diagnostics(paper: Solution) -> None:
    assert paper.minimum is True and paper.conjugate_times.size == 0
    assert 0.0 <= paper.boundary_residual < DIAGNOSTIC_BOUND
    assert 0.0 <= paper.hamiltonian_spread < DIAGNOSTIC_BOUND
    # The reported spread is the one of the reported Hamiltonian samples ...
    spread = np.max(np.abs(paper.hamiltonian - paper.hamiltonian[0]))
    assert paper.hamiltonian_spread == pytest.approx(spread, rel=1e-12, abs=1e-15)
    # ... which are H(z(t)) at the grid points: same formula, rounding only (relative 1e-12
    # of |H| ~ 5e-3 is far above double rounding of the few terms of H, of size ~40).
    core = paper.problem.to_core()
    grid_z = np.vstack((paper.x, paper.costate))
    recomputed = [_core.hamiltonian(core, grid_z[:, k]) for k in range(paper.t.size)]
    np.testing.assert_allclose(paper.hamiltonian, recomputed, rtol=0, atol=1e-12)


def test_paper_stats(paper: Solution) -> None:
    stats = paper.stats
    for key in ("steps", "rhs_evals", "sens_rhs_evals", "jac_evals"):
        assert isinstance(stats[key], int) and stats[key] >= 0
    stats["steps"] = -1  # a copy: the solution is unchanged
    assert paper.stats["steps"] >= 0


def test_paper_trajectory_shapes(paper: Solution) -> None:
    n = paper.t.size
    assert n >= 2
    assert paper.t.shape == (n,)
    assert paper.x.shape == (4, n)
    assert paper.costate.shape == (4, n)
    assert paper.u.shape == (n,)
    assert paper.hamiltonian.shape == (n,)
    assert paper.node_times.shape == (paper.segments + 1,)
    assert paper.t[0] == 0.0
    assert paper.t[-1] == paper.problem.T
    assert np.all(np.diff(paper.t) > 0.0)
    for array in (paper.t, paper.x, paper.costate, paper.u, paper.z0, paper.node_times):
        assert array.dtype == np.float64
        assert not array.flags.writeable


def test_paper_trajectory_meets_the_boundary_conditions(paper: Solution) -> None:
    np.testing.assert_array_equal(paper.x[:, 0], paper.problem.x0)
    np.testing.assert_array_equal(paper.costate[:, 0], paper.costate0)
    # x(T) = xf to the boundary residual's bound (the last grid point is t = T).
    np.testing.assert_allclose(paper.x[:, -1], paper.problem.xf, rtol=0, atol=DIAGNOSTIC_BOUND)


def test_control_is_minus_lambda4_over_2r(paper: Solution) -> None:
    # The stationarity condition, paper eq. (10), generalised: u = -lambda4 / (2 R).
    # Same formula on the same numbers: equal up to one rounding (relative 1e-15).
    np.testing.assert_allclose(paper.u, -paper.costate[3] / (2.0 * paper.problem.R), rtol=1e-15)
    weighted = solve(Problem(R=2.0, Q=0.5, T=4.0))
    assert weighted.converged
    np.testing.assert_allclose(weighted.u, -weighted.costate[3] / 4.0, rtol=1e-15)


# -- dense output -------------------------------------------------------------------------

# sol(t) integrates from the nearest shooting node; the grid values come from the solve's
# own final integration from the same nodes. Both run CVODES at the solve's tolerance, so
# they differ by integration error only (measured 4e-11 on values up to 23); 1e-9 absolute.
DENSE_ATOL = 1e-9


def test_dense_output_matches_the_grid(paper: Solution) -> None:
    values = paper(paper.t)
    assert values.shape == (8, paper.t.size)
    np.testing.assert_allclose(values[:4], paper.x, rtol=0, atol=DENSE_ATOL)
    np.testing.assert_allclose(values[4:], paper.costate, rtol=0, atol=DENSE_ATOL)


def test_dense_output_shapes(paper: Solution) -> None:
    at_zero = paper(0.0)
    assert at_zero.shape == (8,)
    np.testing.assert_allclose(at_zero, paper.z0, rtol=0, atol=DENSE_ATOL)
    assert paper(np.float64(1.0)).shape == (8,)
    assert paper(3).shape == (8,)
    assert paper([]).shape == (8, 0)
    grid = np.array([[0.5, 1.0, 1.5], [2.0, 2.5, 6.0]])
    block = paper(grid)
    assert block.shape == (8, 2, 3)
    np.testing.assert_allclose(block[:, 1, 2], paper(6.0), rtol=0, atol=DENSE_ATOL)


def test_dense_output_is_independent_of_order(paper: Solution) -> None:
    # Unsorted times, repeated times: each column is z at that time. Each request integrates
    # from the same node to the same time, so the results agree to integration error.
    times = [4.2, 0.3, 5.9, 0.3, 2.0]
    together = paper(times)
    for k, t in enumerate(times):
        np.testing.assert_allclose(together[:, k], paper(t), rtol=0, atol=DENSE_ATOL)


@pytest.mark.parametrize("t_a", np.arange(0.0, 6.0, 0.5).tolist())
def test_dense_output_agrees_with_reintegration(paper: Solution, t_a: float) -> None:
    # Integrate the Hamiltonian system (paper eq. (11)) from sol(t_a) over 0.5 s with an
    # independent integrator. The system is unstable (errors grow like exp(~2 t)), hence the
    # short interval: over 0.5 s the dense output's own error (~1e-11) and DOP853's at
    # rtol = atol = 1e-12 are amplified by < 10, so both end below 1e-10 (measured: at most
    # 2e-11); 1e-9 absolute, the dense-output tolerance, on values up to 6.5.
    t_b = t_a + 0.5
    core = paper.problem.to_core()
    result = solve_ivp(
        lambda _t, z: _core.hamiltonian_rhs(core, z),
        (t_a, t_b),
        paper(t_a),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
    )
    assert result.success
    np.testing.assert_allclose(result.y[:, -1], paper(t_b), rtol=0, atol=DENSE_ATOL)


@pytest.mark.parametrize(
    "t", [-1e-12, -1.0, 6.0 + 1e-9, 7.0, math.nan, math.inf, [0.0, 7.0], "1.0", [1j]]
)
def test_dense_output_rejects_times_outside_the_horizon(paper: Solution, t: object) -> None:
    with pytest.raises(ValueError, match=r"^t must be real, finite and in \[0, T\]"):
        paper(t)  # type: ignore[arg-type]


# -- value function -----------------------------------------------------------------------


def _cost_at(x0: np.ndarray) -> float:
    solution = solve(Problem(x0=x0))
    assert solution.converged
    return solution.cost


def test_cost_gradient_in_x0_1_is_lambda1(paper: Solution) -> None:
    # dJ*/dx0 = lambda(0) (the value function's gradient is the initial costate). Central
    # difference with h = 1e-3: truncation h^2/6 |d3J/dx1^3|; the third derivative is ~0.5
    # (the h = 1e-2 difference is off by 8.5e-6), so truncation is ~9e-8. Each cost is
    # accurate to ~1e-11 (spread over segment counts), adding 1e-11/h = 1e-8. 1e-6 is ten
    # times their sum.
    h = 1e-3
    step = np.array([h, 0.0, 0.0, 0.0])
    slope = (_cost_at(PAPER_Z0[:4] + step) - _cost_at(PAPER_Z0[:4] - step)) / (2.0 * h)
    assert slope == pytest.approx(paper.costate0[0], rel=0, abs=1e-6)


@pytest.mark.parametrize("index", range(4))
def test_cost_gradient_in_x0_is_the_initial_costate(paper: Solution, index: int) -> None:
    # All four components, by Richardson extrapolation of central differences at h and h/2,
    # whose truncation error is O(h^4): with h = 1e-2 it is measured at 2e-7 for x3 (whose
    # derivatives are largest: the error drops 16x from h = 2e-2, confirming the order) and
    # ~1e-9 for the others; solve error contributes ~1e-11/h = 1e-9. Tolerance 1e-6.
    def central(h: float) -> float:
        step = np.zeros(4)
        step[index] = h
        return (_cost_at(PAPER_Z0[:4] + step) - _cost_at(PAPER_Z0[:4] - step)) / (2.0 * h)

    h = 1e-2
    slope = (4.0 * central(h / 2.0) - central(h)) / 3.0
    assert slope == pytest.approx(paper.costate0[index], rel=0, abs=1e-6)


# -- solve: options -----------------------------------------------------------------------


def test_solve_none_is_the_papers_problem(paper: Solution) -> None:
    again = solve(None)
    assert again.problem == Problem()
    # The same deterministic computation: identical numbers.
    np.testing.assert_array_equal(again.z0, paper.z0)


def test_solve_honours_segments_and_output_points() -> None:
    solution = solve(segments=6, output_points=101)
    assert solution.converged
    assert solution.segments == 6
    assert solution.t.size == 101
    np.testing.assert_allclose(solution.z0, PAPER_Z0, rtol=0, atol=Z0_ATOL)


def test_solve_reports_non_convergence_without_raising() -> None:
    solution = solve(max_iter=1, continuation=False, segments=4)
    assert solution.converged is False
    assert solution.status is not Status.converged
    assert isinstance(solution.status, Status)
    assert solution.message
    assert json.dumps(solution.to_dict(), allow_nan=False)


@pytest.mark.parametrize("method", ["foo", "", "Shooting", "collocation ", None, 1])
def test_solve_rejects_unknown_method(method: object) -> None:
    with pytest.raises(
        ValueError, match=r"^method must be one of 'shooting', 'collocation', 'hybrid', got "
    ):
        solve(method=method)  # type: ignore[arg-type]


@pytest.mark.parametrize("tol", [0.0, -1e-10, 1e-1, 1.0, math.nan, math.inf, "1e-10", True])
def test_solve_rejects_bad_tolerance(tol: object) -> None:
    with pytest.raises(ValueError, match=r"^tol must be a finite number in \(0, 0\.01\], got "):
        solve(tol=tol)  # type: ignore[arg-type]


def test_solve_accepts_the_loosest_tolerance() -> None:
    assert solve(tol=1e-2).tol == 1e-2


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("max_iter", 0),
        ("max_iter", -1),
        ("max_iter", 2.0),
        ("max_iter", "3"),
        ("max_iter", True),
        ("max_iter", 100_001),
        ("max_iter", 2**31),
        ("max_time", 0),
        ("max_time", -1.0),
        ("max_time", math.inf),
        ("max_time", math.nan),
        ("max_time", "1"),
        ("max_time", True),
        ("cancel", True),
        ("cancel", "token"),
        ("segments", 0),
        ("segments", -2),
        ("segments", 4.0),
        ("output_points", 1),
        ("output_points", 0),
        ("continuation", "yes"),
        ("continuation", 1),
        ("continuation", None),
    ],
)
def test_solve_rejects_bad_options(option: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"^{option} must be "):
        solve(**{option: value})  # type: ignore[arg-type]


def test_solve_rejects_a_non_problem() -> None:
    with pytest.raises(TypeError, match="Problem"):
        solve({"T": 6.0})  # type: ignore[arg-type]


# -- export -------------------------------------------------------------------------------


def test_to_dict_is_the_json_document(paper: Solution) -> None:
    document = paper.to_dict()
    assert SUMMARY_KEYS <= set(document)
    assert json.loads(json.dumps(document, allow_nan=False)) == document
    assert document["method"] == "shooting"
    assert document["converged"] is True
    assert document["status"] == "converged"
    assert document["problem"] == Problem().as_dict()
    assert document["z0"] == paper.z0.tolist()
    assert document["costate0"] == paper.z0[4:].tolist()
    assert document["cost"] == paper.cost
    assert document["tol"] == 1e-10
    assert document["stats"] == paper.stats


def test_repr_is_a_short_summary(paper: Solution) -> None:
    text = repr(paper)
    assert text.startswith("Solution(method='shooting', status='converged', cost=8.3649500")
    assert len(text) < 200


def test_write_output_round_trips_exactly(paper: Solution, tmp_path: Path) -> None:
    # Full precision: the files read back to the very same doubles.
    json_path = tmp_path / "solution.json"
    write_output(paper, json_path)
    document = json.loads(json_path.read_text(encoding="utf-8"))
    assert SUMMARY_KEYS | {"t", "x", "costate", "u"} <= set(document)
    np.testing.assert_array_equal(document["t"], paper.t)
    np.testing.assert_array_equal(document["x"], paper.x)
    np.testing.assert_array_equal(document["costate"], paper.costate)
    np.testing.assert_array_equal(document["u"], paper.u)

    csv_path = tmp_path / "solution.csv"
    write_output(paper, str(csv_path))
    lines = csv_path.read_text(encoding="utf-8").splitlines()
    assert lines[0] == CSV_HEADER == "t,x1,x2,x3,x4,lambda1,lambda2,lambda3,lambda4,u"
    table = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    assert table.shape == (paper.t.size, 10)
    np.testing.assert_array_equal(table[:, 0], paper.t)
    np.testing.assert_array_equal(table[:, 1:5].T, paper.x)
    np.testing.assert_array_equal(table[:, 5:9].T, paper.costate)
    np.testing.assert_array_equal(table[:, 9], paper.u)

    npz_path = tmp_path / "solution.npz"
    write_output(paper, npz_path)
    with np.load(npz_path) as archive:
        np.testing.assert_array_equal(archive["t"], paper.t)
        np.testing.assert_array_equal(archive["x"], paper.x)
        np.testing.assert_array_equal(archive["costate"], paper.costate)
        np.testing.assert_array_equal(archive["u"], paper.u)
        np.testing.assert_array_equal(archive["z0"], paper.z0)
        assert float(archive["cost"]) == paper.cost
        assert bool(archive["converged"]) is True
        assert str(archive["status"]) == "converged"
        assert float(archive["T"]) == 6.0


def test_write_output_rejects_unknown_suffix(paper: Solution, tmp_path: Path) -> None:
    target = tmp_path / "solution.txt"
    with pytest.raises(ValueError, match=r"^output must be a file name ending in .json, .csv"):
        write_output(paper, target)
    assert not target.exists()


def test_failed_solution_serialises(tmp_path: Path) -> None:
    failed = solve(max_iter=1, continuation=False, segments=4)
    for name in ("failed.json", "failed.csv", "failed.npz"):
        write_output(failed, tmp_path / name)
    document = json.loads((tmp_path / "failed.json").read_text(encoding="utf-8"))
    assert document["converged"] is False
    assert document["status"] == str(failed.status)
