"""The paper's general cost, eq. (3): free final components with terminal weights S, and a
free final time priced by time_weight (Problem's final conditions).

Cross-checks: the paper's case unchanged (bit for bit by shooting, to rounding by
collocation), the transversality conditions, the penalty's approach to the fixed end at the
rate theory gives, the value function's gradient, the free-T optimum against fixed-T solves at
its neighbours, shooting against collocation, and the flags refused where they do not apply.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ballbeam_cpp import Problem, Solution, _core, compare, controllers, solve
from ballbeam_cpp.cli import main

DATA = Path(__file__).parent / "data"

#: Free x3, x4 with weights 1 on the paper's problem (the issue's example).
FREE_ANGLE = Problem(free_final=(3, 4), S=(0.0, 0.0, 1.0, 1.0))


@pytest.fixture(scope="module")
def free_angle() -> Solution:
    solution = solve(FREE_ANGLE)
    assert solution.converged, solution.message
    return solution


@pytest.fixture(scope="module")
def free_time() -> Solution:
    solution = solve(Problem(free_T=True, time_weight=1.0))
    assert solution.converged, solution.message
    return solution


# -- the paper's case is unchanged ----------------------------------------------------------


#: How far the answers may move from the reference by rounding, relative to max(|v|, 1): since
#: the collocation's Jacobian and Hessian became dense blocks and Ipopt starts from the LQ
#: guess's multipliers, MUMPS orders and factors its KKT matrix differently and Ipopt's first
#: iterate differs (measured: 1.9e-15 in the collocation's z(0), 3.4e-15 in the hybrid's x4);
#: since shooting's Newton matrix is factorised by the block LU (abd_lu.hpp) instead of
#: SparseLU, its corrections round differently (measured: 8.9e-16 in z(0), 7.4e-15 in x4). All
#: far below the solve's tol of 1e-10.
ROUNDING = 1e-13
#: The hybrid's polish is shooting's Newton from the collocation, which stops wherever its
#: correction first falls below tol: since each CVODES restart's first step is set, its
#: Jacobians differ in their last digits and it stops at another iterate (measured: 1.3e-12 in
#: z(0)). Still a tenth of tol.
POLISHED = 1e-11


@pytest.mark.parametrize("method", ["shooting", "collocation", "hybrid"])
def test_the_papers_case_is_unchanged(method: str) -> None:
    # Written by the build of 83f0c35, before the final conditions existed (float.hex): z(0),
    # J and, as "x_last", the last state component x4 on the whole output grid, unchanged to
    # ROUNDING (the hybrid's to POLISHED).
    reference = json.loads((DATA / "paper_bits_83f0c35.json").read_text())[method]
    solution = solve(Problem(), method=method)
    pairs = {
        "z0": (solution.z0, reference["z0"]),
        "cost": ([solution.cost], [reference["cost"]]),
        "x_last": (solution.x[-1], reference["x_last"]),
    }
    for name, (values, bits) in pairs.items():
        expected = np.array([float.fromhex(v) for v in bits])
        scale = np.maximum(np.abs(expected), 1.0)
        bound = POLISHED if method == "hybrid" else ROUNDING
        assert np.max(np.abs(np.asarray(values) - expected) / scale) <= bound, name


# -- free final components ----------------------------------------------------------------


def test_free_components_meet_the_transversality_condition(free_angle: Solution) -> None:
    x_T, costate_T = free_angle.x_T, free_angle.costate_T
    # lambda_i(T) = 2 S_i (x_i(T) - xf_i) for the free x3, x4; x1, x2 fixed at 0. The bound
    # is the boundary residual the final pass certifies at the default tol (paper: 4e-12).
    assert np.abs(x_T[:2]).max() < 1e-8
    np.testing.assert_allclose(costate_T[2:], 2.0 * x_T[2:], rtol=0, atol=1e-8)
    assert np.abs(x_T[2:]).min() > 1e-3  # free indeed: the angle is not brought to 0
    assert free_angle.boundary_residual < 1e-8
    np.testing.assert_array_equal(x_T, free_angle.x[:, -1])
    np.testing.assert_array_equal(costate_T, free_angle.costate[:, -1])


def test_the_cost_includes_the_terminal_penalty(free_angle: Solution) -> None:
    # J = int L dt + sum S_i x_i(T)^2: the integral by Simpson's rule on 4001 points of the
    # dense output (error ~ h^4 |L''''| ~ 1e-12 here), the penalty from x(T).
    t = np.linspace(0.0, 6.0, 4001)
    running = _core.running_cost(FREE_ANGLE, free_angle(t).T)
    h = t[1] - t[0]
    integral = (
        h / 3.0 * (running[0] + running[-1] + 4 * running[1:-1:2].sum() + 2 * running[2:-1:2].sum())
    )
    penalty = float(np.sum(FREE_ANGLE.S * free_angle.x_T**2))
    assert penalty > 1e-5
    assert free_angle.cost == pytest.approx(integral + penalty, rel=0, abs=1e-9)


def test_a_growing_penalty_approaches_the_fixed_end_at_rate_one_over_S() -> None:
    # With lambda(T) = 2 S (x(T) - xf) and lambda(T) tending to the fixed-end problem's
    # (finite) final costate as S grows, x(T) - xf = lambda(T) / (2 S) falls like 1/S, and
    # so does J*_fixed - J*_S. Each tenfold S must shrink both about tenfold (7 to 13 allows
    # for the O(1/S^2) remainder at S = 1e2).
    fixed = solve(Problem())
    errors, gaps = [], []
    for weight in (1e2, 1e3, 1e4, 1e5):
        solution = solve(Problem(free_final=(1, 2, 3, 4), S=weight))
        assert solution.converged, solution.message
        errors.append(np.abs(solution.x_T).max())
        gaps.append(fixed.cost - solution.cost)
        # the limit's costate: 2 S x(T) tends to lambda_fixed(T)
        limit = fixed.costate_T
        assert (
            np.abs(2 * weight * solution.x_T - limit).max() < 200.0 / weight * np.abs(limit).max()
        )
    for ratios in (np.divide(errors[:-1], errors[1:]), np.divide(gaps[:-1], gaps[1:])):
        assert np.all((ratios > 7.0) & (ratios < 13.0)), ratios
    assert min(gaps) > 0  # a penalty is a relaxation: cheaper than the fixed end


def test_the_value_functions_gradient_is_still_the_initial_costate(free_angle: Solution) -> None:
    # dJ*/dx0 = lambda(0) holds with the terminal cost in J. Central difference with h = 1e-3
    # in x0_1: truncation h^2/6 |J'''| ~ 1e-7 (as for the paper's case in test_api), solve
    # error 1e-11/h; tolerance 1e-6.
    h = 1e-3

    def cost(x1: float) -> float:
        solution = solve(FREE_ANGLE.replace(x0=(x1, 0.0, 0.0, 0.0)))
        assert solution.converged
        return solution.cost

    slope = (cost(2.0 + h) - cost(2.0 - h)) / (2 * h)
    assert slope == pytest.approx(free_angle.costate0[0], rel=0, abs=1e-6)


def test_shooting_and_collocation_agree_on_free_components(free_angle: Solution) -> None:
    # Collocation's error on the automatic 480-interval mesh is ~2e-9 relative in J and ~1e-6
    # in the costate (h^4, collocation.hpp); the bounds are ten times those.
    colloc = solve(FREE_ANGLE, method="collocation")
    assert colloc.converged, colloc.message
    assert colloc.cost == pytest.approx(free_angle.cost, rel=2e-8)
    np.testing.assert_allclose(colloc.x_T, free_angle.x_T, rtol=0, atol=1e-6)
    np.testing.assert_allclose(colloc.z0, free_angle.z0, rtol=0, atol=1e-4)
    hybrid = solve(FREE_ANGLE, method="hybrid")
    assert hybrid.converged, hybrid.message
    np.testing.assert_allclose(hybrid.z0, free_angle.z0, rtol=0, atol=1e-9)


# -- free final time ----------------------------------------------------------------------


def test_the_free_time_optimum_makes_H_minus_the_weight(free_time: Solution) -> None:
    # H is constant along an optimum and H(T) = -w is the free-T condition; the bound is the
    # final pass's certificate (its boundary residual includes |H(T) + w|).
    np.testing.assert_allclose(free_time.hamiltonian, -1.0, rtol=0, atol=1e-8)
    assert free_time.boundary_residual < 1e-8
    assert free_time.T_opt == free_time.t[-1] == free_time.node_times[-1]
    assert free_time.problem.T == 6.0  # the problem keeps its guess
    assert free_time.result.problem.T == free_time.T_opt


def test_the_free_time_optimum_is_below_its_fixed_time_neighbours(free_time: Solution) -> None:
    # J + w T at T_opt against fixed-T solves at T_opt +- dT: J*(T) + w T has a minimum at
    # T_opt, and at T_opt itself the fixed-T optimum is the free-T one (to the solve's 1e-10).
    T_opt, w = free_time.T_opt, 1.0
    fixed = Problem(T=T_opt)

    def objective(T: float) -> float:
        solution = solve(fixed.replace(T=T))
        assert solution.converged
        return solution.cost + w * T

    assert objective(T_opt) == pytest.approx(free_time.cost, rel=1e-10)
    for dT in (0.05, 0.2):
        assert objective(T_opt - dT) > free_time.cost
        assert objective(T_opt + dT) > free_time.cost
    # The minimum's curvature: J(T +- dT) - J(T) ~ J'' dT^2 / 2 > 0, symmetric to O(dT^3).
    rise = [objective(T_opt + s * 0.05) - free_time.cost for s in (-1, 1)]
    assert rise[0] == pytest.approx(rise[1], rel=0.2)


@pytest.mark.parametrize("guess", [2.0, 20.0])
def test_the_free_time_optimum_does_not_depend_on_the_guess(
    free_time: Solution, guess: float
) -> None:
    # Newton's tolerance 1e-10 on the scaled unknowns, T among them.
    solution = solve(Problem(T=guess, free_T=True, time_weight=1.0))
    assert solution.converged, solution.message
    assert solution.T_opt == pytest.approx(free_time.T_opt, rel=1e-9)
    assert solution.cost == pytest.approx(free_time.cost, rel=1e-10)


def test_a_higher_price_of_time_shortens_the_manoeuvre() -> None:
    times = [solve(Problem(free_T=True, time_weight=w)).T_opt for w in (0.01, 0.1, 1.0, 10.0)]
    assert all(np.diff(times) < 0), times


def test_a_free_time_solution_pickles_and_exports(free_time: Solution) -> None:
    copy = pickle.loads(pickle.dumps(free_time))
    assert copy.T_opt == free_time.T_opt
    np.testing.assert_array_equal(copy.x_T, free_time.x_T)
    document = free_time.to_dict()
    assert document["T_opt"] == free_time.T_opt
    assert document["x_T"] == free_time.x_T.tolist()
    assert document["costate_T"] == free_time.costate_T.tolist()
    assert document["problem"]["free_T"] is True and document["problem"]["time_weight"] == 1.0
    # The dense output covers [0, T_opt].
    np.testing.assert_allclose(free_time(free_time.T_opt)[:4], free_time.x_T, atol=1e-9)


def test_a_fixed_time_solution_reports_its_T_and_end() -> None:
    solution = solve(Problem(T=5.0))
    assert solution.T_opt == 5.0
    np.testing.assert_array_equal(solution.x_T, solution.x[:, -1])


# -- where the new fields do not apply ------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"free_final": (0,)}, r"^free_final must list distinct components among 1, 2, 3, 4"),
        ({"free_final": (2, 2)}, r"^free_final must list distinct components"),
        ({"free_final": (True,)}, r"^free_final must list distinct components"),
        ({"free_final": "34"}, r"^free_final must list"),
        ({"S": (1.0, 0.0, 0.0, 0.0)}, r"where component 1 is fixed \(not in free_final\)"),
        ({"S": 1.0}, r"no component is free \(set free_final\)"),
        ({"free_final": (1,), "S": -1.0}, r"^S must be a finite number >= 0"),
        ({"free_final": (1,), "S": (0, 0, 0)}, r"^S must .*, got 3 entries"),
        ({"free_T": True}, r"^time_weight must be a finite number > 0 when T is free, got None"),
        ({"free_T": True, "time_weight": 0.0}, r"^time_weight must be a finite number > 0"),
        ({"time_weight": 1.0}, r"^time_weight applies only when T is free \(free_T\)"),
        ({"free_T": "yes", "time_weight": 1.0}, r"^free_T must be True or False, got 'yes'"),
    ],
)
def test_invalid_final_conditions_are_refused(fields: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Problem(**fields)


def test_final_conditions_are_part_of_the_problems_value() -> None:
    assert FREE_ANGLE != Problem() and hash(FREE_ANGLE) != hash(Problem())
    assert Problem(**FREE_ANGLE.as_dict()) == FREE_ANGLE
    assert FREE_ANGLE.replace(S=2.0).S.tolist() == [0.0, 0.0, 2.0, 2.0]
    assert "free_final" not in Problem().as_dict()  # the paper's problem reads as before
    assert repr(Problem(free_T=True, time_weight=0.5)).endswith("free_T=True, time_weight=0.5)")


def test_controllers_are_rated_on_a_fixed_final_time_only() -> None:
    with pytest.raises(ValueError, match="controllers are rated on a fixed final time"):
        compare(Problem(free_T=True, time_weight=1.0), [controllers.linear([1, 2, 3, 4])])


def test_a_controllers_cost_includes_the_terminal_penalty() -> None:
    # The same closed-loop run on the fixed and on the free-end problem: the costs differ by
    # exactly phi(x(T)) of the run's final state.
    free = Problem(free_final=(1, 2, 3, 4), S=5.0)
    law = controllers.lqr(Problem())
    fixed_run = compare(Problem(), {"lqr": law})["lqr"]
    free_run = compare(free, {"lqr": law})["lqr"]
    phi = 5.0 * float(np.sum(fixed_run.x[:, -1] ** 2))
    assert phi > 1e-4
    assert free_run.cost == pytest.approx(fixed_run.cost + phi, rel=1e-12)
    assert free_run.ratio >= 1.0


# -- the command line -----------------------------------------------------------------------


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_the_cli_solves_with_free_ends_and_free_time(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = cli(capsys, "solve", "--free-final", "3,4", "--S", "0,0,1,1", "--json")
    assert code == 0
    assert json.loads(out)["problem"]["free_final"] == [3, 4]
    code, out, _ = cli(capsys, "solve", "--free-T", "--time-weight", "1", "--json")
    document = json.loads(out)
    assert code == 0 and document["converged"]
    assert document["T_opt"] == pytest.approx(3.8165568, rel=1e-6)
    assert len(document["x_T"]) == 4 and len(document["costate_T"]) == 4


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["solve", "--S", "1"], "no component is free"),
        (["solve", "--time-weight", "1"], "time_weight applies only when T is free"),
        (["solve", "--free-T"], "time_weight must be a finite number > 0 when T is free"),
        (["solve", "--free-final", "5"], "free_final must list distinct components"),
        (["solve", "--free-final", "x"], "argument --free-final: free_final must list"),
        (["solve", "--free-final", "1", "--S", "1,2"], "S must"),
        (
            ["compare", "--free-T", "--time-weight", "1", "--controller", "lqr"],
            "controllers are rated on a fixed final time",
        ),
    ],
)
def test_the_cli_refuses_final_conditions_that_do_not_apply(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    code, _, err = cli(capsys, *argv)
    assert code == 2 and message in err


@pytest.mark.parametrize(
    "problem",
    [
        Problem(free_T=True, time_weight=1.0),
        Problem(free_T=True, time_weight=0.1, free_final=(1, 2, 3, 4), S=10.0),
    ],
    ids=["free-T", "free-T-and-ends"],
)
def test_shooting_collocation_and_hybrid_agree_on_a_free_final_time(problem: Problem) -> None:
    # Shooting at tol 1e-10; collocation's h^4 error on its automatic mesh is ~2e-9 relative
    # in J (collocation.hpp) and measured 5e-11 in T_opt, 1e-7 in lambda(0); the hybrid
    # polishes by shooting, so it matches shooting to its tolerance.
    shooting = solve(problem, method="shooting")
    colloc = solve(problem, method="collocation")
    hybrid = solve(problem, method="hybrid")
    for solution in (shooting, colloc, hybrid):
        assert solution.converged, solution.message
    assert colloc.T_opt == pytest.approx(shooting.T_opt, rel=1e-8)
    assert colloc.cost == pytest.approx(shooting.cost, rel=2e-8)
    np.testing.assert_allclose(colloc.z0, shooting.z0, rtol=0, atol=1e-5)
    assert hybrid.T_opt == pytest.approx(shooting.T_opt, rel=1e-9)
    np.testing.assert_allclose(hybrid.z0, shooting.z0, rtol=0, atol=1e-8)
    assert colloc.result.problem.T == colloc.T_opt == colloc.t[-1]
