"""Tests of the collocation and hybrid methods through the public API and the CLI.

Collocation (Hermite-Simpson + Ipopt) is checked against shooting, whose answers agree with
the paper to ~1e-11 (see paper.py): the collocation error is the discretisation error of the
mesh, O(h^4) in the cost, the states and the costate estimates (collocation.hpp), so each
tolerance below is about ten times the error measured on the automatic mesh (N = 80 T). The
factor ten covers differences in rounding and in Ipopt's path (tol = 1e-10, far below these
errors) between platforms and linear-solver builds, while still failing on a lost order.
"""

from __future__ import annotations

import json
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from paper import COST_RTOL, PAPER_COST, PAPER_Z0, SUMMARY_KEYS, Z0_ATOL

from ballbeam_cpp import Problem, Solution, Status, _core, solve
from ballbeam_cpp.cli import main
from ballbeam_cpp.problem import FIELD_RULES

COLLOCATION_KEYS = SUMMARY_KEYS | {
    "intervals",
    "max_defect",
    "ipopt_iterations",
    "ipopt_status",
    "limits",
}

# Ipopt relaxes every bound by bound_relax_factor = 1e-8 (relative, at least absolute 1e-8
# for bounds of order one) before solving, so a converged point may exceed a bound by that
# much; 1e-7 is ten times it. Measured: the bound is met exactly at the active points.
BOUND_SLACK = 1e-7
# Ipopt's tol = 1e-10 bounds the constraint violation at the solution, x(T) - xf included;
# measured max_defect ~ 1e-15. 1e-8 leaves room for a looser but converged end.
TERMINAL_ATOL = 1e-8


@pytest.fixture(scope="module")
def shooting() -> Solution:
    return solve(Problem(), tol=1e-12)


@pytest.fixture(scope="module")
def collocation() -> Solution:
    return solve(Problem(), method="collocation")


# -- Problem limits -----------------------------------------------------------------------


def test_limits_default_to_none() -> None:
    problem = Problem()
    assert (problem.umax, problem.theta_max, problem.r_max) == (None, None, None)
    assert problem.limits == {}


def test_limits_are_fields_of_the_value() -> None:
    problem = Problem(umax=1.5, theta_max=np.float64(0.1), r_max=3)
    assert (problem.umax, problem.theta_max, problem.r_max) == (1.5, 0.1, 3.0)
    assert all(type(v) is float for v in problem.limits.values())
    assert problem.limits == {"umax": 1.5, "theta_max": 0.1, "r_max": 3.0}
    assert problem != Problem()
    assert problem != Problem(umax=1.5, theta_max=0.1)
    assert problem == Problem(umax=1.5, theta_max=0.1, r_max=3.0)
    assert hash(problem) == hash(Problem(umax=1.5, theta_max=0.1, r_max=3.0))
    assert problem.replace(umax=None) == Problem(theta_max=0.1, r_max=3.0)
    assert pickle.loads(pickle.dumps(problem)) == problem
    assert eval(repr(problem), {"Problem": Problem}) == problem
    assert repr(problem).endswith(", R=1.0, umax=1.5, theta_max=0.1, r_max=3.0)")
    document = problem.as_dict()
    assert (document["umax"], document["theta_max"], document["r_max"]) == (1.5, 0.1, 3.0)
    assert Problem(**document) == problem  # type: ignore[arg-type]
    assert "umax" not in Problem().as_dict()  # unset limits are not written


@pytest.mark.parametrize("name", ["umax", "theta_max", "r_max"])
@pytest.mark.parametrize(
    "value", [0.0, -1.0, math.nan, math.inf, -math.inf, "1.0", True, [1.0], (1.0, 2.0), 1j]
)
def test_problem_rejects_invalid_limit(name: str, value: object) -> None:
    with pytest.raises(ValueError) as info:
        Problem(**{name: value})  # type: ignore[arg-type]
    assert str(info.value).startswith(f"{name} {FIELD_RULES[name]}, got ")


def test_limit_error_message_reads_well() -> None:
    with pytest.raises(ValueError) as info:
        Problem(theta_max=-0.1)
    assert str(info.value) == "theta_max must be None (no limit) or a finite number > 0, got -0.1"


# -- refusing what a method does not model ------------------------------------------------


