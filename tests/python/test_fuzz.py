"""Property-based fuzzing of the public API, the CLI and the ``_core`` entry points.

Every generated case must end in one of two ways:

(a) a solve that converged, whose answer passes checks that do not rely on the solver's own
    claim: a small boundary residual and Hamiltonian spread, ``x(0) = x0`` and
    ``x(T) = xf`` read from the trajectory, and the cost recomputed from the trajectory;
(b) a clear refusal: ``ValueError``/``TypeError`` whose message names the field, or a solve
    that says it did not converge (shooting and hybrid then report NaN numbers and no
    trajectory; a failed collocation keeps Ipopt's last iterate, flagged by its status).

Never a crash, a hang, a numpy warning (pytest turns warnings into errors) or a converged
result that is wrong. Hypothesis runs derandomized (a fixed seed per test), with no example
database, a fixed ``max_examples`` per test and ``deadline=None``; the solves draw problems
from a box where they are quick and pass iteration limits, and every solve a fuzz test starts
has the time limit ``SOLVE_TIME_LIMIT`` (``max_time``): through ``_solve_options`` for
``solve``, through ``_bounded`` for the ``_core`` entry points.

What the fuzzing found, and the fixes (each with a regression test here or in ctest):

* Concurrent collocation solves aborted the process inside MUMPS (see test_stress.py):
  the core now holds one lock around each Ipopt application.
* Valid but extreme problems (``T = 1e-300``, ``alpha``/``Q = 1e300``, ``R = 1e-300``) made
  ``solve`` raise ``BallBeamError("the linear-quadratic guess is singular")``; they are
  now a failed solve (``singular_jacobian``, NaN numbers). ``Q = 1e300`` took 10 s to fail;
  now 0.1 s.
* ``_core.ShootingOptions.jacobian_tol`` was not validated (NaN, 0 and negatives silently
  replaced, infinity broke CVODES); ``_core.CollocationOptions.linear_solver = "garbage"``
  silently solved with MUMPS; an unavailable HSL solver was reported as a line-search
  failure. All three are ``ValueError`` now.
* ``Problem(x0=[True, 0, 0, 0])`` (a bool among numbers) was accepted as 1.0, unlike a
  bool alone; refused now, for every vector field and for ``Solution(t)``.
* ``Solution(t)`` with a ragged list raised numpy's message, which does not name ``t``.
* A failed collocation of an extreme problem emitted numpy overflow warnings while
  computing its Hamiltonian.
* ``solve`` promised ``max_iter``, ``segments`` and ``output_points`` up to 2**31 - 1 while
  the core refuses more than 100 000, 20 000 and 10 000 000; the Python rules now state the
  core's limits.
* ``solve_many(5)`` raised ``'int' object is not iterable``; it names ``problems`` now.
  ``solve_many(..., warm_start=1)`` was accepted (converted to bool before the check).
* ``Solution(t)`` at a subnormal time (``t = 2.2e-311``) raised ``BallBeamError`` from
  CVODES ("tstop is behind current t"): a span within rounding of a node is now the
  identity flow.
* ``_core.solve_hybrid`` with limits in its collocation options shaped the coarse step
  only and returned the unconstrained shooting answer; it refuses them now, as ``solve``
  already did for method ``"hybrid"``.

Slow but bounded: a problem whose fastest linearised mode needs the 20000-segment cap makes
every Newton iteration integrate 20000 segments (about 1.2 million CVODES steps). Among the
drawn extremes, R = 1e-8 and Q = 1e8 are such problems, whose shooting and hybrid solves take
one to two minutes to fail (docs/testing.md); each ends at ``SOLVE_TIME_LIMIT`` and is checked
like any other stopped solve. Kept out of the drawn values: alpha or beta = 1e8 (27 s for 60
Newton iterations), Ipopt's default 3000 iterations on extreme problems (up to 50 s, e.g.
beta = 1e300 or T = 0.05 with collocation), ``_core.ShootingOptions.max_steps = 10`` (25 s).
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ballbeam_cpp import Problem, Solution, _core, solve, solve_many
from ballbeam_cpp.cli import main
from ballbeam_cpp.problem import FIELD_RULES, LIMITS, MAX_HORIZON
from ballbeam_cpp.solve import _HIGHEST, METHODS, OPTION_RULES

# -- settings -----------------------------------------------------------------------------


def _settings(examples: int, *, slow: bool = False) -> settings:
    """Reproducible and bounded: a fixed seed per test, no database, no deadline."""
    checks = [HealthCheck.too_slow] if slow else []
    return settings(
        max_examples=examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=checks,
        print_blob=False,
    )


#: Wall-clock limit of every solve a fuzz test starts, in seconds: quick-box solves take well
#: under a second (the quick-box test's 40 take 11 s), so even under the sanitizers (4-5 times
#: slower) they end on their own; the extreme problems at the segment cap (see the module
#: notes) reach it. A stopped solve must report itself as such, which the checks below verify
#: like any other failure.
SOLVE_TIME_LIMIT = 5.0

PARSING = _settings(150)
SOLVES = _settings(40, slow=True)
CLI = _settings(100, slow=True)

# -- malformed values ---------------------------------------------------------------------

#: Values that are not a real number in any field (strings, bools, None, containers, ...).
JUNK: list[object] = [
    "1.0",
    "",
    "abc",
    b"2",
    None,
    True,
    False,
    np.True_,
    1 + 2j,
    np.complex128(1.0),
    {"a": 1},
    {1.0},
    object(),
    [[1.0, 2.0], [3.0]],  # ragged
    [[[]]],
    np.array(["a", "b", "c", "d"]),
    np.array([1, None, 2, 3], dtype=object),
    np.array([True, False, True, True]),
    np.array([1 + 1j, 0, 0, 0]),
    np.datetime64("2026-01-01"),
    10**400,  # no float64 can hold it
    Problem,
]
NON_FINITE = [math.nan, -math.nan, math.inf, -math.inf, np.float32("nan"), np.float64("inf")]
NOT_POSITIVE = [0.0, -0.0, -1.0, -5e-324, -1e300, 0, -3, np.int64(-2), np.float32(-1.0)]


# A drawn field value with what the API must make of it: the float(s) it stands for, or
# None when it must be refused.
Tagged = tuple[object, Any]


@st.composite
def _positive_scalar(draw: st.DrawFn, upper: float = math.inf) -> Tagged:
    kind = draw(st.sampled_from(["valid", "valid", "int", "extreme", "bad", "junk", "shape"]))
    if kind == "valid":
        x = draw(st.floats(min_value=1e-6, max_value=min(upper, 1e6)))
        value = draw(st.sampled_from([x, np.float64(x), np.array(x), float(np.float32(x))]))
        return value, float(value) if 0.0 < float(value) <= upper else None
    if kind == "int":
        n = draw(st.integers(min_value=-5, max_value=int(min(upper, 10**6))))
        value = draw(st.sampled_from([n, np.int64(n), np.int32(n), np.uint32(abs(n))]))
        return value, float(value) if 0 < value <= upper else None
    if kind == "extreme":
        x = draw(st.sampled_from([5e-324, 1e-300, 1e-12, 1e12, 1e300, 1.7976931348623157e308]))
        return x, x if x <= upper else None
    if kind == "bad":
        return draw(st.sampled_from(NON_FINITE + NOT_POSITIVE)), None
    if kind == "shape":
        return draw(st.sampled_from([[1.0], (1.0, 2.0), np.ones(1), np.ones((1, 1)), []])), None
    return draw(st.sampled_from(JUNK)), None


@st.composite
def _vector(draw: st.DrawFn, positive: bool = False) -> Tagged:
    kind = draw(st.sampled_from(["valid", "valid", "extreme", "length", "entry", "junk"]))
    low = 1e-3 if positive else -1e3
    if kind in ("valid", "extreme"):
        if kind == "valid":
            entries = draw(st.lists(st.floats(low, 1e3), min_size=4, max_size=4))
        else:
            pool = [1e-300, 1e300, 5e-324] if positive else [-1e300, 0.0, 1e300, -5e-324]
            entries = draw(st.lists(st.sampled_from(pool), min_size=4, max_size=4))
        containers: list[Callable[[list[float]], object]] = [list, tuple, np.array, np.asarray]
        if kind == "valid":  # (float32 of an extreme value would overflow with a warning)
            containers.append(lambda e: np.array(e, dtype=np.float32))
        container = draw(st.sampled_from(containers))
        value = container(entries)
        expected = np.array([float(v) for v in np.asarray(value, dtype=np.float64)])
        ok = bool(np.all(np.isfinite(expected)) and (not positive or np.all(expected > 0)))
        return value, expected if ok else None
    if kind == "length":
        n = draw(st.sampled_from([0, 1, 2, 3, 5, 8]))
        return draw(st.sampled_from([list, np.array]))([1.0] * n), None
    if kind == "entry":
        bad = draw(
            st.sampled_from([*NON_FINITE, True, "1", None, [1.0], *([0.0, -1.0] * positive)])
        )
        entries: list[object] = [1.0, 2.0, 3.0, 4.0]
        entries[draw(st.integers(0, 3))] = bad
        if draw(st.booleans()) and not isinstance(bad, (str, list, bool)) and bad is not None:
            return np.array(entries), None  # e.g. a float array with a NaN, or a bool array
        return entries, None
    shapes = [np.ones((2, 2)), np.ones((4, 1)), np.ones((1, 4)), np.ones(()), np.ones((4, 4))]
    return draw(st.sampled_from([*JUNK, *shapes, 1.0, 0])), None


@st.composite
def _weights(draw: st.DrawFn) -> Tagged:
    if draw(st.booleans()):
        value, expected = draw(_positive_scalar())
        return value, None if expected is None else np.full(4, expected)
    return draw(_vector(positive=True))


@st.composite
def _limit(draw: st.DrawFn) -> Tagged:
    value, expected = (None, None) if draw(st.integers(0, 3)) == 0 else draw(_positive_scalar())
    return (None, "none") if value is None else (value, expected)  # None: no limit


FIELD_STRATEGIES: dict[str, st.SearchStrategy[Tagged]] = {
    "alpha": _positive_scalar(),
    "beta": _positive_scalar(),
    "T": _positive_scalar(upper=MAX_HORIZON),
    "x0": _vector(),
    "xf": _vector(),
    "Q": _weights(),
    "R": _positive_scalar(),
    "umax": _limit(),
    "theta_max": _limit(),
    "r_max": _limit(),
}
#: The order in which Problem checks its fields (the first invalid one is reported).
FIELD_ORDER = list(FIELD_STRATEGIES)


@st.composite
def _fields(draw: st.DrawFn) -> tuple[dict[str, object], dict[str, Any]]:
    """Keyword arguments of Problem (a random subset of the fields) and what each means."""
    names = draw(st.lists(st.sampled_from(FIELD_ORDER), unique=True, max_size=len(FIELD_ORDER)))
    values: dict[str, object] = {}
    expected: dict[str, Any] = {}
    for name in names:
        values[name], expected[name] = draw(FIELD_STRATEGIES[name])
    return values, expected


def _assert_names_field(error: Exception, invalid: list[str]) -> None:
    message = str(error)
    first = min(invalid, key=FIELD_ORDER.index)
    assert message.startswith(f"{first} {FIELD_RULES[first]}, got "), (message, invalid)


# -- Problem ------------------------------------------------------------------------------


@PARSING
@given(_fields())
def test_problem_accepts_exactly_the_valid_fields(case: tuple[dict[str, object], Any]) -> None:
    values, expected = case
    invalid = [name for name, meaning in expected.items() if meaning is None]
    if invalid:
        with pytest.raises(ValueError) as error:
            Problem(**values)  # type: ignore[arg-type]
        _assert_names_field(error.value, invalid)
        return
    problem = Problem(**values)  # type: ignore[arg-type]
    default = Problem()
    for name in FIELD_ORDER:
        got = getattr(problem, name)
        want = expected.get(name, getattr(default, name))
        if name in LIMITS:
            assert got == (None if want == "none" else want)
        elif isinstance(want, np.ndarray):
            assert got.dtype == np.float64 and got.shape == (4,)
            assert not got.flags.writeable
            assert np.array_equal(got, want)
        else:
            assert type(got) is float and got == want
    # The value round-trips through its JSON form and its repr, and hashes consistently.
    assert Problem(**problem.as_dict()) == problem  # type: ignore[arg-type]
    assert hash(Problem(**problem.as_dict())) == hash(problem)  # type: ignore[arg-type]
    assert eval(repr(problem), {"Problem": Problem}) == problem


@PARSING
@given(
    st.dictionaries(
        st.sampled_from([*FIELD_ORDER, "gamma", "x1", "", "t"]), st.just(None), max_size=4
    ),
    st.data(),
)
def test_problem_replace(names: dict[str, None], data: st.DataObject) -> None:
    base = Problem(T=4.0, x0=(1.0, 0.0, 0.1, 0.0), umax=2.0)
    changes: dict[str, object] = {}
    expected: dict[str, Any] = {}
    for name in names:
        if name in FIELD_STRATEGIES:
            changes[name], expected[name] = data.draw(FIELD_STRATEGIES[name])
        else:
            changes[name] = 1.0
    unknown = [name for name in changes if name not in FIELD_STRATEGIES]
    invalid = [name for name, meaning in expected.items() if meaning is None]
    if unknown:
        with pytest.raises(TypeError, match="unknown Problem field"):
            base.replace(**changes)
    elif invalid:
        with pytest.raises(ValueError) as error:
            base.replace(**changes)
        _assert_names_field(error.value, invalid)
    else:
        fields = {name: getattr(base, name) for name in FIELD_ORDER}
        fields.update(changes)
        assert base.replace(**changes) == Problem(**fields)  # type: ignore[arg-type]
        assert base == Problem(T=4.0, x0=(1.0, 0.0, 0.1, 0.0), umax=2.0)  # unchanged


# -- solve: options -----------------------------------------------------------------------

#: Malformed or out-of-range values of each solve() option (every one must be refused).
BAD_OPTIONS: dict[str, list[object]] = {
    "method": ["", "Shooting", "newton", None, 1, ["shooting"], b"shooting"],
    "tol": [*NON_FINITE, 0.0, -1e-8, 0.1, 1.0, "1e-8", None, True, 1e-8 + 0j, [1e-8]],
    "max_iter": [0, -1, _HIGHEST["max_iter"] + 1, 2**31, 2.0, "3", True, None, np.float64(5)],
    "segments": [0, -2, _HIGHEST["segments"] + 1, 4.5, "4", False, math.nan],
    "output_points": [1, 0, -5, _HIGHEST["output_points"] + 1, 3.0, "201", True],
    "intervals": [0, -1, _HIGHEST["intervals"] + 1, 20.0, "20", True],
    "mesh_tol": [0.0, -1e-6, 0.1, *NON_FINITE, "1e-6", True],
    "continuation": ["yes", 1, 0, None, "False"],
    "verbose": ["no", 0, 1, None],
}


def _solve_options(draw: st.DrawFn, method: str) -> dict[str, object]:
    """Valid keyword arguments of solve() that keep a solve quick.

    The one place the fuzz tests build solve options: the time limit and an iteration limit
    always, small meshes for collocation, and tolerances from the tightest default to the
    loosest accepted.
    """
    options: dict[str, object] = {
        "tol": draw(st.sampled_from([1e-10, 1e-9, 1e-8, 1e-6])),
        "max_time": SOLVE_TIME_LIMIT,
    }
    if method in ("shooting", "hybrid"):
        options["max_iter"] = draw(st.integers(5, 60))
        options["continuation"] = draw(st.booleans())
        if draw(st.booleans()):
            options["output_points"] = draw(st.integers(2, 400))
        if draw(st.integers(0, 3)) == 0:
            options["segments"] = draw(st.integers(4, 24))
    if method in ("collocation", "hybrid"):
        options["intervals"] = draw(st.integers(20, 60))
    if method == "collocation" and draw(st.integers(0, 4)) == 0:
        options["mesh_tol"] = draw(st.sampled_from([1e-4, 1e-5]))
    return options


@st.composite
def _bad_solve_call(draw: st.DrawFn) -> tuple[dict[str, object], list[str]]:
    """solve() keyword arguments with at least one malformed option, and the bad names."""
    method = draw(st.sampled_from(METHODS))
    options = _solve_options(draw, method)
    options["method"] = method
    bad = draw(st.lists(st.sampled_from(sorted(BAD_OPTIONS)), min_size=1, max_size=3, unique=True))
    for name in bad:
        options[name] = draw(st.sampled_from(BAD_OPTIONS[name]))
    return options, bad


@PARSING
@given(_bad_solve_call())
def test_solve_refuses_bad_options_naming_them(case: tuple[dict[str, object], list[str]]) -> None:
    options, bad = case
    with pytest.raises(ValueError) as error:
        solve(Problem(), **options)  # type: ignore[arg-type]
    message = str(error.value)
    assert any(message.startswith(f"{name} {OPTION_RULES[name]}, got ") for name in bad), (
        message,
        bad,
    )


@PARSING
@given(st.sampled_from([j for j in JUNK if j is not None] + [{"T": 6.0}, Problem().to_core()]))
def test_solve_refuses_what_is_not_a_problem(problem: object) -> None:
    with pytest.raises(TypeError, match=r"^problem must be a Problem"):
        solve(problem)  # type: ignore[arg-type]


@PARSING
@given(st.sampled_from(METHODS[:1] + METHODS[2:]), st.sampled_from(LIMITS), st.data())
def test_limits_are_refused_by_the_methods_that_cannot_model_them(
    method: str, limit: str, data: st.DataObject
) -> None:
    problem = Problem(**{limit: data.draw(st.floats(1e-3, 1e3))})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=f"^method '{method}' does not"):
        solve(problem, method=method, max_iter=1)


# -- solve: outcomes ----------------------------------------------------------------------


@st.composite
def _quick_problem(draw: st.DrawFn) -> Problem:
    """A problem from the box where every method solves in well under a second.

    Horizons start at 2 s, as in test_range.py: below, the target is at or past the edge
    of reachability, where Ipopt may spend its 3000 iterations (tens of seconds) before it
    reports failure, and solve() has no time or Ipopt iteration limit yet (issue 6, item 5).
    """
    uniform = st.floats
    return Problem(
        alpha=draw(uniform(0.5, 1.0)),
        beta=draw(uniform(5.0, 15.0)),
        T=draw(uniform(2.0, 15.0)),
        x0=(draw(uniform(-2, 2)), draw(uniform(-0.5, 0.5)), draw(uniform(-0.3, 0.3)), 0.0),
        xf=(draw(uniform(-1, 1)), 0.0, 0.0, 0.0),
        Q=draw(st.lists(uniform(0.1, 10.0), min_size=4, max_size=4)),
        R=draw(uniform(0.1, 10.0)),
    )


#: Extremes of double precision, per parameter. alpha or beta = 1e8 are left out: their
#: linearised modes need the 20000-segment cap, and each Newton iteration then integrates
#: 20000 segments (measured 27 s for 60 iterations), which only a time limit can bound.
EXTREMES: dict[str, list[float]] = {
    "alpha": [1e-300, 1e-8, 1e300],
    "beta": [1e-300, 1e-8, 1e300],
    "T": [1e-300, 1e-12, 1e-3, 0.05, 60.0],
    "x0": [-1e300, -1e8, 1e-300, 1e8, 1e300],
    "xf": [-1e300, -1e8, 1e-300, 1e8, 1e300],
    "Q": [1e-300, 1e-8, 1e8, 1e300],
    "R": [1e-300, 1e-8, 1e8, 1e300],
}


@st.composite
def _extreme_problem(draw: st.DrawFn) -> Problem:
    """A valid problem with one parameter at an extreme of double precision."""
    name = draw(st.sampled_from(sorted(EXTREMES)))
    value: object = draw(st.sampled_from(EXTREMES[name]))
    if name in ("x0", "xf"):
        vector = [2.0, 0.0, 0.0, 0.0] if name == "x0" else [0.0] * 4
        vector[draw(st.integers(0, 3))] = value  # type: ignore[assignment]
        value = vector
    return Problem(**{name: value})  # type: ignore[arg-type]


def _size(solution: Solution) -> float:
    return max(1.0, float(np.abs(solution.x).max()), float(np.abs(solution.costate).max()))


def _running(problem: Problem, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.sum(problem.Q[:, None] * (x - problem.xf[:, None]) ** 2, axis=0) + problem.R * u**2


def _simpson(t: np.ndarray, y: np.ndarray) -> float:
    """Composite Simpson rule on a uniform grid (trapezoid on a last odd interval)."""
    if t.size < 3:
        return float(0.5 * (y[0] + y[-1]) * (t[-1] - t[0]))
    if t.size % 2 == 0:
        last = 0.5 * (y[-1] + y[-2]) * (t[-1] - t[-2])
        return _simpson(t[:-1], y[:-1]) + float(last)
    h = (t[-1] - t[0]) / (t.size - 1)
    return float(h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))


def _recomputed_cost(solution: Solution) -> float:
    """The cost of the returned trajectory, computed here rather than by the solver.

    Shooting and hybrid: the composite Simpson rule on 401 points of the dense output
    (error O(h^4), below 1e-6 relative on this box). Collocation: the scheme's Simpson rule
    per interval with the interval midpoints kept in the core result, i.e. the exact
    objective of the transcription. Agreement to 1e-2 relative (or 1e-8 absolute for an
    optimum that costs nearly nothing) only fails for the cost of another trajectory.
    """
    problem = solution.problem
    if solution.method == "collocation":
        core = solution._result.collocation  # the midpoints are not in the public Solution
        mid = _running(problem, np.asarray(core.x_mid).T, np.asarray(core.u_mid))
        ends = _running(problem, solution.x, solution.u)
        h = np.diff(solution.t)
        return float(np.sum(h / 6.0 * (ends[:-1] + 4.0 * mid + ends[1:])))
    # From the dense output (exact at any time, whatever output_points was): u = -lambda4/(2R).
    t = np.linspace(0.0, problem.T, 401)
    z = solution(t)
    return _simpson(t, _running(problem, z[:4], -z[7] / (2.0 * problem.R)))


def _check_outcome(solution: Solution, problem: Problem, method: str) -> None:
    """Case (a) or (b) of the module notes; never a converged answer that is wrong."""
    document = solution.to_dict()
    json.dumps(document, allow_nan=False)  # always valid JSON
    assert solution.problem == problem and solution.method == method
    if not solution.converged:
        assert solution.status != "converged"
        assert solution.message
        if method != "collocation":  # no trajectory, and numbers that cannot be mistaken
            assert np.all(np.isnan(solution.z0)) and math.isnan(solution.cost)
            assert solution.t.size == 0
            with pytest.raises(ValueError, match="no trajectory"):
                solution([0.0])
        return
    assert solution.status == "converged"
    t, x = solution.t, solution.x
    assert t[0] == 0.0 and t[-1] == problem.T and np.all(np.diff(t) > 0)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(solution.costate))
    size = _size(solution)
    if method == "collocation":
        # Ipopt's tol 1e-10..1e-6 bounds the constraint violation, x(0) - x0 and x(T) - xf
        # included; 1e-5 relative is loose for that and far below any wrong answer.
        atol = 1e-5 * size
        assert solution.max_defect is not None and solution.max_defect <= atol
        # H is only constant up to the scheme's O(h^2) (linear costate) error on meshes of
        # 20..60 intervals: measured spreads up to 2e-3 of |lambda| |f| on this box.
        assert solution.hamiltonian_spread <= 5e-2 * size * size
    else:
        # The final integration runs at tol / 100, relative to max(|z|, 1); measured
        # residuals and spreads are below 1e-8 relative on this box even at tol = 1e-6.
        atol = max(1e-6, 1e3 * solution.tol) * size
        assert solution.boundary_residual <= atol
        assert solution.hamiltonian_spread <= atol * size
        assert np.array_equal(x[:, 0], problem.x0)  # node 0 holds x0 exactly
    np.testing.assert_allclose(x[:, 0], problem.x0, rtol=0, atol=atol)
    np.testing.assert_allclose(x[:, -1], problem.xf, rtol=0, atol=atol)
    assert solution.cost == pytest.approx(_recomputed_cost(solution), rel=1e-2, abs=1e-8)
    # The dense output agrees with the grid at the grid's own points.
    probe = t[:: max(1, t.size // 7)]
    dense = solution(probe)
    np.testing.assert_allclose(dense[:4], x[:, :: max(1, t.size // 7)], rtol=0, atol=atol)


@SOLVES
@given(
    _quick_problem(),
    st.sampled_from(["shooting"] * 4 + ["hybrid"] * 2 + ["collocation"] * 2),
    st.data(),
)
def test_solves_in_the_quick_box_converge_correctly_or_say_they_failed(
    problem: Problem, method: str, data: st.DataObject
) -> None:
    options = _solve_options(data.draw, method)
    solution = solve(problem, method=method, **options)  # type: ignore[arg-type]
    _check_outcome(solution, problem, method)


@SOLVES
@given(_extreme_problem(), st.data())
def test_extreme_problems_by_shooting_converge_correctly_or_say_they_failed(
    problem: Problem, data: st.DataObject
) -> None:
    options = _solve_options(data.draw, "shooting")
    options["max_iter"] = data.draw(st.integers(1, 8))  # extreme problems fail slowly
    solution = solve(problem, method="shooting", **options)  # type: ignore[arg-type]
    _check_outcome(solution, problem, "shooting")


@SOLVES
@given(_extreme_problem(), st.booleans(), st.integers(10, 40), st.integers(1, 50))
def test_extreme_problems_by_collocation_converge_correctly_or_say_they_failed(
    problem: Problem, hybrid: bool, intervals: int, ipopt_iterations: int
) -> None:
    # Through _core, whose CollocationOptions has Ipopt's iteration limit (solve() keeps
    # Ipopt's 3000, which extreme problems can use up in tens of seconds).
    collocation = _bounded(_core.CollocationOptions())
    collocation.intervals = intervals
    collocation.max_iter = ipopt_iterations
    core = problem.to_core()
    if hybrid:
        shooting = _bounded(_core.ShootingOptions())  # its limit bounds the whole call
        shooting.max_iter = 8
        result = _core.solve_hybrid(core, shooting, collocation).solution
        _check_core_result(result, core, shooting.tol)
    else:
        _check_core_result(_core.solve_collocation(core, collocation), core, collocation.tol)


# -- Solution.__call__ --------------------------------------------------------------------


@functools.cache
def _solved(method: str) -> Solution:
    return solve(Problem(T=4.0, x0=(1.0, 0.0, 0.1, 0.0)), method=method, intervals=40)


BAD_TIMES: list[object] = [
    *NON_FINITE,
    -1e-12,
    -1.0,
    4.0 + 1e-9,
    1e300,
    [0.0, 5.0],
    np.array([[0.0, 1.0], [2.0, math.nan]]),
    [0.0, True],
    *[junk for junk in JUNK if not (isinstance(junk, list) and junk == [[[]]])],  # [[[]]]: no times
]


@example("shooting", 2.2250738585072014e-311)  # found: CVODES failed on this span
@PARSING
@given(
    st.sampled_from(METHODS),
    st.one_of(
        st.floats(0.0, 4.0),
        st.lists(st.floats(0.0, 4.0), max_size=6),
        st.integers(0, 4),
        st.builds(np.array, st.lists(st.floats(0.0, 4.0), min_size=6, max_size=6)).map(
            lambda a: a.reshape(2, 3)
        ),
    ),
)
def test_dense_output_at_valid_times(method: str, times: object) -> None:
    solution = _solved(method)
    values = solution(times)  # type: ignore[arg-type]
    assert values.shape == (8, *np.shape(times))
    assert np.all(np.isfinite(values))


@PARSING
@given(st.sampled_from(METHODS), st.sampled_from(BAD_TIMES))
def test_dense_output_refuses_bad_times(method: str, times: object) -> None:
    with pytest.raises(ValueError, match=r"^t must be real, finite and in \[0, T\]"):
        _solved(method)(times)  # type: ignore[arg-type]


# -- solve_many ---------------------------------------------------------------------------


@st.composite
def _batch_call(draw: st.DrawFn) -> tuple[object, dict[str, object], str | None]:
    """Arguments of solve_many and the start of the error message expected (None: valid)."""
    problems: list[object] = [
        Problem(T=3.0 + i, x0=(draw(st.floats(-1.5, 1.5)), 0.0, 0.0, 0.0)) for i in range(2)
    ]
    kwargs: dict[str, object] = {"progress": False, "max_iter": 30}
    error = None
    fault = draw(
        st.sampled_from(
            [
                "none",
                "none",
                "element",
                "iterable",
                "workers",
                "chunk",
                "warm",
                "progress",
                "option",
                "unknown",
                "method",
            ]
        )
    )
    if fault == "element":
        problems.insert(1, draw(st.sampled_from([*JUNK, Problem().to_core()])))
        error = "problems[1] must be a Problem"
    elif fault == "iterable":
        problems = draw(st.sampled_from([5, 2.5, None, Problem()]))  # type: ignore[assignment]
        error = "problems must be an iterable of Problem"
    elif fault == "workers":
        kwargs["workers"] = draw(st.sampled_from([0, -1, 1.5, "2", True]))
        error = "workers must be"
    elif fault == "chunk":
        kwargs["chunk_size"] = draw(st.sampled_from([0, -3, 2.0, "4", None, True]))
        error = "chunk_size must be"
    elif fault == "warm":
        kwargs["warm_start"] = draw(st.sampled_from([1, "yes", None]))
        error = "warm_start must be"
    elif fault == "progress":
        kwargs["progress"] = draw(st.sampled_from([1, "no", None]))
        error = "progress must be"
    elif fault == "option":
        name = draw(st.sampled_from(["tol", "max_iter", "segments", "continuation"]))
        kwargs[name] = draw(st.sampled_from(BAD_OPTIONS[name]))
        error = f"{name} must be"
    elif fault == "unknown":
        kwargs[draw(st.sampled_from(["max_time_s", "tolerance", "x0"]))] = 1.0
        error = "unexpected keyword"
    elif fault == "method":
        kwargs["method"] = draw(st.sampled_from(BAD_OPTIONS["method"]))
        error = "method must be"
    else:
        kwargs["method"] = draw(st.sampled_from(["shooting", "shooting", "hybrid"]))
        kwargs["workers"] = draw(st.integers(1, 3))
        kwargs["chunk_size"] = draw(st.integers(1, 3))
        kwargs["warm_start"] = draw(st.booleans())
    return problems, kwargs, error


@_settings(60, slow=True)
@given(_batch_call())
def test_solve_many_validates_every_input(
    case: tuple[object, dict[str, object], str | None],
) -> None:
    problems, kwargs, error = case
    if error is not None:
        with pytest.raises((TypeError, ValueError)) as raised:
            solve_many(problems, **kwargs)  # type: ignore[arg-type]
        assert error in str(raised.value), (str(raised.value), error)
        return
    solutions = solve_many(problems, **kwargs)  # type: ignore[arg-type]
    assert [s.problem for s in solutions] == problems
    for solution, problem in zip(solutions, problems):
        assert isinstance(problem, Problem)
        _check_outcome(solution, problem, solution.method)


# -- the CLI ------------------------------------------------------------------------------

#: Values of each flag of ``solve``: valid ones (cheap to solve) and malformed ones.
_FLOAT_JUNK = ["abc", "", "1,2", "nan", "inf", "-inf", "1e999", "0x10", " ", "\u22121", "--"]
CLI_VALUES: dict[str, tuple[list[str], list[str]]] = {
    "--alpha": (["0.7143", "0.5", "1"], ["0", "-1", *_FLOAT_JUNK]),
    "--beta": (["9.81", "5", "12.5"], ["0", "-9.81", *_FLOAT_JUNK]),
    "--T": (["2", "4.5", "6", "10"], ["0", "-1", "1e5", "10000.5", *_FLOAT_JUNK]),
    "--R": (["1", "0.3", "4"], ["0", "-1", *_FLOAT_JUNK]),
    "--x0": (
        ["2,0,0,0", "-1.5,0.4,0.1,-0.2", "1,0,0.1,0", "0.5,-0.25,0,0"],
        ["1,2,3", "1,2,3,4,5", "1,,3,4", "a,b,c,d", "1,nan,0,0", "", "1;2;3;4"],
    ),
    "--xf": (["0,0,0,0", "0.5,0,0,0", "-0.5,0,0,0"], ["0,0,0", "0,0,0,inf", "x"]),
    "--Q": (["1", "2,1,1,0.5", "0.5"], ["0", "-1", "1,0,1,1", "1,1", "x", "1,1,1,nan"]),
    "--umax": (["5", "20"], ["0", "-1", "nan", "x"]),
    "--theta-max": (["1", "0.5"], ["0", "-0.1", "inf"]),
    "--r-max": (["3", "10"], ["0", "-2", "x"]),
    "--method": (["shooting", "shooting", "hybrid", "collocation"], ["foo", "", "SHOOTING"]),
    "--tol": (["1e-10", "1e-8", "1e-6"], ["0", "1", "-1e-9", "tight", "nan"]),
    "--max-iter": (["10", "40", "100"], ["0", "-1", "2.5", "ten", "100001", "1e3"]),
    "--segments": (["6", "12"], ["0", "-3", "x", "20001", "2.0"]),
    "--intervals": (["20", "40"], ["0", "-1", "x", "200001", "1.5"]),
    "--mesh-tol": (["1e-4"], ["0", "-1e-6", "0.5", "abc", "nan"]),
    "--output-points": (["2", "101"], ["1", "0", "x", "10000001"]),
}
#: Field name(s) an error about each flag may give (the flag itself, or the field).
CLI_FIELD = {flag: flag.lstrip("-").replace("-", "_") for flag in CLI_VALUES}
PROBLEM_FLAGS = ["--alpha", "--beta", "--T", "--R", "--x0", "--xf", "--Q"]


@st.composite
def _solve_argv(draw: st.DrawFn, folder: str) -> tuple[list[str], set[str]]:
    """Arguments of ``ballbeam-cpp solve`` and the names any error must mention."""
    argv = ["solve"]
    invalid: set[str] = set()
    flags = draw(st.lists(st.sampled_from(sorted(CLI_VALUES)), unique=True, max_size=6))
    chosen: dict[str, str] = {}
    for flag in flags:
        good, bad = CLI_VALUES[flag]
        if draw(st.integers(0, 3)) == 0:
            value = draw(st.sampled_from(bad))
            invalid.add(flag)
        else:
            value = draw(st.sampled_from(good))
        chosen[flag] = value
        argv += [flag, value] if draw(st.booleans()) else [f"{flag}={value}"]
    method = chosen.get("--method", "shooting")
    limits = {"--umax", "--theta-max", "--r-max"} & set(chosen)
    if limits and method != "collocation":  # only collocation models the limits
        invalid |= {"--method", *limits}
    if "--mesh-tol" in chosen and method != "collocation":
        invalid |= {"--mesh-tol", "--method"}
    extra = draw(st.sampled_from(["", "", "--json", "--no-continuation", "output", "junk"]))
    if extra == "output":
        name = draw(st.sampled_from(["r.json", "r.csv", "r.npz", "r.txt", "nowhere/r.json"]))
        argv += ["--output", str(Path(folder) / name)]
        if name in ("r.txt", "nowhere/r.json"):
            invalid.add("--output")
    elif extra == "junk":
        token = draw(st.sampled_from(["--bogus", "--tole", "extra", "--T", "--x0", "-x"]))
        argv.append(token)
        invalid.add(token)
    elif extra:
        argv.append(extra)
    # Shooting problems this cheap converge in milliseconds; limit the rest anyway.
    if "--max-iter" not in chosen:
        argv += ["--max-iter", "30"]
    if method in ("collocation", "hybrid") and "--intervals" not in chosen:
        argv += ["--intervals", "30"]
    return argv, invalid


def _run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _mentions(message: str, names: set[str]) -> bool:
    spelled = set()
    for name in names:
        spelled |= {name, name.lstrip("-"), CLI_FIELD.get(name, name)}
    return any(word and word in message for word in spelled)


@CLI
@given(st.data())
def test_cli_solve_exits_0_1_or_2_with_a_message_naming_the_field(data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as folder:
        argv, invalid = data.draw(_solve_argv(folder))
        code, out, err = _run_cli(argv)
    assert "Traceback" not in err
    if invalid:
        assert code == 2, (argv, out, err)
        assert out == ""
        assert "error:" in err
        assert _mentions(err, invalid), (argv, err)
        return
    assert code in (0, 1), (argv, err)
    assert out
    if "--json" in argv:
        document = json.loads(out)
        assert document["converged"] is (code == 0)
    else:
        status = "converged" if code == 0 else None
        first = out.splitlines()[0].split()
        assert first[0] == "status" and (status is None or first[1] == status), out


#: Other commands, always with one mistake found before any work (so they stay instant).
@st.composite
def _other_argv(draw: st.DrawFn) -> list[str]:
    command = draw(st.sampled_from(["compare", "animate", "sweep", "frobnicate", ""]))
    argv = [command] if command else []
    flag = draw(st.sampled_from(PROBLEM_FLAGS))
    argv += [flag, draw(st.sampled_from(CLI_VALUES[flag][1]))]
    if command == "compare":
        argv += ["--controller", draw(st.sampled_from(["lqr", "nope", "m:f"]))]
    elif command == "animate":
        argv += ["--output", draw(st.sampled_from(["a.gif", "a.png"]))]
    elif command == "sweep":
        argv += ["--vary", draw(st.sampled_from(["T=2:6:3", "x0_9=1,2", "T", "T=a:b:c"]))]
        argv += ["--output", "s.csv"]
    return argv


@_settings(60)
@given(_other_argv())
def test_cli_other_commands_refuse_mistakes_without_a_traceback(argv: list[str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        here = os.getcwd()
        os.chdir(folder)
        try:
            code, out, err = _run_cli(argv)
        finally:
            os.chdir(here)
        assert list(Path(folder).iterdir()) == []  # nothing written
    assert code == 2, (argv, out, err)
    assert "Traceback" not in err and "error:" in err


# -- _core entry points -------------------------------------------------------------------


def _set(options: object, name: str, value: object) -> None:
    """Set a field of a _core options object, if it takes the value.

    pybind11 refuses a value of the wrong type (TypeError) and the ``initial_nodes`` setter
    one of the wrong shape (ValueError): raising is what the core must do with them.
    """
    with contextlib.suppress(TypeError, ValueError):
        setattr(options, name, value)


SHOOTING_FIELDS: dict[str, list[object]] = {
    "tol": [1e-10, 1e-6, 1e-2, 0.0, -1.0, 0.1, math.nan, math.inf, "x"],
    "max_iter": [1, 5, 30, 0, -1, 100_001, 2**31, 2.5],
    "segments": [0, 3, 8, -1, 20_001, 2**40],
    # max_steps = 10 (the least accepted) is valid but makes every integration fail: the
    # solver then refines to 560 segments and runs the continuation, 25 s to report failure.
    "max_steps": [500, 2**62, 9, 0, -1],
    "output_points": [0, 2, 50, 1, -1, 10_000_001],
    "continuation": [True, False],
    "max_continuation_steps": [1, 5, 10**9, 0, -5],
    "jacobian_tol": [1e-4, 1e-12, 1.0, 0.0, -1.0, 2.0, math.nan, math.inf],
    "verbose": [False],
    "lmm": [_core.Lmm.adams, _core.Lmm.bdf, 1],
    "corrector": [_core.Corrector.newton, _core.Corrector.fixed_point, "newton"],
    "initial_nodes": [
        np.zeros((0, 8)),
        np.tile([2.0, 0, 0, 0, 8.5, 7.0, -22.5, -4.0], (4, 1)),
        np.zeros((1, 8)),
        np.full((3, 8), math.nan),
        np.full((3, 8), 1e300),
        np.zeros((3, 7)),
        np.zeros(8),
        np.zeros((2, 2, 8)),
        "nodes",
        np.zeros((20_001, 8)),
    ],
}
COLLOCATION_FIELDS: dict[str, list[object]] = {
    "intervals": [0, 1, 2, 15, 40, -1, 200_001],
    "tol": [1e-10, 1e-6, 1e-2, 0.0, -1e-8, 1.0, math.nan],
    "max_iter": [0, 1, 20, 3000, -1, 100_001],
    "print_level": [0, -1, 13],
    "linear_solver": ["mumps", "", "garbage", "ma27", "MUMPS"],
    "mesh_tol": [0.0, 1e-3, 1e-5, -1.0, math.inf, math.nan],
    "max_mesh_iterations": [0, 2, 100, -1, 101],
}


@st.composite
def _options(
    draw: st.DrawFn, kind: Callable[[], object], fields: dict[str, list[object]]
) -> object:
    options = kind()
    for name in draw(st.lists(st.sampled_from(sorted(fields)), unique=True, max_size=4)):
        _set(options, name, draw(st.sampled_from(fields[name])))
    return options


def _bounded(options: Any) -> Any:
    """``options`` (of ``_core``) with the fuzz tests' time limit, for the calls they make."""
    options.max_time = SOLVE_TIME_LIMIT
    return options


