"""Benchmark the default solve against COLNEW over a map of far initial states.

Usage::

    .venv/bin/python tools/bench_map.py [--repeats N] [--json FILE] [--docs FILE]
    .venv/bin/python tools/bench_map.py --from-json FILE --docs FILE

The map is issue 24's: x0_1 in [-6, 6] (13 points) x x0_3 in [-1, 1] (9 points), x0_2 = x0_4
= 0, the paper's other settings. Both solvers run in this one run: ours in this process
(``bb.solve``, default method, tol 1e-10), COLNEW in its own venv (``tools/colnew_runner.py``,
skipped with a message when it is not built) from its own straight-line start. Every
converged point is timed ``--repeats`` times (medians); a failure is timed once.

Equal achieved accuracy, as ``tools/bench.py`` compares: a reference per point is our solve
at tol 1e-13 (1e-12, then 1e-11, where that does not converge); COLNEW runs at tol 1e-6, 1e-8
and 1e-10,
and its fastest run within 1e-10 of the reference (relative to max(|z|, 1), the norm our
``tol`` is defined in) counts. A point
where COLNEW's z(0) is more than 1e-3 from ours is another extremal; one nearer, but not within
the target at any of its tolerances, is COLNEW short of the target.

The tables (stdout, Markdown): the statuses and times per point, and the summary: the points
where both converge, the geometric mean and the worst of COLNEW's time over ours there, the
points where only one converges, and each whole map's time.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import ballbeam_cpp as bb

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_page
import colnew_runner

X0_1 = tuple(float(v) for v in np.linspace(-6.0, 6.0, 13))
X0_3 = tuple(float(v) for v in np.linspace(-1.0, 1.0, 9))
COLNEW_TOLS = (1e-6, 1e-8, 1e-10)
#: COLNEW's z(0) this far from ours (relative) is another extremal, not an inaccurate one.
OTHER = 1e-3
#: Achieved accuracy both solvers must meet, relative to max(|z|, 1).
TARGET = 1e-10
#: Tolerances of the reference solve, tightest first: the first that converges is the reference.
REFERENCE_TOLS = (1e-13, 1e-12, 1e-11)

#: Runs in COLNEW's venv: the peer module's make_problem and solve over every problem (given as
#: the keyword arguments of ``bb.Problem``, every field present), one JSON record per tol.
_COLNEW_DRIVER = """
import json, statistics, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
import colnew_peer
problems, tols, repeats = json.loads(sys.argv[2]), json.loads(sys.argv[3]), int(sys.argv[4])
for index, p in enumerate(problems):
    problem = colnew_peer.make_problem(p["alpha"], p["beta"], p["T"], p["x0"], p["xf"], p["Q"],
                                       p["R"])
    for tol in tols:
        times, z0, ok = [], None, True
        for k in range(repeats):
            start = time.perf_counter()
            try:
                solution = colnew_peer.solve(problem, tol)
            except Exception:
                ok = False
            times.append(time.perf_counter() - start)
            if not ok:
                break
            z0 = [float(v) for v in solution(np.array([0.0]))[0]]
        print(json.dumps({"index": index, "tol": tol, "converged": ok, "z0": z0,
                          "time_s": statistics.median(times)}), flush=True)
"""


def _progress(message: str) -> None:
    print(f"bench_map: {message}", file=sys.stderr, flush=True)


def _ours(x01: float, x03: float, repeats: int) -> dict:
    record = ours_record(bb.Problem(x0=(x01, 0.0, x03, 0.0)), repeats)
    return {"x0_1": x01, "x0_3": x03, **record}


def ours_record(problem: bb.Problem, repeats: int) -> dict:
    """The default solve of ``problem`` timed ``repeats`` times (once if it fails), with its
    error in z(0) against our solve at the tightest of REFERENCE_TOLS that converges."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        solution = bb.solve(problem)
        times.append(time.perf_counter() - start)
        if not solution.converged:
            break
    record = {"status": solution.status.value}
    record.update(time_s=statistics.median(times), converged=solution.converged)
    if solution.converged:
        # The tightest tol that converges: where |z| reaches 1e4-1e6 Newton's corrections stall
        # at a rounding floor of about 1e-12 (relative), so 1e-13 and even 1e-12 can be out of
        # reach; 1e-11 is still ten times tighter than the comparison's TARGET.
        for tol in REFERENCE_TOLS:
            reference = bb.solve(problem, tol=tol)
            if reference.converged:
                break
        scale = np.maximum(np.abs(reference.z0), 1.0)
        record.update(cost=solution.cost, z0=solution.z0.tolist(), method=solution.method)
        record.update(minimum=solution.minimum)
        record.update(error=float(np.max(np.abs(solution.z0 - reference.z0) / scale)))
        record.update(reference=reference.z0.tolist() if reference.converged else None)
    return record