@pytest.mark.parametrize("method", ["shooting", "hybrid"])
@pytest.mark.parametrize("limit", [{"theta_max": 0.1}, {"r_max": 3.0}])
def test_shooting_refuses_state_limits(method: str, limit: dict[str, float]) -> None:
    with pytest.raises(ValueError) as info:
        solve(Problem(**limit), method=method)
    assert str(info.value) == (
        f"method '{method}' does not model state limits theta_max/r_max; use method='collocation'"
    )


@pytest.mark.parametrize("method", ["shooting", "hybrid"])
def test_shooting_refuses_a_control_limit(method: str) -> None:
    with pytest.raises(ValueError, match=rf"^method '{method}' does not saturate the control"):
        solve(Problem(umax=1.5), method=method)


@pytest.mark.parametrize("intervals", [0, -1, 200_001, 2.0, "10", True])
def test_solve_rejects_bad_intervals(intervals: object) -> None:
    with pytest.raises(ValueError, match=r"^intervals must be None \(automatic\) or an integer"):
        solve(method="collocation", intervals=intervals)  # type: ignore[arg-type]


# -- the paper's problem ------------------------------------------------------------------


def test_paper_by_collocation(collocation: Solution, shooting: Solution) -> None:
    assert collocation.converged is True
    assert collocation.status is Status.converged
    assert collocation.method == "collocation"
    assert collocation.ipopt_status == "Solve_Succeeded"
    assert collocation.ipopt_iterations is not None and collocation.ipopt_iterations >= 1
    assert collocation.intervals == _core.automatic_intervals(Problem().to_core()) == 480
    # The h^4 error of J on 480 intervals: measured 2.0e-9 relative (collocation.hpp).
    assert collocation.cost == pytest.approx(shooting.cost, rel=1e-8, abs=0)
    # The costate estimate at t = 0: measured 1.1e-8 relative (lambda3); the paper's digits.
    np.testing.assert_allclose(collocation.costate0, PAPER_Z0[4:], rtol=1e-4, atol=0)
    # x(0) = x0 is an equality constraint of the NLP (not a fixed variable): met to Ipopt's tol.
    np.testing.assert_allclose(collocation.z0[:4], Problem().x0, rtol=0, atol=TERMINAL_ATOL)
    assert collocation.max_defect is not None and collocation.max_defect < TERMINAL_ATOL
    assert collocation.boundary_residual is None  # shooting's; collocation has max_defect


def test_collocation_solution_shapes(collocation: Solution) -> None:
    n = 481
    assert collocation.t.shape == (n,)
    assert collocation.x.shape == collocation.costate.shape == (4, n)
    assert collocation.u.shape == collocation.hamiltonian.shape == (n,)
    assert collocation.intervals == 480 and collocation.segments is None
    assert collocation.node_times is None and collocation.continuation_steps is None
    assert collocation.t[0] == 0.0 and collocation.t[-1] == 6.0
    assert np.all(np.diff(collocation.t) > 0.0)
    for array in (collocation.t, collocation.x, collocation.costate, collocation.u):
        assert array.dtype == np.float64
        assert not array.flags.writeable
    assert collocation.limits == {}
    assert set(collocation.stats) == {"mesh_iterations", "error_estimate"}


def test_collocation_hamiltonian_is_nearly_constant(collocation: Solution) -> None:
    # H is constant along the exact trajectory of this autonomous problem; on the mesh it
    # varies by the discretisation error: measured 4.0e-7 (on |H| ~ 5e-3).
    assert collocation.hamiltonian_spread < 4e-6


def test_collocation_dense_output(collocation: Solution, shooting: Solution) -> None:
    # At the mesh points the cubic Hermite interpolant is the mesh state, exactly.
    values = collocation(collocation.t)
    np.testing.assert_array_equal(values[:4], collocation.x)
    np.testing.assert_allclose(values[4:], collocation.costate, rtol=0, atol=1e-14)
    # Between them: the state is fourth order (measured 5.7e-7 off the shooting solution on
    # 1001 points), the linearly interpolated costate second order only (measured 1.8e-3 on
    # values up to 23, i.e. h^2/8 |lambda''| with h = 0.0125).
    times = np.linspace(0.0, 6.0, 1001)
    dense, exact = collocation(times), shooting(times)
    np.testing.assert_allclose(dense[:4], exact[:4], rtol=0, atol=6e-6)
    np.testing.assert_allclose(dense[4:], exact[4:], rtol=0, atol=2e-2)
    assert collocation(3.0).shape == (8,)
    assert collocation([]).shape == (8, 0)
    with pytest.raises(ValueError, match=r"^t must be real, finite and in \[0, T\]"):
        collocation(6.5)


