"""Benchmark the default solve against COLNEW over a broad list of problems.

Usage::

    .venv/bin/python tools/bench_broad.py [--repeats N] [--json FILE] [--docs FILE]
    .venv/bin/python tools/bench_broad.py --from-json FILE --docs FILE

The cases are issue 24's ranges: far initial states, Q_i from 0.1 to 100, R from 0.01 to 10,
T from 2 to 60. First each range's ends one at a time from the paper's problem (the paper's
case among them), then far and steep initial states, then random problems over the whole box
(a fixed seed, so every run has the same list): log-uniform T, R and each Q_i, uniform x0. The
measurement is ``tools/bench_map.py``'s: ours is ``bb.solve`` at tol 1e-10 (default method),
COLNEW runs at tol 1e-6, 1e-8 and 1e-10 from its own straight-line start, and its fastest run
within 1e-10 of our tol 1e-13 solve (relative to max(|z|, 1)) counts.

The tables (stdout, Markdown): each case with its statuses, times and the ratio, then the
geometric mean and the worst of COLNEW's time over ours where both converge to the same z(0),
the cases where only one converges, and whether each of our answers passed the second-order
test.
"""

from __future__ import annotations

import math
import statistics
import sys
from pathlib import Path

import numpy as np

import ballbeam_cpp as bb

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_map
import bench_page

#: Seed of the random part of the case list (changing it changes the benchmark).
SEED = 24
#: How many random problems over the whole box.
RANDOM_CASES = 24


def _box_problem(rng: np.random.Generator) -> dict:
    """One random problem of issue 24's box."""

    def log_uniform(low: float, high: float, size: int | None = None):
        return np.exp(rng.uniform(math.log(low), math.log(high), size))

    x0 = [rng.uniform(-5.0, 5.0), rng.uniform(-1.0, 1.0), rng.uniform(-0.8, 0.8)]
    x0.append(rng.uniform(-1.0, 1.0))
    return {
        "T": round(float(log_uniform(2.0, 60.0)), 2),
        "R": float(f"{log_uniform(0.01, 10.0):.3g}"),
        "Q": [float(f"{q:.3g}") for q in log_uniform(0.1, 100.0, 4)],
        "x0": [round(float(v), 2) for v in x0],
    }


def cases() -> list[tuple[str, dict]]:
    """The case list: (name, the changes from the paper's problem as ``bb.Problem`` fields)."""
    listed: list[tuple[str, dict]] = [("paper", {})]
    listed += [(f"T = {T:g}", {"T": T}) for T in (2.0, 20.0, 60.0)]
    listed += [(f"R = {R:g}", {"R": R}) for R in (0.01, 10.0)]
    listed += [(f"Q = {q:g}", {"Q": [q] * 4}) for q in (0.1, 100.0)]
    listed += [
        ("Q = (100, 0.1, 100, 0.1)", {"Q": [100.0, 0.1, 100.0, 0.1]}),
        ("far ball", {"x0": [-5.0, 0.0, 0.0, 0.0]}),
        ("steep beam", {"x0": [0.0, 0.0, 1.0, 0.0]}),
        ("far, moving", {"x0": [4.0, 1.0, -0.6, 0.5]}),
        ("far, R = 0.01, T = 20", {"x0": [-4.0, 0.0, 0.5, 0.0], "R": 0.01, "T": 20.0}),
    ]
    rng = np.random.default_rng(SEED)
    listed += [(f"box {k + 1}", _box_problem(rng)) for k in range(RANDOM_CASES)]
    return listed


def _progress(message: str) -> None:
    print(f"bench_broad: {message}", file=sys.stderr, flush=True)


def run(repeats: int) -> dict:
    listed = cases()
    problems = [bb.Problem(**changes) for _, changes in listed]
    _progress(f"COLNEW on {len(problems)} cases")
    colnew = bench_map.colnew_records([bench_map.problem_fields(p) for p in problems], repeats)
    _progress(f"ours on {len(problems)} cases")
    ours = []
    for k, ((name, _), problem) in enumerate(zip(listed, problems)):
        ours.append(bench_map.ours_record(problem, repeats))
        _progress(f"{k + 1} of {len(problems)} ({name}): {ours[-1]['status']}")
    return {
        "provenance": bench_page.provenance(),
        "cases": [{"name": name, "changes": changes} for name, changes in listed],
        "ours": ours,
        "colnew": colnew,
        "repeats": repeats,
    }


