"""Pickling of solutions (to send them back from worker processes) and of the core's results.

A round trip must preserve everything bit for bit: every field of the C++ result, every
property of :class:`Solution` and its dense output, which is deterministic (the same nodes
and integrator settings integrate to the same numbers; the collocation interpolant is
arithmetic on the same arrays). So every comparison here is exact, with no tolerance, but
those of the dense output and derived values of pickles written by an earlier build
(data/pickles_v0.pkl) with what that build recorded (see DERIVED_RTOL).
"""

from __future__ import annotations

import pickle
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from data.write_pickles_v0 import fields, solution_fields

from ballbeam_cpp import Problem, Solution, _core, solve, solve_many

METHODS = ("shooting", "collocation", "hybrid")


def round_trip(value: Any) -> Any:
    # The highest protocol is what Dask's (cloud)pickle uses between processes.
    return pickle.loads(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))


def assert_same_bits(a: Any, b: Any) -> None:
    """Equal type and value, with floats and arrays compared by their bytes (NaNs too)."""
    assert type(a) is type(b)
    if isinstance(a, np.ndarray):
        assert (a.dtype, a.shape) == (b.dtype, b.shape)
        assert a.tobytes() == b.tobytes()
    elif isinstance(a, float):
        assert struct.pack("<d", a) == struct.pack("<d", b)
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same_bits(x, y)
    elif isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same_bits(a[key], b[key])
    else:
        assert a == b


ARRAYS = ("z0", "costate0", "t", "x", "costate", "u", "hamiltonian", "node_times")
SCALARS = (
    "method",
    "tol",
    "problem",
    "start",
    "converged",
    "status",
    "message",
    "cost",
    "boundary_residual",
    "hamiltonian_spread",
    "iterations",
    "continuation_steps",
    "segments",
    "solve_time_s",
    "stats",
    "intervals",
    "max_defect",
    "ipopt_iterations",
    "ipopt_status",
    "limits",
)


#: The Solution fields of shooting's diagnostics, None for collocation.
SHOOTING_ONLY = ("segments", "node_times", "boundary_residual", "continuation_steps")


def assert_same_solution(original: Solution, copy: Solution) -> None:
    assert type(copy) is Solution
    # The core result, field by field: its state is a dict of all of them.
    assert_same_bits(original._result.__getstate__(), copy._result.__getstate__())
    for name in ARRAYS:
        assert_same_bits(getattr(original, name), getattr(copy, name))
        if getattr(copy, name) is not None:  # node_times of collocation
            assert not getattr(copy, name).flags.writeable
    for name in SCALARS:
        assert_same_bits(getattr(original, name), getattr(copy, name))
    assert copy.to_dict() == original.to_dict()
    assert repr(copy) == repr(original)


@pytest.fixture(scope="module", params=METHODS)
def solution(request: pytest.FixtureRequest) -> Solution:
    return solve(Problem(), method=request.param)


def test_round_trip_preserves_everything(solution: Solution) -> None:
    assert solution.converged
    assert_same_solution(solution, round_trip(solution))


def test_round_trip_preserves_the_dense_output(solution: Solution) -> None:
    copy = round_trip(solution)
    rng = np.random.default_rng(20240611)
    T = solution.problem.T
    # Arbitrary times, unsorted, plus the ends and the nodes (segment and interval edges).
    edges = solution.t if solution.node_times is None else solution.node_times
    times = np.concatenate((rng.uniform(0.0, T, 200), [0.0, T], edges))
    assert np.array_equal(copy(times), solution(times))
    assert np.array_equal(copy(1.2345), solution(1.2345))
    grid = times[:200].reshape(10, 20)
    assert np.array_equal(copy(grid), solution(grid))


def test_a_copy_pickles_again(solution: Solution) -> None:
    assert_same_solution(solution, round_trip(round_trip(solution)))


# Failed solves of each method, all quick: shooting stopped after one Newton iteration; a
# collocation whose bound |r| <= 1 excludes x0 (r = 2), which Ipopt reports infeasible; the
# hybrid on a horizon too short for the ball to come to rest, again with one iteration.
FAILURES = {
    "shooting": (Problem(), {"max_iter": 1, "continuation": False, "segments": 4}),
    "collocation": (Problem(r_max=1.0), {"intervals": 20}),
    "hybrid": (Problem(T=1.0), {"max_iter": 1, "continuation": False}),
}


