"""Benchmark ``ballbeam_cpp.solve`` against scipy's ``solve_bvp`` on the same problems.

Usage::

    .venv/bin/python tools/bench.py [--repeats N] [--scipy-repeats M] [--json FILE] [--docs FILE]
    .venv/bin/python tools/bench.py --from-json FILE --docs FILE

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

A COLNEW table compares our shooting and hybrid with COLNEW, the paper's solver, at equal
*achieved* accuracy: each solver runs at a ladder of tolerances, every run's z(0) is compared
with a reference (our shooting at tol 1e-13, itself checked against COLNEW at tol 1e-12), and
the fastest run that meets the case's accuracy target counts. The targets are issue 10's:
within 1e-12 of the paper's z(0), and within 1e-10 relative to max(|z|, 1) on the other cases.
A second COLNEW table compares at equal nominal tol (1e-10). COLNEW runs in its own venv
(``tools/colnew_runner.py``; build it with ``bash ../shared/peers/colnew_build.sh``) and is
skipped with a message when it is not built.

A second table compares our three methods (shooting, collocation, hybrid) on the same
cases, and a third one our Hermite-Simpson collocation with CasADi + Ipopt on the same
transcription, mesh and tolerance (``tools/casadi_peer.py``), timed two ways: CasADi's
``Opti`` build and solve, and its prebuilt ``nlpsol`` alone (built once, outside the timing).
CasADi comes with the ``[bench]`` extra, which ``tools/setup.sh`` installs; without it the
table is skipped with a message.

``--docs docs/bench/solve.md`` writes the documentation site's page from the run (with the
machine, commit and date); ``--from-json`` writes it from a run saved with ``--json``, running
nothing.

Progress goes to stderr; the tables to stdout, in Markdown.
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
sys.path.insert(0, str(ROOT / "tools"))

import bench_page  # noqa: E402  (tools/ is not a package)
import colnew_runner  # noqa: E402

TOL = 1e-10
REFERENCE_TOL = 1e-12

#: The tolerance ladders of the COLNEW comparison; for each solver the fastest run that meets
#: a case's accuracy target counts. Our reference is shooting at COLNEW_REFERENCE_TOL.
OURS_TOLS = (1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
COLNEW_TOLS = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-12)
COLNEW_REFERENCE_TOL = 1e-13

#: The page's title, and the command that writes it.
PAGE_TITLE = "Single solves: against scipy, COLNEW and CasADi"
PAGE_COMMAND = "tools/bench.py --docs docs/bench/solve.md"
#: What the page says when a peer did not run.
NO_COLNEW = (
    "COLNEW was not built, so its comparison is skipped (bash ../shared/peers/colnew_build.sh)."
)
NO_CASADI = (
    "CasADi is not installed: the collocation-vs-CasADi comparison is skipped "
    '(pip install "ballbeam-cpp[bench]").'
)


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


def _number(value: float | None, spec: str) -> str:
    """``value`` formatted by ``spec``; "n/a" for a number a failed solve left unknown (NaN,
    or ``null`` in the JSON results)."""
    return "n/a" if value is None or not np.isfinite(value) else format(value, spec)


def cases_table(rows: list[dict]) -> str:
    """Ours against scipy's ``solve_bvp`` on each case, as Markdown."""
    lines = []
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
        # A speed ratio against a solve that failed means nothing.
        both = row["ours_converged"] and row["scipy_success"]
        lines.append(
            [
                row["case"],
                f"{row['ours_ms']:.3f}",
                f"{row['core_ms']:.3f}",
                f"{row['scipy_ms']:.1f}",
                f"{row['scipy_ms'] / row['ours_ms']:.1f}x" if both else "n/a",
                _number(row["ours_z0_error"], ".1e"),
                _number(row["scipy_z0_error"], ".1e"),
                _number(row["ours_tight_z0_error"], ".1e"),
                row["reference"] + (f"; NOT CONVERGED: {', '.join(failed)}" if failed else ""),
            ]
        )
    header = ["case", "ours ms", "core ms", "scipy ms", "scipy / ours", "ours err"]
    header += ["scipy err", "ours@1e-12 err", "reference"]
    return (
        bench_page.table(header, lines)
        + f"\n\nTimes are medians (tol = {TOL:g} for both solvers); errors are "
        "max |z0 - reference|."
    )