def _describe(changes: dict) -> str:
    """A case's changes from the paper's problem, short."""
    if not changes:
        return "the paper's problem"
    parts = []
    for field, value in changes.items():
        shown = ", ".join(f"{v:g}" for v in value) if isinstance(value, list) else f"{value:g}"
        parts.append(f"{field} = ({shown})" if isinstance(value, list) else f"{field} = {shown}")
    return "; ".join(parts)


def _summary(data: dict) -> tuple[list[str], dict]:
    if isinstance(data["colnew"], str):
        return [data["colnew"]], {}
    by_case: dict[int, list[dict]] = {}
    for record in data["colnew"]:
        by_case.setdefault(record["index"], []).append(record)
    rows, ratios = [], []
    counts = {"only_ours": 0, "only_colnew": 0, "both_fail": 0, "other": 0, "short": 0}
    not_minimum = 0
    for k, (case, ours) in enumerate(zip(data["cases"], data["ours"])):
        best = bench_map.best_colnew(by_case.get(k, []), ours.get("reference"))
        colnew_cell, ratio_cell = "fails", "-"
        if best is not None:
            colnew_cell = f"{best['time_s'] * 1e3:.1f} ms (tol {best['tol']:g})"
        kind = bench_map.classify(ours, best)
        if kind == "ratio":
            ratio = best["time_s"] / ours["time_s"]  # type: ignore[index]
            ratios.append((ratio, case["name"]))
            ratio_cell = f"{ratio:.2f}x"
        elif kind in ("unreferenced", "short", "other"):
            ratio_cell = bench_map.KINDS[kind]
        if kind in counts:
            counts[kind] += 1
        if ours["converged"] and ours.get("minimum") is False:
            not_minimum += 1
        ours_cell = f"{ours['time_s'] * 1e3:.1f} ms"
        if not ours["converged"]:
            ours_cell = f"{ours['status']} ({ours_cell})"
        elif ours.get("method") != "shooting":
            ours_cell += f" ({ours['method']})"
        rows.append([case["name"], _describe(case["changes"]), ours_cell, colnew_cell, ratio_cell])
    values = [r for r, _ in ratios]
    summary = {
        "both_converge": len(ratios),
        "geometric_mean": math.exp(statistics.fmean(map(math.log, values))) if values else None,
        "worst": min(ratios) if ratios else None,
        "not_minimum": not_minimum,
        **counts,
    }
    header = ["case", "problem", "ours", "COLNEW (fastest on target)", "COLNEW / ours"]
    lines = [
        bench_page.table(header, rows),
        "",
        "| | value |",
        "|---|---|",
        f"| cases where both converge (to the same z0) | {len(ratios)} of {len(rows)} |",
        f"| COLNEW / ours there, geometric mean | {summary['geometric_mean']:.2f}x |"
        if values
        else "| geometric mean | - |",
        f"| worst | {summary['worst'][0]:.2f}x ({summary['worst'][1]}) |"
        if ratios
        else "| worst | - |",
        f"| only we converge | {counts['only_ours']} |",
        f"| only COLNEW converges | {counts['only_colnew']} |",
        f"| both converge, COLNEW short of the target at every tol | {counts['short']} |",
        f"| both converge, COLNEW to another z0 | {counts['other']} |",
        f"| both fail | {counts['both_fail']} |",
        f"| our converged answers failing the second-order test | {not_minimum} |",
    ]
    return lines, summary


TITLE = "A broad list of problems: against COLNEW"
COMMAND = "tools/bench_broad.py --docs docs/bench/broad.md"


def render(data: dict) -> str:
    """The page's body (Markdown) from a run's results."""
    intro = (
        "Issue 24's ranges (far initial states, Q_i from 0.1 to 100, R from 0.01 to 10, T from "
        f"2 to 60): each range's ends one at a time, far and steep states, and {RANDOM_CASES} "
        f"random problems over the whole box (seed {SEED}); the paper's problem where a field is "
        "not given. Ours at tol 1e-10 (default method), COLNEW at tol "
        f"{', '.join(map(str, bench_map.COLNEW_TOLS))}, each case timed {data['repeats']} times "
        f"(medians), compared at equal achieved accuracy ({bench_map.TARGET:g} relative, "
        "against our solve at tol 1e-13)."
    )
    lines, _ = _summary(data)
    return intro + "\n\n" + "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    description = (__doc__ or "").splitlines()[0]
    return bench_page.repeats_main(argv, description, run, render, TITLE, COMMAND)


if __name__ == "__main__":
    raise SystemExit(main())