@pytest.mark.parametrize("method", METHODS)
def test_a_failed_solve_round_trips(method: str) -> None:
    problem, options = FAILURES[method]
    failed = solve(problem, method=method, **options)
    assert not failed.converged
    copy = round_trip(failed)
    assert_same_solution(failed, copy)
    if failed.t.size == 0:  # shooting and hybrid keep no trajectory (and NaN numbers)
        assert np.isnan(copy.cost)
        with pytest.raises(ValueError, match="no trajectory") as expected:
            failed([0.5])
        with pytest.raises(ValueError, match="no trajectory") as got:
            copy([0.5])
        assert str(got.value) == str(expected.value)
    else:
        times = np.linspace(0.0, problem.T, 37)
        assert np.array_equal(copy(times), failed(times))


def test_start_set_after_the_solve_is_kept() -> None:
    # solve_many marks each solution's start after solving it; which of the two is solved
    # first (cold) and which warm-starts from it is the batch's deterministic order.
    solutions = solve_many([Problem(), Problem(x0=(1.9, 0.0, 0.0, 0.0))], workers=1)
    assert sorted(s.start for s in solutions) == ["cold", "warm"]
    copies = round_trip(solutions)
    for original, copy in zip(solutions, copies):
        assert_same_solution(original, copy)


# -- the core's states ----------------------------------------------------------------------

# Written by the build of 92e7f10, whose states were positional tuples (format version 0):
# pickles of each pickled core type and of a Solution per method, the fields that build's
# properties read from them, and the core values' states (see data/write_pickles_v0.py).
V0 = pickle.loads((Path(__file__).parent / "data" / "pickles_v0.pkl").read_bytes())


def test_core_problem_round_trips() -> None:
    problem = Problem(alpha=0.5, T=3.25, x0=(1.0, -0.1, 0.2, 0.0), Q=(1.0, 2.0, 3.0, 4.0))
    core = problem.to_core()
    copy = round_trip(core)
    assert_same_bits(copy.__getstate__(), core.__getstate__())


def replaced(state: tuple[Any, ...], index: int, value: Any) -> tuple[Any, ...]:
    return (*state[:index], value, *state[index + 1 :])


@pytest.fixture(scope="module")
def states() -> dict[str, tuple[Any, ...]]:
    # The version-0 states of the paper's problem, its shooting solution and a collocation on
    # 20 intervals: the corruptions below test the checks of the version-0 reader.
    return {cls: V0["states"][cls] for cls in ("Problem", "ShootingResult", "CollocationResult")}


# (class, how to corrupt its version-0 state, a phrase the error message must contain)
CORRUPTIONS = [
    ("Problem", lambda s: s[:-1], "tuple of 7 fields, got 6"),
    ("Problem", lambda s: replaced(s, 0, -1.0), "alpha must be a finite number > 0"),
    ("Problem", lambda s: replaced(s, 3, np.zeros(3)), "'x0' must have 4 entries"),
    ("ShootingResult", lambda s: (1, 2, 3), "tuple of 17 fields, got 3"),
    ("ShootingResult", lambda s: (*s, None), "tuple of 17 fields, got 18"),
    ("ShootingResult", lambda s: replaced(s, 0, 10), "'status' must be in [0, 9], got 10"),
    ("ShootingResult", lambda s: replaced(s, 0, True), "'status' must be an int, got bool"),
    ("ShootingResult", lambda s: replaced(s, 1, b"converged"), "'message' must be a str"),
    ("ShootingResult", lambda s: replaced(s, 2, "paper"), "'problem' must be a tuple"),
    ("ShootingResult", lambda s: replaced(s, 4, "8.36"), "'cost' must be a float, got str"),
    ("ShootingResult", lambda s: replaced(s, 7, 2.5), "'iterations' must be an int"),
    ("ShootingResult", lambda s: replaced(s, 10, s[10][:-1]), "'stats' must be a tuple of 10"),
    ("ShootingResult", lambda s: replaced(s, 12, s[12][:, :7]), "'nodes' must have shape (n, 8)"),
    ("ShootingResult", lambda s: replaced(s, 12, s[12][0]), "'nodes' must be a 2-D float array"),
    ("ShootingResult", lambda s: replaced(s, 13, ["a", "b"]), "'t' must be a 1-D float array"),
    ("ShootingResult", lambda s: replaced(s, 12, s[12][:-1]), "'node_times' must have"),
    ("ShootingResult", lambda s: replaced(s, 15, s[15][1:]), "'hamiltonian' must have"),
    ("ShootingResult", lambda s: replaced(s, 16, replaced(s[16], 3, 2)), "'lmm' must be in"),
    ("ShootingResult", lambda s: replaced(s, 16, replaced(s[16], 5, 1)), "must be a bool"),
    ("CollocationResult", lambda s: s[:20], "tuple of 21 fields, got 20"),
    ("CollocationResult", lambda s: replaced(s, 8, s[8][1:]), "'x' must have 21 entries"),
    ("CollocationResult", lambda s: replaced(s, 10, s[10][1:]), "'t_mid' must have 20"),
    ("CollocationResult", lambda s: replaced(s, 19, [(20, 0.0, 0.0, 1)]), "'mesh_history' must"),
    ("CollocationResult", lambda s: replaced(s, 19, ((20, 0.0),)), "'mesh_history'[0] must"),
    ("CollocationResult", lambda s: replaced(s, 20, np.zeros(4)), "'z0' must have 8 entries"),
    ("HybridResult", lambda s: (s["ShootingResult"],), "tuple of 2 fields, got 1"),
    (
        "HybridResult",
        lambda s: (s["ShootingResult"], s["CollocationResult"][:3]),
        "HybridResult state 'collocation' must be a tuple of 21 fields",
    ),
]