def print_table(rows: list[dict]) -> None:
    print(cases_table(rows))


#: Accuracy target of each case in the COLNEW comparison: ("abs", e) asks max |dz0| <= e,
#: ("rel", e) asks max |dz0_i| / max(|z0_i|, 1) <= e.
COLNEW_TARGETS = {"paper": ("abs", 1e-12)}
DEFAULT_TARGET = ("rel", 1e-10)


def _errors(z0, reference) -> tuple[float, float]:
    z0, reference = np.asarray(z0, dtype=float), np.asarray(reference, dtype=float)
    diff = np.abs(z0 - reference)
    return float(np.max(diff)), float(np.max(diff / np.maximum(np.abs(reference), 1.0)))


def _meets(run: dict, target: tuple[str, float]) -> bool:
    kind, bound = target
    return run["converged"] and run[f"{kind}_error"] <= bound


def _fastest(runs: list[dict], target: tuple[str, float]) -> dict | None:
    good = [run for run in runs if _meets(run, target)]
    return min(good, key=lambda run: run["ms"]) if good else None


def _ours_ladder(problem: bb.Problem, method: str, reference, repeats: int) -> list[dict]:
    runs = []
    for tol in OURS_TOLS:
        first = bb.solve(problem, method=method, tol=tol)
        count = repeats if first.converged else 1  # a failure is timed once
        times, result, _ = _time(lambda t=tol: bb.solve(problem, method=method, tol=t), count)
        abs_error, rel_error = _errors(result.z0, reference) if result.converged else (np.nan,) * 2
        runs.append(
            {
                "tol": tol,
                "converged": result.converged,
                "ms": 1e3 * statistics.median(times),
                "abs_error": abs_error,
                "rel_error": rel_error,
                "segments": result.segments,
            }
        )
    return runs


def bench_colnew(name: str, case: dict, repeats: int) -> dict:
    """COLNEW against our shooting and hybrid on one case, over the tolerance ladders."""
    problem = _problem(case)
    target = COLNEW_TARGETS.get(name, DEFAULT_TARGET)
    _progress(f"[{name}] COLNEW at tol {', '.join(f'{t:g}' for t in COLNEW_TOLS)}")
    colnew = colnew_runner.run("case", case, COLNEW_TOLS, repeat=repeats)
    reference = bb.solve(problem, method="shooting", tol=COLNEW_REFERENCE_TOL)
    tightest = next((r for r in colnew if r["tol"] == min(COLNEW_TOLS) and r["converged"]), None)
    row: dict = {
        "case": name,
        "target": list(target),
        "reference_converged": reference.converged,
        # The reference's own check: its distance to COLNEW's tightest run.
        "reference_vs_colnew": list(_errors(reference.z0, tightest["z0"])) if tightest else None,
    }
    for run in colnew:
        run["abs_error"], run["rel_error"] = (
            _errors(run["z0"], reference.z0) if run["converged"] else (np.nan, np.nan)
        )
    row["colnew"] = colnew
    for method in ("shooting", "hybrid"):
        _progress(f"[{name}] {method} at tol {', '.join(f'{t:g}' for t in OURS_TOLS)}")
        row[method] = _ours_ladder(problem, method, reference.z0, repeats)
    return row


def _cell(run: dict | None, missing: str, with_tol: bool = True) -> str:
    if run is None:
        return missing
    cell = f"{run['ms']:.1f} ms, err {run['rel_error']:.1e}/{run['abs_error']:.1e}"
    return f"tol {run['tol']:g}: {cell}" if with_tol else cell


def _ratios(picked: dict) -> list[str]:
    """COLNEW's time over each of our methods' among the picked runs ("n/a" if one is None)."""
    return [
        f"{picked['colnew']['ms'] / picked[m]['ms']:.2f}x"
        if picked["colnew"] and picked[m]
        else "n/a"
        for m in ("shooting", "hybrid")
    ]