def _check_core_result(result: Any, problem: _core.Problem, tol: float) -> None:
    """A result of the core: converged and right, or failed with NaN (shooting) numbers."""
    x0 = np.asarray(problem.x0)
    if not result.converged:
        assert result.status != _core.Status.converged and result.message
        if isinstance(result, _core.ShootingResult):
            assert np.all(np.isnan(result.z0)) and math.isnan(result.cost)
        return
    z0 = np.asarray(result.z0)
    assert np.all(np.isfinite(z0)) and math.isfinite(result.cost) and result.cost >= 0
    if isinstance(result, _core.ShootingResult):
        assert np.array_equal(z0[:4], x0)
        # The core's own a posteriori bound (shooting.cpp): sqrt(tol) relative to |z|,
        # on the defects of an integration independent of the Newton iteration.
        size = max(1.0, float(np.abs(result.z).max()))
        bound = math.sqrt(tol) * size
        assert result.boundary_residual <= bound
        np.testing.assert_allclose(result.z[-1, :4], problem.xf, rtol=0, atol=bound)
    else:
        # Ipopt's acceptable level (mapped to converged) allows constraint violations up to
        # its acceptable_constr_viol_tol, 1e-2; x(0) = x0 and x(T) = xf are constraints.
        assert result.max_defect <= 1e-2
        np.testing.assert_allclose(result.x[0], x0, rtol=0, atol=1e-2)
        np.testing.assert_allclose(result.x[-1], problem.xf, rtol=0, atol=1e-2)