def test_collocation_to_dict(collocation: Solution) -> None:
    document = collocation.to_dict()
    assert COLLOCATION_KEYS <= set(document)
    assert json.loads(json.dumps(document, allow_nan=False)) == document
    assert document["method"] == "collocation"
    assert document["intervals"] == 480
    assert document["ipopt_status"] == "Solve_Succeeded"
    assert document["limits"] == {}
    assert document["options"] == {
        "max_iter": 3000,
        "intervals": None,
        "mesh_tol": None,
        "max_time": None,
    }


def test_shooting_has_no_collocation_fields(shooting: Solution) -> None:
    assert shooting.intervals is None
    assert shooting.max_defect is None
    assert shooting.ipopt_iterations is None
    assert shooting.ipopt_status is None
    document = shooting.to_dict()
    assert {key: document[key] for key in COLLOCATION_KEYS - SUMMARY_KEYS} == {
        "intervals": None,
        "max_defect": None,
        "ipopt_iterations": None,
        "ipopt_status": None,
        "limits": {},
    }


def test_collocation_honours_intervals() -> None:
    # N = 160 is coarser: the cost error grows like h^4, (480/160)^4 = 81 times the 2e-9 on
    # the automatic mesh (measured 1.6e-7); 1e-6.
    coarse = solve(method="collocation", intervals=160)
    assert coarse.converged
    assert coarse.intervals == 160 and coarse.segments is None
    assert coarse.t.size == 161
    assert coarse.cost == pytest.approx(PAPER_COST, rel=1e-6, abs=0)


# -- cross-checks against shooting --------------------------------------------------------

# (problem, cost rtol, costate0 rtol of the largest entry, mesh-state atol), each about ten
# times the error measured on the automatic mesh (relative errors: cost 1.2e-8, 4.5e-10,
# 4.9e-7, 1.0e-9; costate0 4.4e-8, 3.6e-9, 2.5e-6, 5.1e-9; states 6.4e-8, 5.8e-9, 1.8e-5,
# 5.9e-9). Q1 = 10, R = 0.1 makes the optimal trajectory fastest, hence its larger error.
CROSS_CHECKS = [
    pytest.param(Problem(T=3.0), 1e-7, 5e-7, 1e-6, id="T=3"),
    pytest.param(Problem(x0=(-1.5, 0.4, 0.1, -0.2)), 5e-9, 5e-8, 1e-7, id="x0"),
    pytest.param(Problem(Q=(10, 1, 1, 1), R=0.1), 5e-6, 3e-5, 2e-4, id="Q=10,R=0.1"),
    pytest.param(Problem(xf=(1, 0, 0, 0)), 1e-8, 5e-8, 1e-7, id="xf"),
]


@pytest.mark.parametrize(("problem", "cost_rtol", "costate_rtol", "state_atol"), CROSS_CHECKS)
def test_collocation_agrees_with_shooting(
    problem: Problem, cost_rtol: float, costate_rtol: float, state_atol: float
) -> None:
    reference = solve(problem, tol=1e-12)
    direct = solve(problem, method="collocation")
    assert reference.converged and direct.converged
    assert direct.cost == pytest.approx(reference.cost, rel=cost_rtol, abs=0)
    scale = np.max(np.abs(reference.costate0))
    np.testing.assert_allclose(
        direct.costate0, reference.costate0, rtol=0, atol=costate_rtol * scale
    )
    np.testing.assert_allclose(direct.x, reference(direct.t)[:4], rtol=0, atol=state_atol)
    np.testing.assert_allclose(direct.x[:, -1], problem.xf, rtol=0, atol=TERMINAL_ATOL)


# -- limits -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unconstrained_cost(collocation: Solution) -> float:
    return collocation.cost