def colnew_tables(rows: list[dict]) -> str:
    """COLNEW against our shooting and hybrid, at equal achieved accuracy and at equal nominal
    tol, as Markdown."""
    achieved = []
    for row in rows:
        target = (row["target"][0], row["target"][1])
        best = {key: _fastest(row[key], target) for key in ("colnew", "shooting", "hybrid")}
        check = row["reference_vs_colnew"]
        # Without a converged reference no error is known, so no run can meet the target.
        missing = "target not met" if row["reference_converged"] else "no reference"
        cells = [_cell(best[key], missing) for key in ("colnew", "shooting", "hybrid")]
        checked = f"{check[1]:.1e}/{check[0]:.1e}" if check else "n/a"
        achieved.append(
            [row["case"], f"{target[0]} {target[1]:g}", checked, *cells, *_ratios(best)]
        )
    nominal = []
    for row in rows:
        at = {
            key: next((r for r in row[key] if r["tol"] == TOL and r["converged"]), None)
            for key in ("colnew", "shooting", "hybrid")
        }
        cells = [_cell(at[k], "failed", with_tol=False) for k in ("colnew", "shooting", "hybrid")]
        nominal.append([row["case"], *cells, *_ratios(at)])
    solvers = ["COLNEW", "shooting", "hybrid", "COLNEW / shooting", "COLNEW / hybrid"]
    return "\n\n".join(
        [
            "COLNEW against ours at equal achieved accuracy: the fastest run of each solver over "
            "its tolerance ladder that meets the case's target; errors are relative/absolute max "
            f"over z(0), against our shooting at tol {COLNEW_REFERENCE_TOL:g}:",
            bench_page.table(
                ["case", "target", "reference vs COLNEW 1e-12 (rel/abs)", *solvers], achieved
            ),
            f"At equal nominal tol {TOL:g} (errors relative/absolute, as above):",
            bench_page.table(["case", *solvers], nominal),
        ]
    )


def print_colnew(rows: list[dict]) -> None:
    print()
    print(colnew_tables(rows))


