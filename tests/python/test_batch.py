"""solve_many: parallel, reproducible bit for bit, warm-started sweeps."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

import ballbeam_cpp
from ballbeam_cpp import Problem, Solution, solve, solve_many

#: The grid of initial states (x0_1, x0_3); the paper's other settings.
GRID_R = np.linspace(1.0, 3.0, 9)
GRID_THETA = np.linspace(-0.2, 0.2, 5)

#: Warm and cold shooting both converge to tol = 1e-10 on the scaled Newton correction; the
#: solution is well conditioned (z0 of order 10), so they agree to ~1e-11 (measured 1.2e-11
#: on z0, 5e-12 on the cost): 1e-9 leaves two orders of margin.
AGREEMENT = 1e-9


def _grid() -> list[Problem]:
    base = Problem()
    return [base.replace(x0=(r, 0.0, theta, 0.0)) for r in GRID_R for theta in GRID_THETA]


@pytest.fixture(scope="module")
def grid() -> list[Problem]:
    return _grid()


@pytest.fixture(scope="module")
def warm(grid: list[Problem]) -> list[Solution]:
    return solve_many(grid, workers=1)


@pytest.fixture(scope="module")
def cold(grid: list[Problem]) -> list[Solution]:
    return solve_many(grid, workers=1, warm_start=False)


def _same(a: list[Solution], b: list[Solution]) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x.z0, y.z0) and x.cost == y.cost and x.start == y.start for x, y in zip(a, b)
    )


def test_all_points_converge_in_input_order(
    grid: list[Problem], warm: list[Solution], cold: list[Solution]
) -> None:
    assert len(warm) == len(cold) == len(grid)
    assert all(s.converged for s in warm)
    assert all(s.converged for s in cold)
    assert [s.problem for s in warm] == grid
    assert [s.problem for s in cold] == grid


def test_results_are_bit_identical_whatever_workers_and_order(
    grid: list[Problem], warm: list[Solution]
) -> None:
    assert _same(solve_many(grid, workers=2), warm)
    permutation = np.random.default_rng(20261212).permutation(len(grid))
    shuffled = solve_many([grid[i] for i in permutation], workers=2)
    assert _same([warm[i] for i in permutation], shuffled)


def test_cold_results_are_those_of_solve(grid: list[Problem], cold: list[Solution]) -> None:
    assert {s.start for s in cold} == {"cold"}
    for problem, solution in zip(grid[:5], cold[:5]):
        alone = solve(problem)
        assert np.array_equal(alone.z0, solution.z0)
        assert alone.cost == solution.cost


def test_warm_starts_are_used_and_cheaper(warm: list[Solution], cold: list[Solution]) -> None:
    # Only the first point of each chunk must start cold: ceil(45 / 16) = 3 of them; a few
    # more may fall back to cold when Newton from the neighbour fails (measured 39 warm).
    starts = [s.start for s in warm]
    assert starts.count("warm") >= 30
    assert set(starts) <= {"warm", "cold"}
    # Newton iterations, not time, where the cold solve starts from the LQ guess (measured 150
    # warm against 282 cold on those 27 points); a cold solve from the collocation seed takes
    # 3 or 4 iterations after a collocation of its own, work that the count does not see.
    lq = [(w, c) for w, c in zip(warm, cold) if "from a collocation" not in c.message]
    assert len(lq) >= 20
    assert sum(w.iterations for w, _ in lq) < 0.75 * sum(c.iterations for _, c in lq)


def test_warm_results_agree_with_cold(warm: list[Solution], cold: list[Solution]) -> None:
    for w, c in zip(warm, cold):
        if w.start != "warm":
            continue
        assert w.method == "shooting"
        assert abs(w.cost - c.cost) <= AGREEMENT * abs(c.cost)
        assert np.max(np.abs(w.z0 - c.z0)) <= AGREEMENT * np.max(np.abs(c.z0))


def test_a_chunk_into_the_far_corner_stays_warm_on_a_refined_mesh() -> None:
    # Along x0_3 = -0.3 from x0_1 = 0 to 4, into the value-function grid's hardest corner
    # (where a cold solve climbs a mesh ladder to 16 segments), as one chunk: the 4- and then
    # 8-segment warm starts that fail or crawl there move to twice finer meshes, and every
    # point after the first stays warm. Measured: meshes 4 -> 8 -> 16, 0.46 s; before, Newton
    # took up to 32 iterations on 4 segments and x0_1 = 2.2 fell back to a cold solve (1.4 s).
    line = [Problem(x0=(r, 0.0, -0.3, 0.0)) for r in np.linspace(0.0, 4.0, 21)]
    warm = solve_many(line, workers=1, chunk_size=len(line), progress=False)
    assert [s.start for s in warm] == ["cold"] + ["warm"] * (len(line) - 1)
    assert max(s.segments for s in warm) > min(s.segments for s in warm)  # it refined
    for w, problem in zip(warm[1:], line[1:]):
        c = solve(problem)
        assert abs(w.cost - c.cost) <= AGREEMENT * abs(c.cost)
        assert np.max(np.abs(w.z0 - c.z0)) <= AGREEMENT * np.max(np.abs(c.z0))


def test_extrapolation_follows_the_path() -> None:
    from ballbeam_cpp.batch import _extrapolation

    a, b = solve(Problem(x0=(1.0, 0.0, 0.0, 0.0))), solve(Problem(x0=(1.2, 0.0, 0.0, 0.0)))
    ahead = Problem(x0=(1.4, 0.0, 0.0, 0.0))
    assert _extrapolation(a, b, ahead) == pytest.approx(1.0)  # straight on: a secant step
    assert _extrapolation(a, b, Problem(x0=(1.2, 0.0, 0.1, 0.0))) == 0.0  # a turn
    assert _extrapolation(a, b, Problem(x0=(2.2, 0.0, 0.0, 0.0))) == 2.0  # at most 2 steps
    assert _extrapolation(a, b, Problem(x0=(1.0, 0.0, 0.0, 0.0))) == 0.0  # never backwards
    assert _extrapolation(None, b, ahead) == 0.0
    assert _extrapolation(a, b, ahead.replace(T=7.0)) == 0.0
    # The secant predictor starts Newton closer: fewer iterations than from b alone.
    solver = ballbeam_cpp.batch._Solver("shooting", 1e-10, True, {})
    from_b = solver._warm(ahead, b)
    from_line = ballbeam_cpp.batch._Solver("shooting", 1e-10, True, {})._warm(ahead, b, a)
    assert from_b is not None and from_line is not None
    assert from_line.iterations < from_b.iterations
    assert abs(from_line.cost - from_b.cost) <= AGREEMENT * abs(from_b.cost)


@pytest.mark.parametrize(
    ("component", "centers", "steps"),
    [
        (0, np.linspace(1.5, 2.5, 5), (0.25, 0.125)),  # x0_1 = r(0)
        (2, np.linspace(-0.2, 0.2, 5), (0.1, 0.05)),  # x0_3 = theta(0)
    ],
)
def test_value_function_derivative_is_the_initial_costate(
    component: int, centers: npt.NDArray[np.float64], steps: tuple[float, float]
) -> None:
    # dJ*/dx0_i = lambda_i(0), checked along a grid line through the paper's x0 (with
    # theta(0) = 0.1 so that no derivative vanishes by symmetry). The central difference errs
    # by J''' h^2 / 6 + O(h^4), so the error shrinks 4x when h halves; the solves' own error
    # (~1e-10 on J, divided by 2h) is far below the differences measured (1e-4 to 1e-2).
    base = np.array([2.0, 0.0, 0.1, 0.0])
    errors = []
    scale = 0.0
    for h in steps:
        points = []
        for c in centers:
            for s in (-1, 0, 1):
                x0 = base.copy()
                x0[component] = c + s * h
                points.append(Problem(x0=x0))
        solutions = solve_many(points, workers=2, progress=False)
        assert all(s.converged for s in solutions)
        lower, middle, upper = solutions[0::3], solutions[1::3], solutions[2::3]
        errors.append(
            np.array(
                [
                    (u.cost - lo.cost) / (2.0 * h) - m.costate0[component]
                    for lo, m, u in zip(lower, middle, upper)
                ]
            )
        )
        scale = max(abs(m.costate0[component]) for m in middle)
    ratio = np.abs(errors[0]) / np.abs(errors[1])
    assert np.all((ratio > 3.9) & (ratio < 4.1)), ratio
    assert np.max(np.abs(errors[1])) < 1e-2 * scale


def test_collocation_points_are_solved_cold() -> None:
    problems = [Problem().replace(x0=(r, 0.0, 0.0, 0.0)) for r in (1.5, 2.0)]
    solutions = solve_many(problems, method="collocation", tol=1e-8, workers=2)
    assert [s.start for s in solutions] == ["cold", "cold"]
    assert all(s.converged and s.method == "collocation" for s in solutions)


def test_start_is_recorded(warm: list[Solution]) -> None:
    assert solve().start is None
    assert solve().to_dict()["start"] is None
    assert {s.to_dict()["start"] for s in warm} == {"warm", "cold"}


def test_progress_bar_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    problems = _grid()[:3]
    solve_many(problems, workers=1, progress=True, chunk_size=2)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "solve_many" in captured.err
    assert "3/3" in captured.err
    assert "solve/s" in captured.err  # the rate; tqdm shows the ETA beside it


def test_no_progress_bar_when_disabled(capsys: pytest.CaptureFixture[str]) -> None:
    solve_many(_grid()[:2], workers=1, progress=False)
    assert capsys.readouterr() == ("", "")


def test_empty_batch() -> None:
    assert solve_many([]) == []


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"workers": 0}, "workers must be None or an integer >= 1, got 0"),
        ({"chunk_size": 0}, "chunk_size must be an integer >= 1, got 0"),
        ({"method": "newton"}, "method must be one of"),
        ({"tol": 1.0}, "tol must be a finite number in"),
        ({"max_iter": 0}, r"max_iter must be None \(the method's default\) or an integer in"),
    ],
)
def test_invalid_options_are_refused(options: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        solve_many([Problem()], **options)


def test_non_problems_are_refused() -> None:
    with pytest.raises(TypeError, match=r"problems\[1\] must be a Problem, got dict"):
        solve_many([Problem(), {}])


def test_exported() -> None:
    assert ballbeam_cpp.solve_many is solve_many
    assert math.isfinite(solve_many([Problem()])[0].cost)
