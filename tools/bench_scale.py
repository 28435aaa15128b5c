"""Benchmark a sweep's scaling: peak memory, throughput and table writing against grid size.

Usage::

    .venv/bin/python tools/bench_scale.py [--grid 401x251] [--sizes 41x21,81x41,161x101]
                                          [--formats csv,npz,parquet] [--workers 2]
                                          [--json FILE] [--docs FILE]
    .venv/bin/python tools/bench_scale.py --from-json FILE --docs FILE

Each sweep runs in a child process of its own, ``run_sweep(..., in_memory=False)`` as
``ballbeam-cpp sweep`` runs it, over ``x0_1`` in [-3, 3] by ``x0_3`` in [-0.3, 0.3] at the
paper's other settings, with shooting at the default tol. The child reports the wall-clock
time of the sweep, and the time spent writing the table: appending rows to the journal
(``Table.add``) and writing the table out at the end (``Table.write``). The child reports its own
peak resident set (``getrusage(RUSAGE_SELF)``: without a Dask cluster's worker processes).

- ``--sizes`` are the grids of issue 14's table (861, 3 321 and 16 261 points), in every
  format, so that the growth per point shows.
- With Dask installed (``--no-dask`` skips it), the ``--sizes`` grids again as CSV with the
  scheduler and ``--workers`` single-threaded workers in processes of their own
  (``SubprocessCluster``), as on a cluster: the peak of the client, the process that runs
  the sweep and writes the table.
- ``--grid`` is the large one (at least 100 000 points), in every format: throughput, peak
  resident set, table size and the writing's share of the run.

Progress goes to stderr, the tables to stdout; ``--docs docs/bench/scale.md`` writes the
documentation site's page.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import bench_page  # noqa: E402  (tools/ is not a package)

TITLE = "Sweeps: memory and table writing at scale"
COMMAND = "tools/bench_scale.py --docs docs/bench/scale.md"

#: The child: one sweep, timed, with the time in the table's two writing methods summed.
_CHILD = textwrap.dedent(
    """
    import json, resource, sys, time
    import numpy as np
    import ballbeam_cpp as bb
    from ballbeam_cpp import _table

    n1, n2, output, workers = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
    client = None
    if sys.argv[5] == "dask":  # scheduler and workers in processes of their own, as on a cluster
        from dask.distributed import Client
        from distributed.deploy.subprocess import SubprocessCluster

        cluster = SubprocessCluster(
            host="127.0.0.1", n_workers=workers, threads_per_worker=1, dashboard_address=":0"
        )
        client = Client(cluster)
        client.wait_for_workers(workers)
    spent = {"add": 0.0, "write": 0.0}

    def timed(name, method):
        def wrapper(*args, **kwargs):
            started = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - started
        return wrapper

    _table.Table.add = timed("add", _table.Table.add)
    _table.Table.write = timed("write", _table.Table.write)
    vary = {"x0_1": np.linspace(-3, 3, n1), "x0_3": np.linspace(-0.3, 0.3, n2)}
    started = time.perf_counter()
    result = bb.run_sweep(
        bb.Problem(), vary, output, workers=workers, client=client, progress=False,
        in_memory=False,
    )
    elapsed = time.perf_counter() - started
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # this process's only
    print(json.dumps({"elapsed_s": elapsed, "failed": result.failed, "peak": peak, **spent}))
    if client is not None:
        client.close()
        cluster.close()
    """
)


def _grid(text: str) -> tuple[int, int]:
    first, _, second = text.partition("x")
    return int(first), int(second)


def run_one(
    grid: tuple[int, int], suffix: str, workers: int, folder: Path, dask: bool = False
) -> dict[str, Any]:
    """One sweep in a child process: its times, peak resident set and table size."""
    output = folder / f"sweep_{grid[0]}x{grid[1]}.{suffix}"
    mode = "dask" if dask else "threads"
    command = [sys.executable, "-c", _CHILD, *map(str, (*grid, output, workers)), mode]
    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(command, stdout=subprocess.PIPE, env=environment, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"the sweep {grid} ({suffix}, {mode}) failed")
    record = json.loads(done.stdout.decode().strip().splitlines()[-1])
    points = grid[0] * grid[1]
    record.update(
        grid=list(grid),
        points=points,
        format=suffix,
        workers=workers,
        mode=mode,
        peak_rss_bytes=record.pop("peak"),
        table_bytes=output.stat().st_size,
    )
    output.unlink()
    record["per_s"] = points / record["elapsed_s"]
    record["write_share"] = (record["add"] + record["write"]) / record["elapsed_s"]
    print(
        f"{points:>8} points {suffix:>7}: {record['elapsed_s']:.1f} s, "
        f"{record['peak_rss_bytes'] / 2**20:.0f} MB peak, "
        f"writing {100 * record['write_share']:.2f} %",
        file=sys.stderr,
        flush=True,
    )
    return record


def _label(suffix: str, mode: str) -> str:
    return suffix if mode == "threads" else f"{suffix}, Dask client"


def render(document: dict[str, Any]) -> str:
    """The page's body: the growth table and the large grid's table."""

    def mb(value: int) -> str:
        return f"{value / 2**20:.0f} MB"

    formats = document["formats"]
    columns = [(suffix, "threads") for suffix in formats]
    if any(run.get("mode") == "dask" for run in document["runs"]):
        columns.append(("csv", "dask"))

    def run_of(grid: list[int], suffix: str, mode: str) -> dict[str, Any] | None:
        for run in document["runs"]:
            if (
                run["grid"] == grid
                and run["format"] == suffix
                and run.get("mode", "threads") == mode
            ):
                return run
        return None

    growth_rows = []
    for grid in document["sizes"]:
        cells = [f"{grid[0]} x {grid[1]}", f"{grid[0] * grid[1]:,}"]
        for suffix, mode in columns:
            run = run_of(grid, suffix, mode)
            cells.append("-" if run is None else mb(run["peak_rss_bytes"]))
        growth_rows.append(cells)
    per_point = []
    for suffix, mode in columns:
        runs = [run_of(grid, suffix, mode) for grid in document["sizes"]]
        ends = sorted((r for r in runs if r is not None), key=lambda r: r["points"])
        if len(ends) >= 2:
            slope = (ends[-1]["peak_rss_bytes"] - ends[0]["peak_rss_bytes"]) / (
                ends[-1]["points"] - ends[0]["points"]
            )
            per_point.append(f"{_label(suffix, mode)} {slope:.0f} bytes")
    large = [run_of(document["grid"], suffix, "threads") for suffix in formats]
    large_rows = [
        (
            run["format"],
            f"{run['points']:,}",
            f"{run['per_s']:.0f}",
            mb(run["peak_rss_bytes"]),
            f"{run['table_bytes'] / 2**20:.1f} MB",
            f"{run['write'] + run['add']:.2f} s",
            f"{100 * run['write_share']:.2f} %",
            str(run["failed"]),
        )
        for run in large
        if run is not None
    ]
    header = ("format", "points", "points/s", "peak RSS", "table", "writing", "share", "failed")
    return "\n".join(
        [
            f"Shooting at the default tol, {document['workers']} worker threads, "
            "`run_sweep(..., in_memory=False)` as `ballbeam-cpp sweep` runs it, over `x0_1` in "
            "[-3, 3] by `x0_3` in [-0.3, 0.3]; each sweep in a process of its own, which "
            "reports its peak resident set (`getrusage(RUSAGE_SELF)`). The Dask column is "
            "the client's (the process that runs the sweep and writes the table), with the "
            "scheduler and "
            f"{document['workers']} single-threaded workers in processes of their own "
            "(`SubprocessCluster`), as on a cluster.",
            "",
            "## Peak memory against grid size",
            "",
            bench_page.table(("grid", "points", *(_label(*c) for c in columns)), growth_rows),
            "",
            "Growth of the peak per point, smallest to largest grid: " + ", ".join(per_point) + ".",
            "",
            f"## A grid of {document['grid'][0] * document['grid'][1]:,} points",
            "",
            bench_page.table(header, large_rows),
            "",
            "Writing is the time in `Table.add` (rows appended to the journal) and `Table.write` "
            "(the table written out once at the end), as a share of the sweep's wall-clock time.",
        ]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", default="401x251", help="the large grid (default 401x251)")
    parser.add_argument("--sizes", default="41x21,81x41,161x101", help="the growth grids")
    parser.add_argument("--formats", default="csv,npz,parquet", help="table formats")
    parser.add_argument("--workers", type=int, default=2, help="worker threads")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask client's runs")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also save the results")
    bench_page.add_arguments(parser)
    args = parser.parse_args()
    if bench_page.page_only(args, parser, render, TITLE, COMMAND):
        return
    formats = args.formats.split(",")
    sizes = [list(_grid(text)) for text in args.sizes.split(",") if text]
    grid = list(_grid(args.grid))
    document: dict[str, Any] = {
        "provenance": bench_page.provenance(),
        "grid": grid,
        "sizes": sizes,
        "formats": formats,
        "workers": args.workers,
        "runs": [],
    }
    started = time.monotonic()
    with tempfile.TemporaryDirectory(
        dir=ROOT / "build" if (ROOT / "build").is_dir() else None
    ) as folder:
        runs = [(each, suffix, False) for each in [*sizes, grid] for suffix in formats]
        if not args.no_dask and importlib.util.find_spec("distributed") is not None:
            runs[len(sizes) * len(formats) : len(sizes) * len(formats)] = [
                (each, "csv", True) for each in sizes
            ]
        elif not args.no_dask:
            print("Dask is not installed: its runs are skipped", file=sys.stderr)
        for each, suffix, dask in runs:
            grid_of = (each[0], each[1])
            document["runs"].append(run_one(grid_of, suffix, args.workers, Path(folder), dask))
    document["total_s"] = time.monotonic() - started
    print(render(document))
    if args.json is not None:
        args.json.write_text(json.dumps(document, indent=1), encoding="utf-8")
    if args.docs is not None:
        bench_page.write_page(args.docs, TITLE, COMMAND, document, render(document))


if __name__ == "__main__":
    main()