def _load_casadi_peer():
    """tools/casadi_peer.py, or None when CasADi is not installed (it is optional)."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return None
    name = "casadi_peer"
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def bench_methods(name: str, case: dict, repeats: int) -> dict:
    """Our three methods on one case: median time and z0 error against shooting at 1e-12."""
    problem = _problem(case)
    reference = bb.solve(problem, method="shooting", tol=REFERENCE_TOL)
    row: dict = {"case": name}
    for method in ("shooting", "collocation", "hybrid"):
        first = bb.solve(problem, method=method, tol=TOL)
        runs = repeats if first.converged else 1
        _progress(f"[{name}] {method}: {runs} runs")
        times, result, _ = _time(lambda m=method: bb.solve(problem, method=m, tol=TOL), runs)
        row[method] = {
            "converged": result.converged,
            "ms": 1e3 * statistics.median(times),
            "z0_error": float(np.max(np.abs(result.z0 - reference.z0))),
            "cost_rel_error": abs(result.cost - reference.cost) / reference.cost,
        }
    return row


def methods_table(rows: list[dict]) -> str:
    """Our three methods on each case, as Markdown."""
    methods = ("shooting", "collocation", "hybrid")
    lines = []
    for row in rows:
        cells = [row["case"]]
        for method in methods:
            r = row[method]
            cells.append(f"{r['ms']:.1f}" if r["converged"] else "FAILED")
            cells += [_number(r["z0_error"], ".1e"), _number(r["cost_rel_error"], ".1e")]
        lines.append(cells)
    header = ["case"]
    for method in methods:
        header += [f"{method} ms", "z0 err", "J rel err"]
    return (
        f"Our methods (tol {TOL:g}; errors against our shooting at tol {REFERENCE_TOL:g}):\n\n"
        + bench_page.table(header, lines)
    )


def print_methods(rows: list[dict]) -> None:
    print()
    print(methods_table(rows))


def bench_casadi(peer, intervals: list[int], repeats: int) -> list[dict]:
    """Our collocation against CasADi + Ipopt on the same transcription, mesh and tol: CasADi's
    Opti build and solve, and its nlpsol built once and timed alone (after one untimed call)."""
    problem = _problem(ref.PAPER_PROBLEM)
    rows = []
    for n in intervals:
        _progress(f"[casadi] N = {n}")
        times, ours, _ = _time(
            lambda n=n: bb.solve(problem, method="collocation", tol=TOL, intervals=n), repeats
        )
        theirs_runs = [
            peer.solve_hermite_simpson(**ref.PAPER_PROBLEM, intervals=n, tol=TOL)
            for _ in range(repeats)
        ]
        prepared = peer.prepare_hermite_simpson(**ref.PAPER_PROBLEM, intervals=n, tol=TOL)
        prepared.solve()
        alone_runs = [prepared.solve() for _ in range(repeats)]
        theirs, alone = theirs_runs[-1], alone_runs[-1]
        rows.append(
            {
                "intervals": n,
                "ours_ms": 1e3 * statistics.median(times),
                "casadi_ms": 1e3
                * statistics.median([r["solve_time_s"] + r["build_time_s"] for r in theirs_runs]),
                "casadi_solve_ms": 1e3 * statistics.median([r["solve_time_s"] for r in alone_runs]),
                "ours_cost_error": abs(ours.cost - ref.PAPER_COST) / ref.PAPER_COST,
                "casadi_cost_error": abs(theirs["cost"] - ref.PAPER_COST) / ref.PAPER_COST,
                "casadi_solve_cost_error": abs(alone["cost"] - ref.PAPER_COST) / ref.PAPER_COST,
                "ours_lambda0_error": _lambda0_error(ours.costate0),
                "casadi_lambda0_error": _lambda0_error(theirs["lambda0"]),
                "casadi_solve_lambda0_error": _lambda0_error(alone["lambda0"]),
                "ours_iterations": ours.ipopt_iterations,
                "casadi_iterations": theirs["iterations"],
                "casadi_solve_iterations": alone["iterations"],
            }
        )
    return rows


def _lambda0_error(lambda0) -> float:
    """Largest error of lambda(0) against the paper's, relative per component."""
    paper = ref.PAPER_Z0[4:]
    return float(np.max(np.abs(np.asarray(lambda0) - paper) / np.abs(paper)))


def casadi_table(rows: list[dict]) -> str:
    """Our collocation against CasADi's on the same mesh, as Markdown."""
    lines = [
        [
            r["intervals"],
            f"{r['ours_ms']:.1f}",
            f"{r['casadi_ms']:.1f}",
            f"{r['casadi_solve_ms']:.1f}",
            f"{r['casadi_ms'] / r['ours_ms']:.2f}x",
            f"{r['casadi_solve_ms'] / r['ours_ms']:.2f}x",
            f"{r['ours_cost_error']:.1e}",
            _pair(f"{r['casadi_cost_error']:.1e}", f"{r['casadi_solve_cost_error']:.1e}"),
            f"{r['ours_lambda0_error']:.1e}",
            _pair(f"{r['casadi_lambda0_error']:.1e}", f"{r['casadi_solve_lambda0_error']:.1e}"),
            f"{r['ours_iterations']} / "
            + _pair(str(r["casadi_iterations"]), str(r["casadi_solve_iterations"])),
        ]
        for r in rows
    ]
    header = ["N", "ours ms", "CasADi build + solve ms", "CasADi solve ms"]
    header += ["build + solve / ours", "solve / ours", "ours J err", "CasADi J err"]
    header += ["ours lambda(0) err", "CasADi lambda(0) err", "Ipopt iterations ours / CasADi"]
    return (
        f"Hermite-Simpson collocation + Ipopt on the paper's problem, same mesh (tol {TOL:g}). "
        "Ours is the whole `bb.solve` call; CasADi's is its Opti build plus solve, and its "
        "`nlpsol` (built once, outside the timing) called alone. CasADi's errors are those of "
        "both timings (one number where they agree, else build + solve / solve):\n\n"
        + bench_page.table(header, lines)
    )