def test_control_limit(unconstrained_cost: float, shooting: Solution) -> None:
    # The unconstrained optimum reaches |u| = 2.0 (measured), so umax = 1.5 is active.
    assert np.max(np.abs(shooting.u)) > 1.9
    limited = solve(Problem(umax=1.5), method="collocation")
    assert limited.converged, limited.message
    assert limited.limits == {"umax": 1.5}
    assert np.max(np.abs(limited.u)) <= 1.5 + BOUND_SLACK
    assert np.max(np.abs(limited.u)) >= 1.5 - BOUND_SLACK  # the bound is reached
    # A tighter feasible set costs more: measured 8.3698 against 8.3650, far beyond the
    # 2e-9 discretisation error of either.
    assert limited.cost > unconstrained_cost + 1e-3
    np.testing.assert_allclose(limited.x[:, 0], Problem().x0, rtol=0, atol=TERMINAL_ATOL)
    np.testing.assert_allclose(limited.x[:, -1], Problem().xf, rtol=0, atol=TERMINAL_ATOL)
    document = limited.to_dict()
    assert document["limits"] == {"umax": 1.5}
    assert document["problem"]["umax"] == 1.5


def test_angle_limit(unconstrained_cost: float, shooting: Solution) -> None:
    # The unconstrained optimum reaches |theta| = 0.140 (measured), so 0.1 is active.
    assert np.max(np.abs(shooting.x[2])) > 0.13
    limited = solve(Problem(theta_max=0.1), method="collocation")
    assert limited.converged, limited.message
    assert np.max(np.abs(limited.x[2])) <= 0.1 + BOUND_SLACK
    assert np.max(np.abs(limited.x[2])) >= 0.1 - BOUND_SLACK
    assert limited.cost > unconstrained_cost + 1e-2  # measured 8.564 against 8.365
    np.testing.assert_allclose(limited.x[:, -1], Problem().xf, rtol=0, atol=TERMINAL_ATOL)


def test_infeasible_position_limit() -> None:
    # x0 has r = 2 > r_max = 1.5: no trajectory can meet the bound. Ipopt detects it.
    result = solve(Problem(r_max=1.5), method="collocation")
    assert result.status is Status.infeasible
    assert result.converged is False
    assert result.ipopt_status == "Infeasible_Problem_Detected"
    assert "infeasib" in result.message
    assert json.dumps(result.to_dict(), allow_nan=False)


# -- hybrid -------------------------------------------------------------------------------


def test_hybrid_on_the_papers_problem() -> None:
    hybrid = solve(method="hybrid")
    assert hybrid.converged, hybrid.message
    assert hybrid.method == "hybrid"
    # Polished by shooting: the shooting accuracy, not the coarse mesh's.
    np.testing.assert_allclose(hybrid.z0, PAPER_Z0, rtol=0, atol=Z0_ATOL)
    assert hybrid.cost == pytest.approx(PAPER_COST, rel=COST_RTOL, abs=0)
    assert hybrid.intervals is not None and hybrid.intervals >= 1
    assert hybrid.ipopt_iterations is not None and hybrid.ipopt_iterations >= 1
    assert hybrid.ipopt_status == "Solve_Succeeded"
    assert hybrid.iterations >= 1  # Newton iterations of the polish
    document = hybrid.to_dict()
    assert COLLOCATION_KEYS <= set(document)
    assert document["method"] == "hybrid"
    assert json.loads(json.dumps(document, allow_nan=False)) == document


def test_core_hybrid_result() -> None:
    result = _core.solve_hybrid(
        Problem().to_core(), _core.ShootingOptions(), _core.CollocationOptions()
    )
    assert isinstance(result.solution, _core.ShootingResult)
    assert isinstance(result.collocation, _core.CollocationResult)
    assert result.solution.converged


# -- the core's collocation types ---------------------------------------------------------


def test_core_collocation_options() -> None:
    options = _core.CollocationOptions()
    assert (options.intervals, options.print_level, options.mesh_tol) == (0, 0, 0.0)
    # The limits are the problem's (they were collocation options up to issue 11).
    core = Problem(umax=2.0).to_core()
    assert (core.umax, core.theta_max, core.r_max) == (2.0, None, None)
    assert Problem().to_core().umax is None
    with pytest.raises(ValueError, match="theta_max"):
        _core.Problem(0.7143, 9.81, 6.0, [2, 0, 0, 0], [0] * 4, [1] * 4, 1.0, theta_max=-1.0)