@pytest.mark.parametrize(("cls", "corrupt", "phrase"), CORRUPTIONS)
def test_a_corrupt_state_raises_value_error(
    states: dict[str, tuple[Any, ...]], cls: str, corrupt: Any, phrase: str
) -> None:
    if cls == "HybridResult":
        state = corrupt(states)
    else:
        state = corrupt(states[cls])
    core_type = getattr(_core, cls)
    instance = core_type.__new__(core_type)
    with pytest.raises(ValueError) as error:
        instance.__setstate__(state)
    assert phrase in str(error.value)
    assert f"{cls} state" in str(error.value)


def test_the_reference_states_are_accepted(states: dict[str, tuple[Any, ...]]) -> None:
    # The fixture's states themselves restore, so the corruptions above are what fails.
    for cls, state in states.items():
        instance = getattr(_core, cls).__new__(getattr(_core, cls))
        instance.__setstate__(state)
        assert_same_bits(instance.__getstate__(), pickle.loads(V0["pickles"][cls]).__getstate__())
    hybrid = _core.HybridResult.__new__(_core.HybridResult)
    hybrid.__setstate__((states["ShootingResult"], states["CollocationResult"]))


# -- named, versioned states (format version 1) ---------------------------------------------


def named_state(cls: str) -> dict[str, Any]:
    """A fresh format-1 state of one of the core values in V0 (the paper's problem, ...)."""
    state: dict[str, Any] = pickle.loads(V0["pickles"][cls]).__getstate__()
    return state


def restore(cls: str, state: Any) -> Any:
    instance = getattr(_core, cls).__new__(getattr(_core, cls))
    instance.__setstate__(state)
    return instance


def test_a_state_is_a_dict_of_named_fields_with_a_version() -> None:
    problem = Problem(alpha=0.5, T=3.25, x0=(1.0, -0.1, 0.2, 0.0), Q=(1.0, 2.0, 3.0, 4.0))
    state = problem.to_core().__getstate__()
    fields = ["alpha", "beta", "T", "x0", "xf", "Q", "R", "limits", "final_conditions"]
    assert list(state) == ["__version__", *fields]
    assert (state["__version__"], state["alpha"], state["T"], state["R"]) == (4, 0.5, 3.25, 1.0)
    assert state["limits"] == {"umax": None, "theta_max": None, "r_max": None}
    ends = state["final_conditions"]
    assert list(ends) == ["free_mask", "S", "free_T", "time_weight"]
    assert (ends["free_mask"], ends["free_T"], ends["time_weight"]) == (0, False, 0.0)
    assert_same_bits(state["Q"], np.array([1.0, 2.0, 3.0, 4.0]))
    # Nested records are dicts of their fields, under the top-level version only.
    shooting = named_state("ShootingResult")
    assert list(shooting["problem"]) == list(state)[1:]
    assert list(shooting["stats"]) == list(pickle.loads(V0["pickles"]["ShootingResult"]).stats)
    assert list(named_state("HybridResult")) == ["__version__", "solution", "collocation"]
    history = named_state("CollocationResult refined")["mesh_history"]
    assert type(history) is tuple and len(history) == 4
    assert list(history[0]) == ["intervals", "error_estimate", "cost", "ipopt_iterations"]


