"""Write pickles_v0.pkl: pickles of the core's results in the first, positional state format.

Run once, by the build of commit 92e7f10, whose states were positional tuples (format
version 0); test_pickle.py loads the file with every later build. Later builds write the
named format, so this script refuses to run with them: the file must stay what the old build
wrote, not be regenerated.

The file is a pickled dict:

* ``"pickles"``: name -> the bytes of ``pickle.dumps(value)`` (highest protocol), one entry
  per pickled core type (converged and failed solves) and one Python Solution per method;
* ``"fields"``: name -> the value's fields as the old build's properties read them (plain
  Python values and NumPy arrays, loadable without the core), and for the shooting results
  and the Solutions the dense output at TIMES (``"evaluate"``), which reads the integrator
  settings no property shows;
* ``"states"``: name -> the positional state tuple of the core values, for the tests of the
  version-0 reader's checks.

Usage: python tests/python/data/write_pickles_v0.py
"""

from __future__ import annotations

import enum
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_cpp import Problem, solve
from ballbeam_cpp import _core as core

OUTPUT_POINTS = 13  # a short trajectory keeps the file small
INTERVALS = 20  # the collocation mesh of test_pickle.py's corrupt-state tests
TIMES = np.array([0.0, 0.37, 1.5, 2.9, 4.25, 5.8, 6.0])  # in [0, T]; not all on the output grid


def fields(value: Any) -> Any:
    """A core value's public properties, recursively, as plain values."""
    if isinstance(value, (int, float, str, bool, np.ndarray)) or value is None:
        return value
    if hasattr(value, "__members__"):  # a pybind11 enum
        return int(value)
    if isinstance(value, (list, tuple)):
        return [fields(v) for v in value]
    if isinstance(value, dict):
        return {k: fields(v) for k, v in value.items()}
    names = [n for n in dir(value) if not n.startswith("_")]
    record = {n: fields(getattr(value, n)) for n in names if not callable(getattr(value, n))}
    if isinstance(value, core.ShootingResult) and len(value.nodes) > 0:
        record["evaluate"] = value.evaluate(TIMES)
    return record


def solution_fields(solution: Any) -> dict[str, Any]:
    """A Python Solution's JSON fields and arrays."""
    arrays = ("z0", "costate0", "t", "x", "costate", "u", "hamiltonian", "node_times")
    record = {name: np.array(getattr(solution, name)) for name in arrays}
    record["to_dict"] = solution.to_dict()
    record["evaluate"] = solution(TIMES)
    record["status"] = solution.status.value if isinstance(solution.status, enum.Enum) else None
    return record


def core_values() -> dict[str, Any]:
    paper = core.Problem()
    other = Problem(alpha=0.5, T=3.25, x0=(1.0, -0.1, 0.2, 0.0), Q=(1.0, 2.0, 3.0, 4.0))
    shooting = core.ShootingOptions()
    shooting.output_points = OUTPUT_POINTS
    failed = core.ShootingOptions()
    failed.max_iter = 1
    failed.continuation = False
    collocation = core.CollocationOptions()
    collocation.intervals = INTERVALS
    refined = core.CollocationOptions()
    refined.intervals = 8
    refined.mesh_tol = 1e-6
    return {
        "Problem": paper,
        "Problem other": other.to_core(),
        "ShootingResult": core.solve_shooting(paper, shooting),
        "ShootingResult failed": core.solve_shooting(paper, failed),
        "CollocationResult": core.solve_collocation(paper, collocation),
        "CollocationResult refined": core.solve_collocation(paper, refined),
        "HybridResult": core.solve_hybrid(paper, shooting, core.CollocationOptions()),
    }


def main() -> None:
    values = core_values()
    states = {name: value.__getstate__() for name, value in values.items()}
    if not all(isinstance(state, tuple) for state in states.values()):
        raise SystemExit("this build does not write the positional format (version 0)")
    recorded = {name: fields(value) for name, value in values.items()}
    for method in ("shooting", "collocation", "hybrid"):
        kwargs = {"intervals": INTERVALS} if method == "collocation" else {}
        solution = solve(Problem(), method=method, output_points=OUTPUT_POINTS, **kwargs)
        values[f"Solution {method}"] = solution
        recorded[f"Solution {method}"] = solution_fields(solution)
    data = {
        "pickles": {
            name: pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
            for name, value in values.items()
        },
        "fields": recorded,
        "states": states,
    }
    path = Path(__file__).with_name("pickles_v0.pkl")
    path.write_bytes(pickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL))


if __name__ == "__main__":
    main()