def test_core_collocation_result_arrays() -> None:
    options = _core.CollocationOptions()
    options.intervals = 20
    result = _core.solve_collocation(Problem().to_core(), options)
    assert result.converged
    assert result.t.shape == (21,) and result.x.shape == (21, 4) and result.u.shape == (21,)
    assert result.t_mid.shape == (20,) and result.x_mid.shape == (20, 4)
    assert result.u_mid.shape == (20,)
    assert result.lambda_.shape == (21, 4)
    assert result.z0.shape == (8,)
    np.testing.assert_array_equal(result.z0[4:], result.lambda_[0])
    assert result.intervals == 20
    assert result.ipopt_status == 0  # Ipopt::Solve_Succeeded
    assert result.solve_time_s > 0.0
    # mesh_tol = 0 (the default): one solve on the given mesh, no refinement.
    assert result.mesh_iterations == 0
    assert result.interval_error.shape == (20,)
    assert [entry["intervals"] for entry in result.mesh_history] == [20]


# -- CLI ----------------------------------------------------------------------------------


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cli_collocation_with_a_control_limit(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "solve", "--method", "collocation", "--umax", "1.5", "--json")
    assert (code, err) == (0, "")  # Ipopt prints nothing at print_level 0
    document = json.loads(out)
    assert COLLOCATION_KEYS <= set(document)
    assert document["method"] == "collocation"
    assert document["limits"] == {"umax": 1.5}
    assert document["problem"]["umax"] == 1.5
    assert document["converged"] is True
    assert document["ipopt_status"] == "Solve_Succeeded"


def test_cli_collocation_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solve", "--method", "collocation", "--intervals", "160")
    assert code == 0
    assert "intervals           160" in out
    assert "Ipopt status        Solve_Succeeded" in out


def test_cli_infeasible_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solve", "--method", "collocation", "--r-max", "1.5", "--json")
    assert code == 1
    document = json.loads(out)
    assert document["status"] == "infeasible"
    assert document["converged"] is False


def test_cli_hybrid(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solve", "--method", "hybrid", "--json")
    assert code == 0
    assert json.loads(out)["method"] == "hybrid"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--theta-max", "0.1"], "method 'shooting' does not model state limits theta_max/r_max"),
        (["--r-max", "3"], "method 'shooting' does not model state limits theta_max/r_max"),
        (["--umax", "1.5"], "method 'shooting' does not saturate the control"),
        (["--umax", "0"], "umax must be None (no limit) or a finite number > 0, got 0.0"),
        (["--umax", "-1"], "umax must be None (no limit) or a finite number > 0, got -1.0"),
        (["--theta-max", "nan"], "theta_max must be None (no limit) or a finite number > 0"),
        (["--r-max", "abc"], "r_max must be None (no limit) or a finite number > 0, got 'abc'"),
        (["--method", "collocation", "--intervals", "0"], "intervals must be None (automatic)"),
        (["--method", "collocation", "--intervals", "x"], "intervals must be None (automatic)"),
    ],
)
def test_cli_bad_limits_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    code, out, err = run(capsys, "solve", *argv)
    assert (code, out) == (2, "")
    assert message in err
    assert err.startswith(("usage: ballbeam-cpp", "ballbeam-cpp solve: error: "))
    assert "Traceback" not in err