_CORE_PROBLEM = Problem(T=3.0, x0=(1.0, 0.0, 0.0, 0.0)).to_core()


@_settings(80, slow=True)
@given(_options(_core.ShootingOptions, SHOOTING_FIELDS))
def test_core_solve_shooting_raises_or_returns_an_honest_result(options: Any) -> None:
    if 30 < options.max_iter <= 100_000:  # valid but long; the others are what is fuzzed
        options.max_iter = 30
    try:
        result = _core.solve_shooting(_CORE_PROBLEM, _bounded(options))
    except ValueError as error:
        assert str(error).split(" ")[0] in SHOOTING_FIELDS, str(error)
        return
    _check_core_result(result, _CORE_PROBLEM, options.tol)


#: The core problem's limits (collocation options until issue 11 made them the problem's).
LIMIT_FIELDS: dict[str, list[object]] = {
    "umax": [None, 0.5, 50.0, 0.0, -1.0, math.nan, math.inf],
    "theta_max": [None, 0.05, 1.0, 0.0, math.inf],
    "r_max": [None, 1.0, 5.0, -3.0, math.nan],
}


@_settings(60, slow=True)
@given(
    _options(_core.CollocationOptions, COLLOCATION_FIELDS),
    st.booleans(),
    st.one_of(
        st.just({}),
        st.fixed_dictionaries({name: st.sampled_from(v) for name, v in LIMIT_FIELDS.items()}),
    ),
)
def test_core_solve_collocation_and_hybrid_raise_or_return_an_honest_result(
    options: Any, hybrid: bool, limits: dict[str, Any]
) -> None:
    base = _CORE_PROBLEM
    try:
        problem = _core.Problem(
            base.alpha, base.beta, base.T, base.x0, base.xf, base.Q, base.R, **limits
        )
        if hybrid:
            shooting = _bounded(_core.ShootingOptions())
            shooting.max_iter = 30
            result = _core.solve_hybrid(problem, shooting, options)
        else:
            result = _core.solve_collocation(problem, _bounded(options))
    except ValueError as error:
        first = str(error).split(" ")[0]
        refused = hybrid and str(error).startswith("method 'hybrid' does not")
        assert first in COLLOCATION_FIELDS or first in LIMIT_FIELDS or refused, str(error)
        return
    if hybrid:
        _check_core_result(result.solution, problem, shooting.tol)
    else:
        _check_core_result(result, problem, options.tol)