def colnew_records(problems: list[dict], repeats: int) -> list[dict] | str:
    """COLNEW at each of COLNEW_TOLS on every problem (``bb.Problem``'s keyword arguments, every
    field present): one record per problem and tol, its ``index`` in ``problems``; or a
    sentence saying why COLNEW cannot run."""
    located = colnew_runner.locate()
    if isinstance(located, str):
        return located
    python, script = located
    argv = [str(python), "-c", _COLNEW_DRIVER, str(script.parent), json.dumps(problems)]
    argv += [json.dumps(list(COLNEW_TOLS)), str(repeats)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=3600, check=False)
    if done.returncode != 0:
        return f"COLNEW failed: {done.stderr.strip()[-500:]}"
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


def problem_fields(problem: bb.Problem) -> dict:
    """The fields COLNEW's driver needs, as plain numbers and lists."""
    fields = {name: float(getattr(problem, name)) for name in ("alpha", "beta", "T", "R")}
    fields.update({name: [float(v) for v in getattr(problem, name)] for name in ("x0", "xf", "Q")})
    return fields


def _colnew(points: list[tuple[float, float]], repeats: int) -> list[dict] | str:
    problems = [problem_fields(bb.Problem(x0=(x01, 0.0, x03, 0.0))) for x01, x03 in points]
    records = colnew_records(problems, repeats)
    if isinstance(records, str):
        return records
    for record in records:
        x01, x03 = points[record.pop("index")]
        record.update(x0_1=x01, x0_3=x03)
    return records


def best_colnew(runs: list[dict], reference: list[float] | None) -> dict | None:
    """COLNEW's fastest run within TARGET of our reference (None: none converged)."""
    converged = [run for run in runs if run["converged"]]
    if not converged:
        return None
    if reference is None:
        return {**min(converged, key=lambda run: run["time_s"]), "agrees": None}
    ref = np.asarray(reference)
    for run in converged:
        run["error"] = float(
            np.max(np.abs(np.asarray(run["z0"]) - ref) / np.maximum(np.abs(ref), 1.0))
        )
    meeting = [run for run in converged if run["error"] <= TARGET]
    if meeting:
        return {**min(meeting, key=lambda run: run["time_s"]), "agrees": True}
    return {**min(converged, key=lambda run: run["error"]), "agrees": False}


#: How one problem's runs compare (classify), as a table cell says it.
KINDS = {
    "unreferenced": "no reference",
    "short": "COLNEW short of the target",
    "other": "COLNEW: another z0",
    "only_ours": "COLNEW fails",
}


def classify(record: dict, best: dict | None) -> str:
    """How our run of a problem (ours_record) and COLNEW's best (best_colnew) compare: "ratio"
    (both converge to z(0) within TARGET of each other), "unreferenced" (both converge, our
    reference solve failed), "short" (COLNEW's z(0) is near ours but short of the target at every
    tol), "other" (COLNEW converges to another extremal), "only_ours", "only_colnew" or
    "both_fail"."""
    if record["converged"] and best is not None:
        if best["agrees"]:
            return "ratio"
        if best["agrees"] is None:
            return "unreferenced"
        return "short" if best.get("error", 1.0) < OTHER else "other"
    if record["converged"]:
        return "only_ours"
    return "only_colnew" if best is not None else "both_fail"


def run(repeats: int) -> dict:
    points = [(x01, x03) for x01 in X0_1 for x03 in X0_3]
    _progress(f"COLNEW on {len(points)} points")
    colnew = _colnew(points, repeats)
    _progress(f"ours on {len(points)} points")
    ours = []
    for i, (x01, x03) in enumerate(points):
        ours.append(_ours(x01, x03, repeats))
        if i % 13 == 12:
            _progress(f"{i + 1} of {len(points)}")
    record = bench_page.provenance()
    return {
        "provenance": record,
        "points": points,
        "ours": ours,
        "colnew": colnew,
        "repeats": repeats,
    }


