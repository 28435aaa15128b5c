"""The second-order (Jacobi) test: an extremal that is not a minimum is never the answer.

At x0 = (-3, 0, -1, 0) of the paper's problem (and its mirror image) shooting from the LQ guess
converged to an extremal with J = 138.136, a saddle of J; collocation, the hybrid and COLNEW
find the minimum J = 18.5558527 (issue 24). The Jacobi test in the core integrates the
linearised state/costate system backward from T; here an independent forward computation
(scipy's DOP853 on the variational equation, with the core's dF/dz) checks it through the
Morse index theorem: as many points conjugate to 0 in (0, T] as points conjugate to T in
[0, T).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from scipy.integrate import solve_ivp

from ballbeam_cpp import Problem, Solution, _core, compare, controllers, solve
from ballbeam_cpp.compare import recheck_optimum
from ballbeam_cpp.rating import _Rater

#: The minimum at the far states, to the 9 digits the issue gives (COLNEW, collocation and
#: the hybrid agree on them).
FAR_MINIMUM = 18.5558527
FAR_STATES = [(-3.0, 0.0, -1.0, 0.0), (3.0, 0.0, 1.0, 0.0)]

Array = npt.NDArray[np.float64]


def _forward_conjugate_times(problem: Problem, node_times: Array, nodes: Array) -> list[float]:
    """Zeros of det Phi_x,lambda(t, 0) on [0.05, T]: the flow of dz' = (dF/dz) dz from
    dz(0) = [0; I], integrated segment by segment from the extremal's nodes, its columns
    orthonormalised (positive R) at each node, which keeps the sign of det X. Near t = 0 det X
    grows like t^16 from 0, so the first 0.05 s are not read for signs."""
    core = problem.to_core()

    def rhs(_t: float, y: Array) -> Array:
        z = y[:8]
        jac = _core.hamiltonian_jacobian(core, z)
        return np.concatenate([_core.hamiltonian_rhs(core, z), (jac @ y[8:].reshape(8, 4)).ravel()])

    basis = np.vstack([np.zeros((4, 4)), np.eye(4)])
    times: list[float] = []
    last: tuple[float, float] | None = None
    for k, (t0, t1) in enumerate(zip(node_times[:-1], node_times[1:])):
        y0 = np.concatenate([nodes[k], basis.ravel()])
        run = solve_ivp(rhs, (t0, t1), y0, "DOP853", rtol=1e-11, atol=1e-11, dense_output=True)
        assert run.success, run.message
        for t in np.linspace(t0, t1, 2001)[1:]:
            if t < 0.05:
                continue
            det = float(np.linalg.det(run.sol(t)[8:].reshape(8, 4)[:4]))
            if last is not None and np.sign(det) != np.sign(last[1]):
                (ta, da), (tb, db) = last, (t, det)
                times.append(ta + (tb - ta) * da / (da - db))
            last = (t, det)
        q, r = np.linalg.qr(run.sol(t1)[8:].reshape(8, 4))
        basis = q * np.sign(np.diag(r))
    return times


#: A start on 4 segments near the saddle at FAR_STATES[0]: its nodes at t = 0, 1.5, 3, 4.5 to 3
#: digits, one node a row (from the LQ guess's 48 iterations on the automatic mesh, before the
#: CVODES passes' first step was set, after which that path went on to the minimum). At the
#: mirror state the saddle is the mirror image, -z (F and J are odd and even in z).
NEAR_SADDLE = np.array(
    [
        [-3.0, 0.0, -1.0, 0.0, 47.2, 45.7, -105.0, -33.4],
        [-0.78, 2.24, -0.299, 2.10, 3.97, 4.57, -3.63, 6.21],
        [0.678, -0.464, 0.140, -0.438, 0.723, -0.978, 3.13, -0.486],
        [0.0207, -0.121, -0.0547, 0.0855, -0.101, 0.112, -1.07, -0.0944],
    ]
)


def _near_saddle(x0: tuple[float, ...]) -> Array:
    """NEAR_SADDLE for FAR_STATES[0], its mirror image for FAR_STATES[1]."""
    return NEAR_SADDLE if x0 == FAR_STATES[0] else -NEAR_SADDLE


def _shooting(problem: Problem) -> _core.ShootingResult:
    """Shooting alone from near the saddle (a user's start takes no collocation seed), without
    the search for a minimum that solve() adds: it converges to the saddle."""
    options = _core.ShootingOptions()
    options.initial_nodes = list(_near_saddle(tuple(problem.x0)))
    return _core.solve_shooting(problem.to_core(), options)


def test_the_issues_hand_check_of_the_saddle_and_the_minimum() -> None:
    problem = Problem(x0=FAR_STATES[0])
    saddle = _shooting(problem)
    assert saddle.status.name == "not_a_minimum", saddle.message
    # The issue's J = 138.1361496088, to 1e-9 relative (tol 1e-10).
    assert saddle.cost == pytest.approx(138.1361496088, rel=1e-9)
    # The issue's hand check: det Phi_x,lambda(t, 0) changes sign at t = 1.027 and 2.999. From
    # 48 nodes of the dense output the zeros are 1.0276104 and 3.0000751, the same to 1e-8 from
    # 768 (measured; from shooting's own 4 nodes the second moves to 3.0007: the base
    # trajectory's error over 1.5 s segments shifts it), so the issue's 2.999 is 1e-3 off.
    times = np.linspace(0.0, problem.T, 49)
    forward = _forward_conjugate_times(problem, times, saddle.evaluate(times[:-1]))
    assert forward == pytest.approx([1.0276104, 3.0000751], abs=1e-6)
    assert len(saddle.second_order.conjugate_times) == len(forward)
    minimum = solve(problem)
    assert minimum.converged and minimum.minimum is True, minimum.message
    assert _forward_conjugate_times(problem, times, minimum(times[:-1]).T) == []


@pytest.mark.parametrize("horizon", [0.8, 2.0, 4.0])
def test_a_manufactured_extremal_is_judged_as_the_forward_test_judges_it(horizon: float) -> None:
    # The saddle's first `horizon` seconds are an extremal of the fixed-end problem from x0 to
    # x(horizon): the second variation depends only on the trajectory and which ends are
    # fixed. Forward it has 0, 1 and 2 conjugate points in (0, horizon]; the backward test
    # must find as many (Morse index theorem) and call only the first a minimum.
    problem = Problem(x0=FAR_STATES[0])
    saddle = _shooting(problem)
    short = problem.replace(T=horizon)
    times = np.linspace(0.0, horizon, 5)
    nodes = saddle.evaluate(times[:-1])
    end = saddle.evaluate(np.array([horizon]))[0]
    forward = _forward_conjugate_times(short, times, nodes)
    check = _core.check_second_order(short.to_core(), times, nodes, end)
    assert check.checked, check.message
    assert len(check.conjugate_times) == len(forward) == {0.8: 0, 2.0: 1, 4.0: 2}[horizon]
    assert check.minimum is (not forward)
    assert np.all((check.conjugate_times > 0.0) & (check.conjugate_times < horizon))


@pytest.mark.parametrize("x0", FAR_STATES)
def test_the_default_solve_gives_the_minimum_at_far_states(x0: tuple[float, ...]) -> None:
    problem = Problem(x0=x0)
    solution = solve(problem)
    assert solution.converged, solution.message
    assert solution.minimum is True
    assert solution.method == "shooting" and "from a collocation" in solution.message
    assert solution.cost == pytest.approx(FAR_MINIMUM, abs=5e-8)
    # From a start near the saddle shooting reaches it; the solve says so and goes on.
    after_saddle = solve(problem, initial_guess=_near_saddle(x0))
    assert after_saddle.converged and after_saddle.minimum is True, after_saddle.message
    assert "not a minimum" in after_saddle.message and "138.136" in after_saddle.message
    assert after_saddle.cost == pytest.approx(FAR_MINIMUM, abs=5e-8)
    # Collocation minimises J itself; on its default 480 intervals it is within 2e-9
    # relative of the exact J (measured on the paper's problem), here 1e-9.
    collocation = solve(problem, method="collocation")
    assert collocation.minimum is None
    assert solution.cost == pytest.approx(collocation.cost, rel=1e-7)
    assert solution.to_dict()["minimum"] is True


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"T": 20.0},
        {"free_final": (3, 4), "S": (0.0, 0.0, 1.0, 1.0)},
        {"free_final": (1, 2, 3, 4), "S": (10.0, 10.0, 10.0, 10.0)},
        {"free_T": True, "time_weight": 0.1},
    ],
    ids=repr,
)
def test_minima_pass_the_test(changes: dict[str, object]) -> None:
    solution = solve(Problem(**changes))  # type: ignore[arg-type]
    assert solution.converged, solution.message
    assert solution.minimum is True and solution.method == "shooting"
    assert solution.conjugate_times is not None and solution.conjugate_times.size == 0


def _random_problems(n: int, seed: int) -> list[Problem]:
    """The issue's box: |x0_1| <= 4, the other x0 within +-1, T in {3, 6, 10, 20},
    Q_1 = Q_3 in [0.1, 10], R in [0.03, 3] (log-uniform weights)."""
    rng = np.random.default_rng(seed)
    problems = []
    for _ in range(n):
        q = float(np.exp(rng.uniform(np.log(0.1), np.log(10.0))))
        x0 = (rng.uniform(-4, 4), *rng.uniform(-1, 1, 3))
        problems.append(
            Problem(
                T=float(rng.choice([3.0, 6.0, 10.0, 20.0])),
                x0=tuple(float(v) for v in x0),
                Q=(q, 1.0, q, 1.0),
                R=float(np.exp(rng.uniform(np.log(0.03), np.log(3.0)))),
            )
        )
    return problems


def test_shooting_is_never_above_collocation() -> None:
    # Collocation minimises J_h, which is within its discretisation error of J: shooting's J
    # may exceed collocation's by at most that error, estimated by Richardson from the mesh
    # twice as fine, e = (J_N - J_2N) 16/15 (Hermite-Simpson is O(h^4)). Over 40 problems of
    # this box shooting's J was above J_N by at most 1.00007 e where it was above at all
    # (measured); 1.5 e + 1e-12 J leaves room for the estimate's own error. Points that either
    # method cannot solve within its time limit are left out (short horizons with steep beams:
    # issue 24's item 2), at most a quarter of them.
    compared = 0
    problems = _random_problems(10, seed=7)
    for problem in problems:
        collocation = solve(problem, method="collocation", max_time=2.0)
        shooting = solve(problem, max_time=2.0)
        if not (collocation.converged and shooting.converged):
            continue
        finer = solve(problem, method="collocation", intervals=2 * collocation.intervals)
        assert finer.converged, finer.message
        error = abs(collocation.cost - finer.cost) * 16.0 / 15.0
        assert shooting.minimum is True
        assert shooting.cost <= collocation.cost + 1.5 * error + 1e-12 * collocation.cost, problem
        compared += 1
    assert compared >= 0.75 * len(problems)


def _wrong_optimum(problem: Problem) -> Solution:
    """A converged solution for ``problem`` whose J is far above its minimum (the result of
    the problem with three times the weights, J = 43.67): a stand-in for a saddle reported
    as the optimum."""
    other = solve(problem.replace(Q=(3.0, 3.0, 3.0, 3.0)))
    return Solution(other.result, problem, tol=other.tol, options={})


def test_compare_re_solves_an_optimum_that_a_controller_beats() -> None:
    problem = Problem(x0=FAR_STATES[0])
    wrong = _wrong_optimum(problem)
    report = compare(problem, {"lqr": controllers.lqr(problem)}, optimum=wrong)
    assert report.optimal_cost == pytest.approx(FAR_MINIMUM, abs=5e-8)
    assert report.runs[0].ratio == pytest.approx(report.runs[0].cost / report.optimal_cost)
    assert "lqr cost" in report.note and "used for the ratios" in report.note
    assert report.to_dict()["note"] == report.note
    # Against the true minimum nothing contradicts J*: LQR ends 0.02 from xf and costs more.
    assert compare(problem, {"lqr": controllers.lqr(problem)}).note == ""


def test_a_true_optimum_is_confirmed_when_rechecked() -> None:
    problem = Problem(x0=FAR_STATES[0])
    optimum = solve(problem)
    again, note = recheck_optimum(problem, optimum, "cheat", 1.0)
    assert again is optimum
    assert "J* confirmed" in note


def test_a_rating_map_point_re_solves_a_contradicted_optimum() -> None:
    problem = Problem(x0=FAR_STATES[0])
    rater = _Rater(("lqr",), (controllers.lqr,))
    (row,) = rater(0, _wrong_optimum(problem))
    assert row["J_opt"] == pytest.approx(FAR_MINIMUM, abs=5e-8)
    assert row["method"] == "hybrid" and "used for the ratios" in row["message"]
    assert row["ratio"] == pytest.approx(row["J"] / row["J_opt"])