def _pair(build_and_solve: str, solve: str) -> str:
    """One of CasADi's numbers from both timings: once if they print the same, else both."""
    return build_and_solve if build_and_solve == solve else f"{build_and_solve} / {solve}"


def print_casadi(rows: list[dict]) -> None:
    print()
    print(casadi_table(rows))


def _finite(value):
    """JSON has no NaN: a failed solve's non-finite numbers become ``null``."""
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def page(document: dict) -> str:
    """The docs page's body (Markdown) from a run's results (the ``--json`` document)."""
    cases = ", ".join(f"`{row['case']}`" for row in document["cases"])
    parts = [
        f"The cases ({cases}): `paper` is the paper's problem (T = 6, x0 = (2, 0, 0, 0)), "
        "`long_horizon` the same with T = 20, `large_x0_weights` x0 = (-3, .5, .3, -.5), "
        "Q = (10, 1, 10, 1), R = 0.1, and `hard` the same with T = 20. Errors are against the "
        "paper's z(0) for its case (itself rounded to about 5e-12), otherwise against scipy "
        "re-solved on a mesh with every interval halved. Our tolerance is relative to "
        "max(|z|, 1). "
        f"Ours timed {document['repeats']} times, scipy {document['scipy_repeats']} times.",
        "## Against scipy's solve_bvp",
        cases_table(document["cases"]),
        "## Our three methods",
        methods_table(document["methods"]),
        "## Against COLNEW, the paper's solver",
        colnew_tables(document["colnew"]) if document["colnew"] else NO_COLNEW,
        "## Collocation against CasADi",
        casadi_table(document["casadi"]) if document["casadi"] else NO_CASADI,
    ]
    return "\n\n".join(parts)


def _run(args: argparse.Namespace) -> dict:
    """Run the benchmarks, printing each table as it is done; return the results."""
    record = bench_page.provenance()
    rows = [bench_case(name, CASES[name], args.repeats, args.scipy_repeats) for name in args.cases]
    print_table(rows)
    method_repeats = max(1, min(args.repeats, 7))
    methods = [bench_methods(name, CASES[name], method_repeats) for name in args.cases]
    print_methods(methods)
    colnew_rows: list[dict] = []
    located = colnew_runner.locate()
    if isinstance(located, str):
        print(f"\n{located}")
    else:
        colnew_rows = [bench_colnew(name, CASES[name], method_repeats) for name in args.cases]
        print_colnew(colnew_rows)
    peer = _load_casadi_peer()
    casadi_rows: list[dict] = []
    if peer is None:
        print(f"\n{NO_CASADI}")
    else:
        casadi_rows = bench_casadi(peer, [100, 400, 480], method_repeats)
        print_casadi(casadi_rows)
    return {
        "tol": TOL,
        "reference_tol": REFERENCE_TOL,
        "repeats": args.repeats,
        "scipy_repeats": args.scipy_repeats,
        "versions": {
            "ballbeam_cpp": bb.__version__,
            "scipy": scipy.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "machine": platform.platform(),
        "provenance": record,
        "cases": rows,
        "methods": methods,
        "colnew": colnew_rows,
        "casadi": casadi_rows,
    }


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
    bench_page.add_arguments(parser)
    args = parser.parse_args(argv)
    if bench_page.page_only(args, parser, page, PAGE_TITLE, PAGE_COMMAND):
        return 0
    if args.repeats < 1 or args.scipy_repeats < 1:
        parser.error("--repeats and --scipy-repeats must be >= 1")

    document = _finite(_run(args))
    if args.json is not None:
        args.json.write_text(json.dumps(document, indent=2, allow_nan=False) + "\n")
        _progress(f"saved {args.json}")
    if args.docs is not None:
        bench_page.write_page(args.docs, PAGE_TITLE, PAGE_COMMAND, document, page(document))
        _progress(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