CORE_ARGUMENTS: list[object] = [
    0.7,
    np.float32(2.0),
    3,
    math.nan,
    math.inf,
    -1.0,
    0.0,
    1e300,
    "1",
    None,
    np.zeros(4),
    np.ones(4),
    np.zeros(3),
    np.zeros((4, 1)),
    np.zeros((2, 4)),
    [1.0, 2.0, 3.0, 4.0],
    np.array(["a"] * 4),
]


@PARSING
@given(st.lists(st.sampled_from(CORE_ARGUMENTS), min_size=7, max_size=7))
def test_core_problem_raises_for_bad_arguments(arguments: list[object]) -> None:
    try:
        problem = _core.Problem(*arguments)
    except (TypeError, ValueError):
        return
    for value in (problem.alpha, problem.beta, problem.T, problem.R):
        assert math.isfinite(value) and value > 0
    assert np.all(np.isfinite(problem.x0)) and np.all(np.asarray(problem.Q) > 0)
    z = np.concatenate([problem.x0, np.zeros(4)])
    assert np.shape(_core.hamiltonian_rhs(problem, z)) == (8,)  # may overflow, never crash
    for bad in (np.zeros(7), np.zeros(9), np.zeros((8, 2))):
        with pytest.raises((TypeError, ValueError)):
            _core.hamiltonian_rhs(problem, bad)