def _summary(data: dict) -> tuple[list[str], dict]:
    lines: list[str] = []
    if isinstance(data["colnew"], str):
        return [data["colnew"]], {}
    by_point: dict[tuple[float, float], list[dict]] = {}
    for run in data["colnew"]:
        by_point.setdefault((run["x0_1"], run["x0_3"]), []).append(run)
    ratios: list[tuple[float, tuple[float, float]]] = []
    kinds: dict[str, list[tuple[float, float]]] = {}
    cells: dict[tuple[float, float], str] = {}
    total_ours = sum(record["time_s"] for record in data["ours"])
    total_colnew = 0.0
    for record in data["ours"]:
        key = (record["x0_1"], record["x0_3"])
        runs = by_point.get(key, [])
        total_colnew += min((run["time_s"] for run in runs), default=0.0)
        best = best_colnew(runs, record.get("reference"))
        kind = classify(record, best)
        ours_ms = record["time_s"] * 1e3
        if kind == "ratio":
            ratio = best["time_s"] / record["time_s"]  # type: ignore[index]
            ratios.append((ratio, key))
            cells[key] = f"{ours_ms:.1f} ({ratio:.2f}x)"
        elif kind in ("only_colnew", "both_fail"):
            cells[key] = (
                f"{record['status']} {ours_ms:.0f} ms"
                if kind == "only_colnew"
                else f"both fail ({ours_ms:.0f} ms)"
            )
        else:
            cells[key] = f"{ours_ms:.1f} ({KINDS[kind]})"
        kinds.setdefault(kind, []).append(key)
    header = "| x0_3 \\ x0_1 | " + " | ".join(f"{v:g}" for v in X0_1) + " |"
    lines += [
        "Our time in ms at each point (COLNEW's time / ours at equal achieved accuracy):",
        "",
        header,
        "|" + "---|" * (len(X0_1) + 1),
    ]
    for x03 in X0_3:
        row = [cells.get((x01, x03), "-") for x01 in X0_1]
        lines.append(f"| {x03:g} | " + " | ".join(row) + " |")
    values = [r for r, _ in ratios]
    only_ours, only_colnew = kinds.get("only_ours", []), kinds.get("only_colnew", [])
    other, short = kinds.get("other", []), kinds.get("short", [])
    both_fail, unreferenced = kinds.get("both_fail", []), kinds.get("unreferenced", [])
    summary = {
        "both_converge": len(ratios),
        "geometric_mean": math.exp(statistics.fmean(map(math.log, values))) if values else None,
        "worst": min(ratios) if ratios else None,
        "only_ours": only_ours,
        "only_colnew": only_colnew,
        "other_extremal": other,
        "colnew_short": short,
        "both_fail": both_fail,
        "total_ours_s": total_ours,
        "total_colnew_s": total_colnew,
    }
    lines += [
        "",
        "| | value |",
        "|---|---|",
        f"| points where both converge (to the same z0) | {summary['both_converge']} |",
        f"| COLNEW / ours there, geometric mean | {summary['geometric_mean']:.2f}x |"
        if values
        else "| geometric mean | - |",
        f"| worst | {summary['worst'][0]:.2f}x at x0 = {summary['worst'][1]} |"
        if ratios
        else "| worst | - |",
        f"| only we converge | {len(only_ours)} {only_ours} |",
        f"| only COLNEW converges | {len(only_colnew)} {only_colnew} |",
        f"| both converge, COLNEW short of the target at every tol | {len(short)} {short} |",
        f"| both converge, our reference solve failed | {len(unreferenced)} {unreferenced} |",
        f"| both converge, COLNEW to another z0 | {len(other)} {other} |",
        f"| both fail | {len(both_fail)} |",
        f"| whole map: ours / COLNEW (fastest tol) | {total_ours:.2f} s / {total_colnew:.2f} s |",
    ]
    return lines, summary


TITLE = "Far initial states: against COLNEW"
COMMAND = "tools/bench_map.py --docs docs/bench/map.md"


def render(data: dict) -> str:
    """The page's body (Markdown) from a run's results."""
    intro = (
        "The map of issue 24: x0 = (x0_1, 0, x0_3, 0), the paper's other settings; ours at "
        f"tol 1e-10 (default method), COLNEW at tol {', '.join(map(str, COLNEW_TOLS))}, each "
        f"point timed {data['repeats']} times (medians), compared at equal achieved accuracy "
        f"({TARGET:g} relative, against our solve at tol 1e-13, or 1e-12 or 1e-11 where the "
        "tighter one does not converge)."
    )
    lines, _ = _summary(data)
    return intro + "\n\n" + "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    description = (__doc__ or "").splitlines()[0]
    return bench_page.repeats_main(argv, description, run, render, TITLE, COMMAND)


if __name__ == "__main__":
    raise SystemExit(main())