def test_a_missing_field_takes_its_default() -> None:
    # As in a state written before the field was added: the default-constructed value's,
    # the paper's problem for a Problem.
    state = named_state("ShootingResult")
    for missing in ("solve_time_s", "message"):
        del state[missing]
    del state["stats"]["steps"]
    del state["problem"]["T"]
    del state["integrator"]["blowup"]
    restored = restore("ShootingResult", state)
    assert (restored.solve_time_s, restored.message, restored.stats["steps"]) == (0.0, "", 0)
    assert restored.problem.T == 6.0
    restored_state = restored.__getstate__()
    assert restored_state["integrator"]["blowup"] == 1e10
    for name, value in named_state("ShootingResult").items():
        if name not in ("solve_time_s", "message", "stats", "problem", "integrator"):
            assert_same_bits(restored_state[name], value)
    paper = restore("Problem", {"__version__": 1})
    assert_same_bits(paper.__getstate__(), _core.Problem().__getstate__())


def test_limits_round_trip_and_a_version_1_problem_has_none() -> None:
    limited = Problem(umax=1.5, r_max=3.0).to_core()
    copy = pickle.loads(pickle.dumps(limited))
    assert (copy.umax, copy.theta_max, copy.r_max) == (1.5, None, 3.0)
    # Version 1 (before the limits were the problem's) had no "limits": none are set.
    state = {k: v for k, v in limited.__getstate__().items() if k != "limits"}
    old = restore("Problem", {**state, "__version__": 1})
    assert (old.umax, old.theta_max, old.r_max) == (None, None, None)
    with pytest.raises(ValueError, match=r"'umax' must be a float, got str"):
        restore("Problem", {**state, "limits": {"umax": "1"}})


def test_final_conditions_round_trip_and_a_version_2_problem_has_fixed_ends() -> None:
    free = Problem(free_final=(2, 4), S=(0.0, 3.0, 0.0, 0.5), free_T=True, time_weight=2.0)
    copy = pickle.loads(pickle.dumps(free.to_core()))
    assert copy == free and (copy.free_final, copy.time_weight) == ((2, 4), 2.0)
    assert_same_bits(copy.S, np.array([0.0, 3.0, 0.0, 0.5]))
    # Version 2 (before the final conditions) had every end fixed and T fixed.
    state = {k: v for k, v in free.to_core().__getstate__().items() if k != "final_conditions"}
    old = restore("Problem", {**state, "__version__": 2})
    assert (old.free_final, old.free_T, old.time_weight) == ((), False, None)
    with pytest.raises(ValueError, match=r"S .* where component 1 is fixed"):
        ends = {"free_mask": 0, "S": np.array([1.0, 0.0, 0.0, 0.0]), "free_T": False}
        restore("Problem", {**state, "final_conditions": ends})


def replaced_field(state: dict[str, Any], *path: str, value: Any) -> dict[str, Any]:
    """A copy of a named state with the field at `path` (then nested fields) set to `value`."""
    inner = value if len(path) == 1 else replaced_field(state[path[0]], *path[1:], value=value)
    return {**state, path[0]: inner}


# (class, how to corrupt its named state, a phrase the error message must contain)
NAMED_CORRUPTIONS = [
    ("Problem", lambda s: [s], "Problem state must be a dict of named fields, got list"),
    ("Problem", lambda s: {**s, "gamma": 1.0}, "Problem state: unknown field 'gamma'"),
    ("Problem", lambda s: {**s, 2: 1.0}, "Problem state: unknown field 2"),
    ("Problem", lambda s: {k: v for k, v in s.items() if k != "__version__"}, "no '__version__'"),
    ("Problem", lambda s: {**s, "__version__": 5}, "'__version__' is 5, newer than the 4"),
    ("Problem", lambda s: {**s, "__version__": "1"}, "'__version__' must be an int, got str"),
    ("Problem", lambda s: {**s, "__version__": 0}, "'__version__' must be >= 1 in a dict"),
    ("Problem", lambda s: {**s, "alpha": -1.0}, "Problem state: alpha must be a finite number"),
    ("Problem", lambda s: {**s, "x0": np.zeros(3)}, "Problem state: 'x0' must have 4 entries"),
    ("ShootingResult", lambda s: {**s, "cost": "8.36"}, ": 'cost' must be a float, got str"),
    ("ShootingResult", lambda s: {**s, "status": 10}, ": 'status' must be in [0, 9], got 10"),
    ("ShootingResult", lambda s: {**s, "z": s["z"][1:]}, ": 'z' must have 13 entries"),
    (
        "ShootingResult",
        lambda s: replaced_field(s, "stats", "steps", value="812"),
        "ShootingResult state 'stats': 'steps' must be an int, got str",
    ),
    (
        "ShootingResult",
        lambda s: replaced_field(s, "problem", "R", value=0.0),
        "ShootingResult state 'problem': R must be a finite number > 0",
    ),
    (
        "ShootingResult",
        lambda s: replaced_field(s, "problem", "__version__", value=1),
        "ShootingResult state 'problem': unknown field '__version__'",
    ),
    (
        "ShootingResult",
        lambda s: {**s, "problem": V0["states"]["Problem"]},
        "ShootingResult state 'problem' must be a dict of named fields, got tuple",
    ),
    (
        "ShootingResult",
        lambda s: replaced_field(s, "integrator", "lmm", value=2),
        "ShootingResult state 'integrator': 'lmm' must be in [0, 1], got 2",
    ),
    (
        "CollocationResult",
        lambda s: {**s, "mesh_history": list(s["mesh_history"])},
        "CollocationResult state: 'mesh_history' must be a tuple, got list",
    ),
    (
        "CollocationResult",
        lambda s: {**s, "mesh_history": ({"intervals": 1.5},)},
        "CollocationResult state 'mesh_history'[0]: 'intervals' must be an int, got float",
    ),
    (
        "HybridResult",
        lambda s: replaced_field(s, "collocation", "x", value=np.zeros((2, 3))),
        "HybridResult state 'collocation': 'x' must have shape (n, 4), got (2, 3)",
    ),
]


