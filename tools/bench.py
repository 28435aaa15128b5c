"""Benchmark ``ballbeam_cpp.solve`` against scipy's ``solve_bvp`` on the same problems.

Usage::

    .venv/bin/python tools/bench.py [--repeats N] [--scipy-repeats M] [--json FILE]

Everything runs in one process. For each case both solvers are run once to warm up,
then timed ``--repeats`` times (ours) and ``--scipy-repeats`` times (scipy, which is
orders of magnitude slower); the table shows the medians of wall-clock time around the
Python call (``bb.solve`` including its Python layer; ``reference_solve`` including its
linear-quadratic initial guess and the cost quadrature), and the median of the C++
core's own ``solve_time_s``. A solver that fails to converge on a case is timed once
(and its speed ratio is not shown): the time of a failure says nothing about speed.

Accuracy is the largest absolute error of z(0) = [x(0), lambda(0)] against a reference:

* paper case: the paper's COLNEW z(0), printed to 13 significant digits, so errors
  below ~5e-12 are beyond what that reference can resolve;
* other cases: scipy re-solved on its tol = 1e-10 mesh with every interval halved
  (fourth-order collocation, so that run's own error is ~1/16 of the tol = 1e-10 run's,
  itself ~1e-13 relative, see ``tests/python/scipy_reference.py``). Its "scipy err" is
  therefore a Richardson estimate of scipy's error, and it shares nothing with our solver.

The "ours@1e-12" column is the error of our solve at tol = 1e-12 against the same
reference: how far our solver goes when asked.

COLNEW itself (the paper's solver) cannot be installed here; its time is the issue's
reference figure, printed as a note. CasADi comparisons are added by a later issue; this
script neither needs nor imports CasADi.

Progress goes to stderr; the table to stdout.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy

import ballbeam_cpp as bb

ROOT = Path(__file__).resolve().parent.parent

#: Issue reference: COLNEW at tol = 1e-10 on the paper's problem, called through Python
#: callbacks, measured earlier on this machine type.
COLNEW_MS = 11.6

TOL = 1e-10
REFERENCE_TOL = 1e-12


def _load_reference():
    name = "scipy_reference"
    path = ROOT / "tests" / "python" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


ref = _load_reference()


def _case(**changes):
    problem = dict(ref.PAPER_PROBLEM)
    problem.update(changes)
    return problem


#: The paper's problem and harder ones: a long horizon (T = 20, where the paper warns
#: that single shooting loses accuracy), a large initial state with heavy state weights
#: and a cheap control, and all of these together.
CASES = {
    "paper": _case(),
    "long_horizon": _case(T=20.0),
    "large_x0_weights": _case(x0=(-3.0, 0.5, 0.3, -0.5), Q=(10.0, 1.0, 10.0, 1.0), R=0.1),
    "hard": _case(T=20.0, x0=(-3.0, 0.5, 0.3, -0.5), Q=(10.0, 1.0, 10.0, 1.0), R=0.1),
}


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _problem(case: dict) -> bb.Problem:
    return bb.Problem(**case)


def _time(function, repeats: int, inner=None) -> tuple[list[float], object, list[float]]:
    """Call ``function`` ``repeats`` times; return wall times, the last result, and
    ``inner(result)`` of each call (the solver's own timing) if ``inner`` is given."""
    times, inner_times = [], []
    result = None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
        if inner is not None:
            inner_times.append(inner(result))
    return times, result, inner_times


def bench_case(name: str, case: dict, repeats: int, scipy_repeats: int) -> dict:
    problem = _problem(case)

    def run_ours():
        return bb.solve(problem, method="shooting", tol=TOL)

    def run_scipy():
        return ref.reference_solve(**case, tol=TOL)

    # A solve that fails to converge is timed once: its time says nothing about the solver's
    # speed, and failures can take seconds each.
    warm = run_ours()
    if not warm.converged:
        _progress(f"[{name}] ours did not converge ({warm.message}); timing it once")
        repeats = 1
    _progress(f"[{name}] ours: warm-up + {repeats} runs")
    ours_times, ours, core_times = _time(run_ours, repeats, lambda result: result.solve_time_s)
    warm = run_scipy()
    if not warm["success"]:
        _progress(f"[{name}] scipy did not converge ({warm['message']}); timing it once")
        scipy_repeats = 1
    _progress(f"[{name}] scipy: warm-up + {scipy_repeats} runs")
    scipy_times, theirs, _ = _time(run_scipy, scipy_repeats)

    _progress(f"[{name}] accuracy references")
    tight = bb.solve(problem, method="shooting", tol=REFERENCE_TOL)
    if name == "paper":
        reference_z0, reference_name = ref.PAPER_Z0, "paper (COLNEW)"
    else:
        halved = ref.resolve_on_halved_mesh(theirs, **case, tol=TOL) if theirs["success"] else None
        if halved is not None and halved["success"]:
            reference_z0, reference_name = halved["z0"], "scipy 2x mesh"
        elif tight.converged:
            # scipy failed: fall back to our own tight solve (then "ours@1e-12" is 0).
            reference_z0, reference_name = tight.z0, f"ours@{REFERENCE_TOL:g}"
        else:
            reference_z0, reference_name = np.full(8, np.nan), "none (all failed)"
    return {
        "case": name,
        "problem": {
            key: list(map(float, v)) if np.ndim(v) else float(v) for key, v in case.items()
        },
        "ours_converged": ours.converged,
        "ours_tight_converged": tight.converged,
        "scipy_success": theirs["success"],
        "ours_ms": 1e3 * statistics.median(ours_times),
        "core_ms": 1e3 * statistics.median(core_times),
        "scipy_ms": 1e3 * statistics.median(scipy_times),
        "ours_message": ours.message,
        "ours_times_ms": [1e3 * t for t in ours_times],
        "scipy_times_ms": [1e3 * t for t in scipy_times],
        "ours_iterations": ours.iterations,
        "ours_segments": ours.segments,
        "scipy_nodes": theirs["nodes"],
        "reference": reference_name,
        "ours_z0_error": float(np.max(np.abs(ours.z0 - reference_z0))),
        "scipy_z0_error": float(np.max(np.abs(theirs["z0"] - reference_z0))),
        "ours_tight_z0_error": float(np.max(np.abs(tight.z0 - reference_z0))),
        "ours_cost": ours.cost,
        "scipy_cost": theirs["cost"],
    }


def print_table(rows: list[dict]) -> None:
    header = (
        f"{'case':<18} {'ours ms':>9} {'core ms':>9} {'scipy ms':>10} {'scipy/ours':>11} "
        f"{'ours err':>9} {'scipy err':>9} {'ours@1e-12':>10}  reference"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        failed = [
            label
            for label, ok in (
                ("ours", row["ours_converged"]),
                ("ours@1e-12", row["ours_tight_converged"]),
                ("scipy", row["scipy_success"]),
            )
            if not ok
        ]
        flag = f"  NOT CONVERGED: {', '.join(failed)}" if failed else ""
        # A speed ratio against a solve that failed means nothing.
        ratio = (
            f"{row['scipy_ms'] / row['ours_ms']:11.1f}"
            if row["ours_converged"] and row["scipy_success"]
            else f"{'n/a':>11}"
        )
        print(
            f"{row['case']:<18} {row['ours_ms']:9.3f} {row['core_ms']:9.3f} "
            f"{row['scipy_ms']:10.1f} {ratio} "
            f"{row['ours_z0_error']:9.1e} {row['scipy_z0_error']:9.1e} "
            f"{row['ours_tight_z0_error']:10.1e}  {row['reference']}{flag}"
        )
    paper = next((row for row in rows if row["case"] == "paper"), None)
    print()
    print(f"Times are medians (tol = {TOL:g} for both solvers); errors are max |z0 - reference|.")
    print(
        f"COLNEW (not installable here): ~{COLNEW_MS} ms at tol 1e-10 on the paper's problem, "
        "measured earlier on this machine type through Python callbacks (issue reference)."
    )
    if paper is not None and paper["ours_converged"]:
        print(f"COLNEW / ours on the paper's problem: {COLNEW_MS / paper['ours_ms']:.2f}x")


def _finite(value):
    """JSON has no NaN: a failed solve's non-finite numbers become ``null``."""
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=21, help="timed runs of ours (21)")
    parser.add_argument(
        "--scipy-repeats", type=int, default=5, help="timed runs of scipy's solve_bvp (5)"
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="also save results as JSON")
    parser.add_argument(
        "--cases", nargs="+", choices=list(CASES), default=list(CASES), help="cases to run"
    )
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.scipy_repeats < 1:
        parser.error("--repeats and --scipy-repeats must be >= 1")

    rows = [bench_case(name, CASES[name], args.repeats, args.scipy_repeats) for name in args.cases]
    print_table(rows)
    if args.json is not None:
        document = {
            "tol": TOL,
            "reference_tol": REFERENCE_TOL,
            "repeats": args.repeats,
            "scipy_repeats": args.scipy_repeats,
            "colnew_reference_ms": COLNEW_MS,
            "versions": {
                "ballbeam_cpp": bb.__version__,
                "scipy": scipy.__version__,
                "numpy": np.__version__,
                "python": platform.python_version(),
            },
            "machine": platform.platform(),
            "cases": rows,
        }
        args.json.write_text(json.dumps(_finite(document), indent=2, allow_nan=False) + "\n")
        _progress(f"saved {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
