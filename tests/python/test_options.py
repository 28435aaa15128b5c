"""Tests of the one option table (the core's options.hpp) and of warm starts through the
public API (``solve(initial_guess=...)``, ``check_options``, ``Solution.with_start``)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from paper import Z0_ATOL

from ballbeam_cpp import Problem, Solution, _core, solve
from ballbeam_cpp.solve import OPTION_RULES, check_options, option_help

NEIGHBOUR = Problem(x0=(2.1, 0.0, 0.0, 0.0))

#: Values out of the table's range (or its unset 0, which Python spells None) of each option.
OUT_OF_RANGE = {
    "tol": [0.0, 0.02, math.inf],
    "max_time": [-1.0, math.inf],
    "segments": [-1, 20_001],
    "output_points": [1, 10_000_001],
    "intervals": [-1, 200_001],
    "mesh_tol": [-1e-3, 0.02],
}


@pytest.fixture(scope="module")
def paper() -> Solution:
    return solve(Problem())


# -- the table ----------------------------------------------------------------------------


def test_the_core_structs_start_from_the_table_defaults() -> None:
    structs = {"shooting": _core.ShootingOptions(), "collocation": _core.CollocationOptions()}
    for row in _core.option_table():
        assert float(getattr(structs[row["scope"]], row["name"])) == row["default"], row["name"]


@pytest.mark.parametrize("name", sorted(OUT_OF_RANGE))
def test_the_core_and_python_refuse_the_same_values(name: str) -> None:
    collocation = name in ("intervals", "mesh_tol")
    for value in OUT_OF_RANGE[name]:
        core = _core.CollocationOptions() if collocation else _core.ShootingOptions()
        setattr(core, name, value)
        with pytest.raises(ValueError, match=rf"^{name} must be "):
            if collocation:
                core.validate()
            else:
                _core.solve_shooting(Problem().to_core(), core)
        method = "collocation" if collocation else "shooting"
        with pytest.raises(ValueError, match="^" + re.escape(f"{name} {OPTION_RULES[name]}")):
            solve(method=method, **{name: value})
        with pytest.raises(ValueError, match="^" + re.escape(f"{name} {OPTION_RULES[name]}")):
            check_options(method=method, **{name: value})


def test_option_help_gives_range_and_default() -> None:
    assert option_help("segments").endswith("an integer in [1, 20000] (default: automatic)")
    assert "(default: 1e-10)" in option_help("tol")


# -- warm starts --------------------------------------------------------------------------


def test_a_warm_start_reaches_the_cold_answer_in_fewer_iterations(paper: Solution) -> None:
    warm = solve(NEIGHBOUR, initial_guess=paper)
    cold = solve(NEIGHBOUR)
    assert warm.converged and cold.converged
    assert warm.iterations < cold.iterations
    assert warm.segments == paper.segments
    # Both are within tol-sized errors of the exact z(0): the paper tests' bound holds.
    np.testing.assert_allclose(warm.z0, cold.z0, rtol=0, atol=Z0_ATOL)
    assert warm.start is None


def test_node_values_and_a_solution_give_the_same_solve(paper: Solution) -> None:
    nodes = paper(paper.node_times[:-1]).T
    from_nodes = solve(NEIGHBOUR, initial_guess=nodes)
    from_solution = solve(NEIGHBOUR, initial_guess=paper)
    assert np.array_equal(from_nodes.z0, from_solution.z0)
    assert from_nodes.iterations == from_solution.iterations


def test_a_warm_start_on_another_mesh(paper: Solution) -> None:
    warm = solve(NEIGHBOUR, initial_guess=paper, segments=8)
    assert warm.converged and warm.segments == 8
    collocated = solve(method="collocation")
    assert solve(NEIGHBOUR, initial_guess=collocated, segments=6).converged


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"initial_guess": "nodes"}, "initial_guess must be a Solution or node values"),
        ({"initial_guess": np.zeros((3, 7))}, r"shape \(segments, 8\) .* shape \(3, 7\)"),
        ({"initial_guess": np.full((3, 8), np.nan)}, "initial_guess must have finite"),
        ({"initial_guess": np.zeros((3, 8)), "segments": 4}, "the 3 rows of initial_guess"),
        ({"initial_guess": np.zeros((3, 8)), "method": "hybrid"}, "method 'shooting' only"),
    ],
)
def test_bad_initial_guesses_are_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        solve(**kwargs)  # type: ignore[arg-type]


def test_a_guess_for_another_horizon_is_refused(paper: Solution) -> None:
    with pytest.raises(ValueError, match=r"T = 5.0, got a solution for T = 6.0"):
        solve(Problem(T=5.0), initial_guess=paper)
    failed = solve(max_iter=1, continuation=False, segments=2)
    assert not failed.converged
    with pytest.raises(ValueError, match="converged Solution"):
        solve(initial_guess=failed)


def test_with_start_labels_a_copy(paper: Solution) -> None:
    labelled = paper.with_start("warm")
    assert labelled.start == "warm" and paper.start is None
    assert np.array_equal(labelled.z0, paper.z0) and labelled.cost == paper.cost
    with pytest.raises(ValueError, match="start must be one of"):
        paper.with_start("lukewarm")