@pytest.mark.parametrize(("cls", "corrupt", "phrase"), NAMED_CORRUPTIONS)
def test_a_corrupt_named_state_raises_value_error(cls: str, corrupt: Any, phrase: str) -> None:
    state = corrupt(named_state(cls))
    with pytest.raises(ValueError) as error:
        restore(cls, state)
    assert phrase in str(error.value)
    assert f"{cls} state" in str(error.value)


# -- pickles written before the named format ------------------------------------------------

# A loaded Solution's arrays and numbers are derived in Python and the dense output
# integrates from the loaded nodes with the loaded settings: equal to what the old build
# recorded while that code is unchanged; a field read into the wrong place would be off by
# far more than this tolerance, which leaves room for a change in that code.
DERIVED_RTOL = 1e-9
DERIVED_ATOL = 1e-12


def assert_as_recorded(value: Any, recorded: Any, exact: bool) -> None:
    """Every field the old build recorded (those added since are not): the core's stored
    fields bit for bit when `exact`, dense outputs and derived floats within the tolerance."""
    if isinstance(recorded, dict):
        for key, expected in recorded.items():
            assert_as_recorded(value[key], expected, exact and key != "evaluate")
    elif isinstance(recorded, list):
        assert len(value) == len(recorded)
        for got, expected in zip(value, recorded):
            assert_as_recorded(got, expected, exact)
    elif not exact and isinstance(recorded, (float, np.ndarray)):
        np.testing.assert_allclose(value, recorded, rtol=DERIVED_RTOL, atol=DERIVED_ATOL)
    else:
        assert_same_bits(value, recorded)


@pytest.mark.parametrize("name", sorted(V0["pickles"]))
def test_a_version_0_pickle_loads_with_its_fields(name: str) -> None:
    value = pickle.loads(V0["pickles"][name])
    recorded = V0["fields"][name]
    if isinstance(value, Solution):
        # to_dict's "version" is the package's when it is called, not a field of the pickle.
        as_dict = {k: v for k, v in recorded["to_dict"].items() if k != "version"}
        got = solution_fields(value)
        if value.method == "collocation":
            # Since issue 11 collocation no longer reports its intervals, mesh, largest defect
            # and 0 under shooting's names: the old pickle's values there are None now.
            for renamed in SHOOTING_ONLY:
                assert getattr(value, renamed) is None and got["to_dict"][renamed] is None
                del got["to_dict"][renamed], as_dict[renamed]
                got.pop(renamed, None), recorded.pop(renamed, None)
        assert_as_recorded(got, {**recorded, "to_dict": as_dict}, False)
    else:
        assert_as_recorded(fields(value), recorded, True)


@pytest.mark.parametrize("name", sorted(V0["pickles"]))
def test_a_version_0_pickle_pickles_again_in_the_named_format(name: str) -> None:
    value = pickle.loads(V0["pickles"][name])
    copy = round_trip(value)
    if isinstance(value, Solution):
        assert_same_solution(value, copy)
        value, copy = value._result, copy._result
    state = value.__getstate__()
    assert state["__version__"] == 4
    assert_same_bits(copy.__getstate__(), state)