SIMULATION_FIELDS: dict[str, list[object]] = {
    "rtol": [1e-8, 1e-4, 0.0, 1.0, -1e-6, math.nan],
    "atol": [1e-10, 0.0, -1.0, math.inf],
    "output_points": [0, 2, 51, 1, -1],
    "max_steps": [1, 50, 100_000, 0, -10],
    "divergence_bound": [1e3, 1.0, 0.0, -1.0, math.nan],
    "umax": [None, 1.0, 0.0, -1.0, math.inf],
}


@_settings(60)
@given(
    _options(_core.SimulationOptions, SIMULATION_FIELDS),
    st.sampled_from(["linear", "open_loop", "callable", "bad_table", "not_callable"]),
)
def test_core_simulate_raises_or_reports_a_status(options: Any, controller_kind: str) -> None:
    problem = _CORE_PROBLEM
    error: type[Exception] = ValueError
    if controller_kind == "linear":
        controller: object = _core.linear_feedback(np.array([1.0, 1.5, 6.0, 2.0]), np.zeros(4))
    elif controller_kind == "open_loop":
        controller = _core.open_loop(np.linspace(0, 3, 7), np.zeros(7))
    elif controller_kind == "callable":
        controller = lambda t, x: -float(x[0])  # noqa: E731
    elif controller_kind == "bad_table":
        with pytest.raises(ValueError, match=r"^t must be strictly increasing"):
            _core.open_loop(np.array([0.0, 2.0, 1.0]), np.zeros(3))
        return
    else:
        controller = 3.0
        error = TypeError
    try:
        result = _core.simulate(problem, controller, options)
    except error:
        return
    assert controller_kind != "not_callable"
    assert result.status in list(_core.SimulationStatus.__members__.values())
    assert len(result.t) == len(result.u) and np.asarray(result.x).shape == (len(result.t), 4)
    if result.completed:
        assert np.all(np.isfinite(result.x)) and math.isfinite(result.cost)
