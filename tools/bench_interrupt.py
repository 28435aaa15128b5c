"""Benchmark stopping: how long after Ctrl-C, a cancel token or max_time a solve returns.

Usage::

    .venv/bin/python tools/bench_interrupt.py [--repeats 7] [--json FILE] [--docs FILE]
    .venv/bin/python tools/bench_interrupt.py --from-json FILE --docs FILE

``--docs docs/bench/interrupt.md`` writes the documentation site's page from the run (with
the machine, commit and date); ``--from-json`` writes it from a run saved with ``--json``,
running nothing.

The tests (tests/python/test_interrupt.py, tests/cpp/test_stop.cpp) check promptness by
counting work: a stop is seen at the next poll, and nothing runs after it. This measures
what that means in wall-clock milliseconds on this machine, in one process, for each
method on long solves like the tests' (T = 20, x0 = (-3, .5, .3, -.5), Q = (10, 1, 10, 1):
shooting and the hybrid with R = 0.01, 4.5 s and 1.1 s; collocation with R = 0.1 and mesh
refinement from 400 intervals, 3.2 s). The tests' hybrid uses R = 0.003 (2.3 s) instead, so
that its stopped-work check keeps a factor of 2; a stop's latency does not depend on R:

* Ctrl-C: ``_thread.interrupt_main()`` from a timer thread after a delay, to ``solve``
  raising KeyboardInterrupt in the main thread;
* cancel: ``CancelToken.set()`` from the main thread, to the solve returning in a worker
  thread;
* max_time: a limit of 50 ms, to the solve returning (the overrun past the limit).

Each is repeated ``--repeats`` times with delays spread over 0.05-0.5 s into the solve,
and the table shows the median and the largest latency. Progress goes to stderr; the table
to stdout.
"""

from __future__ import annotations

import _thread
import argparse
import json
import os
import platform
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any

import ballbeam_cpp as bb

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_page  # tools/ is not a package: found through sys.path

HARD = bb.Problem(T=20.0, x0=(-3.0, 0.5, 0.3, -0.5), Q=(10.0, 1.0, 10.0, 1.0), R=0.1)
CASES: dict[str, tuple[bb.Problem, dict[str, Any]]] = {
    "shooting": (HARD.replace(R=0.01), {}),
    "collocation": (HARD, {"intervals": 400, "mesh_tol": 1e-10}),
    "hybrid": (HARD.replace(R=0.01), {}),
}
MAX_TIME_S = 0.05

#: The page's title, and the command that writes it.
PAGE_TITLE = "Stopping a solve: latency"
PAGE_COMMAND = "tools/bench_interrupt.py --docs docs/bench/interrupt.md"


def _progress(message: str) -> None:
    print(f"bench_interrupt: {message}", file=sys.stderr, flush=True)


def _delays(repeats: int) -> list[float]:
    """Interrupt delays spread over 0.05-0.5 s, inside every case's solve."""
    if repeats == 1:
        return [0.25]
    return [0.05 + 0.45 * i / (repeats - 1) for i in range(repeats)]


def ctrl_c_latency(
    problem: bb.Problem, method: str, options: dict[str, Any], delay: float
) -> float:
    fired: list[float] = []

    def fire() -> None:
        fired.append(time.perf_counter())
        _thread.interrupt_main()

    timer = threading.Timer(delay, fire)
    timer.start()
    try:
        bb.solve(problem, method, **options)
    except KeyboardInterrupt:
        returned = time.perf_counter()
    else:
        raise RuntimeError(f"{method}: the solve finished before the interrupt at {delay} s")
    finally:
        timer.cancel()
        timer.join()
    return returned - fired[0]


def cancel_latency(
    problem: bb.Problem, method: str, options: dict[str, Any], delay: float
) -> float:
    token = bb.CancelToken()
    done: list[tuple[float, bb.Solution]] = []

    def run() -> None:
        solution = bb.solve(problem, method, cancel=token, **options)
        done.append((time.perf_counter(), solution))

    worker = threading.Thread(target=run)
    worker.start()
    time.sleep(delay)
    cancelled = time.perf_counter()
    token.set()
    worker.join()
    returned, solution = done[0]
    if solution.status is not bb.Status.interrupted:
        raise RuntimeError(f"{method}: the solve ended {solution.status} before the cancel")
    return returned - cancelled


def max_time_overrun(problem: bb.Problem, method: str, options: dict[str, Any]) -> float:
    started = time.perf_counter()
    solution = bb.solve(problem, method, max_time=MAX_TIME_S, **options)
    took = time.perf_counter() - started
    if solution.status is not bb.Status.time_limit:
        raise RuntimeError(f"{method}: ended {solution.status}, not at the time limit")
    return took - MAX_TIME_S


def _table(document: dict[str, Any]) -> str:
    """The latencies of a run's results as a Markdown table, in ms: median (largest)."""
    rows = [
        [method]
        + [f"{1e3 * statistics.median(v):.1f} ({1e3 * max(v):.1f})" for v in measures.values()]
        for method, measures in document["latency_s"].items()
    ]
    header = ["method", "Ctrl-C to `KeyboardInterrupt`", "`cancel.set()` to return"]
    header.append(f"`max_time={document['max_time_s']:g}` overrun")
    return bench_page.table(header, rows)


def page(document: dict[str, Any]) -> str:
    """The docs page's body (Markdown) from a run's results (the ``--json`` document)."""
    return "\n\n".join(
        [
            "How long after Ctrl-C, a `CancelToken` or `max_time` a solve returns, on long solves "
            "like the tests' (T = 20, x0 = (-3, .5, .3, -.5), Q = (10, 1, 10, 1); R = 0.01 for "
            "shooting and the hybrid, collocation with R = 0.1 refined from 400 intervals), with "
            "the interrupts spread over 0.05-0.5 s into the solve. The tests count polls instead "
            "(`tests/cpp/test_stop.cpp`); {doc}`../guide/stopping` says where each method polls.",
            f"Milliseconds, median (largest) of {document['repeats']} runs:",
            _table(document),
        ]
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7, help="runs of each measure (7)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also save results as JSON")
    bench_page.add_arguments(parser)
    args = parser.parse_args(argv)
    if bench_page.page_only(args, parser, page, PAGE_TITLE, PAGE_COMMAND):
        return 0
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    record = bench_page.provenance()

    results: dict[str, dict[str, list[float]]] = {}
    for method, (problem, options) in CASES.items():
        _progress(f"{method}: a warm-up solve")
        bb.solve(problem, method, **options)
        measures: dict[str, list[float]] = {"ctrl_c": [], "cancel": [], "max_time": []}
        for i, delay in enumerate(_delays(args.repeats)):
            _progress(f"{method}: run {i + 1}/{args.repeats} (delay {delay:.2f} s)")
            measures["ctrl_c"].append(ctrl_c_latency(problem, method, options, delay))
            measures["cancel"].append(cancel_latency(problem, method, options, delay))
            measures["max_time"].append(max_time_overrun(problem, method, options))
        results[method] = measures

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    document = {
        "repeats": args.repeats,
        "max_time_s": MAX_TIME_S,
        "load_average": load,
        "latency_s": results,
        "provenance": record,
    }
    print(f"Stop latency, ms: median (largest) of {args.repeats} runs\n")
    print(_table(document))
    print(f"\n{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load {load:.1f}")
    if args.json:
        args.json.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    if args.docs:
        bench_page.write_page(args.docs, PAGE_TITLE, PAGE_COMMAND, document, page(document))
    return 0


if __name__ == "__main__":
    sys.exit(main())