def test_cli_verbose_collocation_shows_ipopt() -> None:
    # Ipopt writes through C stdio, so only a child process sees it.
    done = subprocess.run(
        [sys.executable, "-m", "ballbeam_cpp", "solve", "--method", "collocation", "--verbose"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0
    # The log goes to stderr, so that stdout stays the result (and with --json, a document).
    assert "EXIT: Optimal Solution Found." in done.stderr
    assert "EXIT" not in done.stdout


def test_cli_verbose_json_keeps_stdout_a_json_document() -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "ballbeam_cpp",
            "solve",
            "--method",
            "collocation",
            "--verbose",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0
    assert json.loads(done.stdout)["converged"] is True
    assert "Ipopt" in done.stderr


# -- mesh refinement, unreachable limits, hybrid over the range ---------------------------


def test_mesh_refinement_meets_its_tolerance_and_improves_the_cost() -> None:
    coarse = solve(Problem(), method="collocation", intervals=20)
    refined = solve(Problem(), method="collocation", intervals=20, mesh_tol=1e-8)
    assert refined.converged, refined.message
    assert refined.stats["mesh_iterations"] >= 1
    assert refined.stats["error_estimate"] <= 1e-8
    assert refined.intervals > 20
    assert abs(refined.cost - PAPER_COST) < abs(coarse.cost - PAPER_COST)
    # The estimate bounds the relative ODE residual per interval; the cost error it leaves is
    # of the same order (measured 3.8e-8 / 9.9e-9 = 3.8): 1e-6 relative is a wide margin.
    assert refined.cost == pytest.approx(PAPER_COST, rel=1e-6)
    costate_rel = np.abs(refined.costate0 - PAPER_Z0[4:]) / np.abs(PAPER_Z0[4:])
    assert costate_rel.max() < 1e-4  # the costate accuracy for collocation


def test_mesh_tol_is_validated_and_collocation_only() -> None:
    with pytest.raises(ValueError, match="mesh_tol"):
        solve(Problem(), method="collocation", mesh_tol=0.0)
    with pytest.raises(ValueError, match="mesh_tol"):
        solve(Problem(), method="collocation", mesh_tol=float("nan"))
    with pytest.raises(ValueError, match="mesh_tol applies to method 'collocation' only"):
        solve(Problem(), method="shooting", mesh_tol=1e-8)


def test_a_control_limit_too_small_to_reach_xf_is_infeasible() -> None:
    # |u| <= 0.05 rad/s^2 cannot tilt the beam enough to bring the ball from 2 m to rest at
    # the pivot in 6 s (umax = 0.1 still can, measured): Ipopt proves local infeasibility.
    sol = solve(Problem(umax=0.05), method="collocation")
    assert not sol.converged
    assert sol.status == "infeasible"
    assert "infeasib" in sol.message


def test_cli_mesh_tol(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        ["solve", "--method", "collocation", "--intervals", "20", "--mesh-tol", "1e-8", "--json"]
    )
    document = json.loads(capsys.readouterr().out)
    assert code == 0
    assert document["stats"]["error_estimate"] <= 1e-8
    assert main(["solve", "--method", "collocation", "--mesh-tol", "abc"]) == 2
    assert "mesh_tol" in capsys.readouterr().err


def _range_cases() -> list[dict[str, object]]:
    import test_range

    return list(test_range.ONE_FACTOR)


@pytest.mark.parametrize("changes", _range_cases(), ids=repr)
def test_hybrid_converges_on_every_range_case_and_agrees_with_shooting(
    changes: dict[str, object],
) -> None:
    params: dict[str, object] = {"alpha": 0.7143, "beta": 9.81, "T": 6.0, "x0": (2.0, 0, 0, 0)}
    params.update(changes)
    problem = Problem(**params)  # type: ignore[arg-type]
    hybrid = solve(problem, method="hybrid")
    assert hybrid.converged, hybrid.message
    shooting = solve(problem, method="shooting")
    assert shooting.converged, shooting.message
    # Both are shooting solutions at tol 1e-10, relative to max(|z|, 1): they agree to a few
    # tol times the solution's size (measured <= 2e-10 relative on these cases).
    scale = max(1.0, float(np.abs(shooting.z0).max()))
    assert np.abs(hybrid.z0 - shooting.z0).max() <= 1e-8 * scale


# -- Free final states and free final time (issue 13) --------------------------------------


def simpson_running_cost(result: _core.CollocationResult, problem: Problem) -> float:
    """The Simpson sum of L over a collocation result's mesh and midpoints, recomputed."""
    h = np.diff(result.t)
    ends = _core.running_cost(problem, np.hstack([result.x, result.lambda_]), result.u)
    mids = _core.running_cost(
        problem, np.hstack([result.x_mid, np.zeros_like(result.x_mid)]), result.u_mid
    )
    return float(np.sum(h / 6.0 * (ends[:-1] + 4.0 * mids + ends[1:])))


def test_free_final_states_cost_includes_the_terminal_penalty() -> None:
    problem = Problem(free_final=(3, 4), S=(0, 0, 1, 1))
    solution = solve(problem, method="collocation")
    assert solution.converged is True
    core = solution.result.collocation
    x_T, lambda_T = solution.x[:, -1], solution.costate[:, -1]  # rows are components
    # x1, x2 stay fixed (Ipopt's tol bounds the violation); x3, x4 end away from 0 (-9.9e-3,
    # -7.2e-3 measured), so the penalty phi = x3(T)^2 + x4(T)^2 = 1.5e-4 is not negligible.
    np.testing.assert_allclose(x_T[:2], 0.0, rtol=0, atol=TERMINAL_ATOL)
    assert min(abs(x_T[2]), abs(x_T[3])) > 1e-3
    phi = x_T[2] ** 2 + x_T[3] ** 2
    # J = the Simpson sum + phi, to the rounding of the summation order (1e-13 relative).
    assert solution.cost == pytest.approx(simpson_running_cost(core, problem) + phi, rel=1e-12)
    # The transversality condition lambda_i(T) = 2 S_i x_i(T) is the stationarity in x_N,
    # met to Ipopt's tol (measured 3.5e-18; lambda ~ 1e-2, so 1e-9 is 1e-7 relative).
    np.testing.assert_allclose(lambda_T[2:], 2.0 * x_T[2:], rtol=0, atol=1e-9)
    # Relaxing the end makes the manoeuvre cheaper: 8.36224 against the fixed end's 8.36495.
    assert solution.cost < solve(Problem(), method="collocation").cost - 1e-3


def test_free_final_time_reports_t_opt_and_h_equal_to_minus_w() -> None:
    w = 1.0
    problem = Problem(free_T=True, time_weight=w)
    solution = solve(problem, method="collocation")
    assert solution.converged is True
    core = solution.result.collocation
    # T_opt = 3.81656 (measured); the trajectory covers [0, T_opt] exactly.
    assert 3.7 < core.T_opt < 3.9
    assert solution.t[0] == 0.0 and solution.t[-1] == core.T_opt
    # J + w T, the Simpson sum recomputed plus w T_opt (rounding, 1e-13 relative).
    assert solution.cost == pytest.approx(simpson_running_cost(core, problem) + w * core.T_opt)
    # H = -w along the trajectory, to the costate estimate's h^4 error (measured 5.4e-8).
    np.testing.assert_allclose(solution.hamiltonian, -w, rtol=0, atol=1e-6)
    # Below its neighbours T_opt +- 0.05 (by 4e-3, measured; the mesh error of J is 1e-8).
    for T in (core.T_opt - 0.05, core.T_opt + 0.05):
        neighbour = solve(Problem(T=T), method="collocation")
        assert neighbour.cost + w * T > solution.cost + 1e-5


def test_t_opt_is_read_only_pickled_and_the_fixed_t_otherwise() -> None:
    options = _core.CollocationOptions()
    options.intervals = 40
    fixed = _core.solve_collocation(Problem(T=5.0).to_core(), options)
    assert fixed.T_opt == 5.0 == fixed.t[-1]
    free = _core.solve_collocation(Problem(free_T=True, time_weight=0.1).to_core(), options)
    assert free.converged and free.T_opt == free.t[-1] != 6.0
    with pytest.raises(AttributeError):
        free.T_opt = 1.0  # type: ignore[misc]
    assert pickle.loads(pickle.dumps(free)).T_opt == free.T_opt  # bit for bit
    # A stopped free-T solve has no answer, and no T_opt.
    options.cancel = _core.CancelToken()
    options.cancel.set()
    stopped = _core.solve_collocation(Problem(free_T=True, time_weight=0.1).to_core(), options)
    assert stopped.status == _core.Status.interrupted and math.isnan(stopped.T_opt)


def test_t_opt_of_an_old_pickle_is_the_end_of_its_mesh() -> None:
    # Pickles written before T_opt existed (format 0, data/write_pickles_v0.py) were all of a
    # fixed T, the end of their mesh.
    v0 = pickle.loads((Path(__file__).parent / "data" / "pickles_v0.pkl").read_bytes())
    for name in ("CollocationResult", "CollocationResult refined"):
        result = pickle.loads(v0["pickles"][name])
        assert result.T_opt == result.t[-1] == 6.0, name
