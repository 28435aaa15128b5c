"""Benchmark sweeps: throughput of ``solve_many`` on a value-function grid, against scipy.

Usage::

    .venv/bin/python tools/bench_sweep.py [--grid 81x41] [--repeats 3] [--scipy-sample 12]
                                          [--no-dask] [--json FILE] [--docs FILE]
    .venv/bin/python tools/bench_sweep.py --from-json FILE --docs FILE

The grid is the issue's: ``x0_1`` in [-4, 4] by ``x0_3`` in [-0.4, 0.4] (81 x 41 = 3321
points), the paper's other settings (T = 6, Q = 1, R = 1). Everything runs in this one
process (the Dask LocalCluster's two worker processes aside), one mode after another:

* cold serial: ``solve_many(workers=1, warm_start=False)``, i.e. ``solve`` on every point;
* warm serial: ``solve_many(workers=1)``, warm starts along the canonical path;
* warm, 2 threads: ``solve_many(workers=2)``;
* Dask: ``solve_many(client=...)`` on a LocalCluster on 127.0.0.1 with 2 single-threaded
  worker processes (started once, before timing; the first run is a warm-up);
* scipy: ``solve_bvp`` at tol 1e-10 (``tests/python/scipy_reference.py``, analytic
  Jacobians, the LQ initial guess) on a seeded random sample of the grid points, its
  mean time per point extrapolated to the grid;
* COLNEW, the paper's solver, cold (a linear initial guess) on every point at
  ``--colnew-tol`` (1e-8, where COLNEW's z(0) is already within about 1e-12 of the exact one
  on the paper's case), in its own venv (``tools/colnew_runner.py``); skipped with a message
  when it is not built (``bash ../shared/peers/colnew_build.sh``).

Each of our modes is timed ``--repeats`` times over the whole grid; the table shows the
median throughput (solves per second of wall-clock time) and ratios against cold serial
and against scipy. It also checks the modes agree: warm against cold, and scipy and COLNEW
against ours, as the largest relative difference of J* and z(0) over the points.

``--docs docs/bench/sweep.md`` writes the documentation site's page from the run (with the
machine, commit and date); ``--from-json`` writes it from a run saved with ``--json``, running
nothing.

Progress goes to stderr; the table to stdout.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import ballbeam_cpp as bb

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import bench_page  # noqa: E402  (tools/ is not a package)
import colnew_runner  # noqa: E402

TOL = 1e-10

#: The page's title, and the command that writes it.
PAGE_TITLE = "Sweeps: throughput"
PAGE_COMMAND = "tools/bench_sweep.py --docs docs/bench/sweep.md"


def _load_reference():
    name = "scipy_reference"
    path = ROOT / "tests" / "python" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _progress(message: str) -> None:
    print(f"bench_sweep: {message}", file=sys.stderr, flush=True)


def _grid(shape: tuple[int, int]) -> list[bb.Problem]:
    r = np.linspace(-4.0, 4.0, shape[0])
    theta = np.linspace(-0.4, 0.4, shape[1])
    return [bb.Problem(x0=(a, 0.0, b, 0.0)) for a in r for b in theta]


def _summary(solutions: list[bb.Solution]) -> dict:
    starts = [s.start for s in solutions]
    return {
        "failed": sum(not s.converged for s in solutions),
        "warm": starts.count("warm"),
        "cold": starts.count("cold"),
        "fallback": starts.count("fallback"),
        "mean_iterations": float(np.mean([s.iterations for s in solutions])),
        "median_solve_ms": 1e3 * float(np.median([s.solve_time_s for s in solutions])),
    }


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1.0)))


def _agreement(mine: list[bb.Solution], other: list[bb.Solution]) -> dict:
    both = [(m, o) for m, o in zip(mine, other) if m.converged and o.converged]
    cost = np.array([[m.cost, o.cost] for m, o in both])
    z0 = np.array([[m.z0, o.z0] for m, o in both])
    return {"cost": _relative(cost[:, 0], cost[:, 1]), "z0": _relative(z0[:, 0], z0[:, 1])}


def _time_mode(name: str, problems, repeats: int, **options) -> dict:
    throughputs, solutions = [], None
    for repeat in range(repeats):
        started = time.perf_counter()
        solutions = bb.solve_many(problems, tol=TOL, progress=False, **options)
        elapsed = time.perf_counter() - started
        throughputs.append(len(problems) / elapsed)
        _progress(f"{name} {repeat + 1}/{repeats}: {elapsed:.2f} s ({throughputs[-1]:.1f}/s)")
    return {
        "mode": name,
        "throughputs": throughputs,
        "median_per_s": statistics.median(throughputs),
        "solutions": solutions,
        **_summary(solutions),
    }


def _dask_client():
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        _progress('Dask is not installed (pip install "ballbeam-cpp[dask]"): skipped')
        return None, None
    cluster = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",  # a free port: 8787 may be taken
    )
    return cluster, Client(cluster)


def _scipy_sample(ref, problems, size: int, seed: int = 20261212) -> dict:
    rng = np.random.default_rng(seed)
    picked = sorted(rng.choice(len(problems), size=min(size, len(problems)), replace=False))
    times, results = [], []
    for k, index in enumerate(picked):
        p = problems[index]
        started = time.perf_counter()
        result = ref.reference_solve(
            p.alpha, p.beta, p.T, p.x0, p.xf, p.Q, p.R, tol=TOL, max_nodes=200_000
        )
        times.append(time.perf_counter() - started)
        results.append(result)
        _progress(f"scipy {k + 1}/{len(picked)}: {times[-1]:.2f} s")
    return {"indices": [int(i) for i in picked], "times": times, "results": results}


def _colnew_grid(shape: tuple[int, int], tol: float) -> dict | None:
    """COLNEW cold on every grid point (same grid and order as ``_grid``), or None."""
    located = colnew_runner.locate()
    if isinstance(located, str):
        _progress(located)
        return None
    _progress(f"COLNEW cold on {shape[0]} x {shape[1]} points at tol {tol:g}")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "colnew.npz"
        grid = ["--grid", f"{shape[0]}x{shape[1]}", "--out", str(out)]
        (record,) = colnew_runner.run("grid", {}, [tol], repeat=1, extra=grid)
        with np.load(out) as data:
            z0 = data["z0"].reshape(-1, 8)
    return {"tol": tol, "per_s": record["solves_per_s"], "converged": record["converged"], "z0": z0}


def _colnew_agreement(colnew: dict, solutions: list[bb.Solution]) -> dict:
    both = [(s.z0, z) for s, z in zip(solutions, colnew["z0"]) if s.converged and np.isfinite(z[0])]
    ours = np.array([a for a, _ in both])
    theirs = np.array([b for _, b in both])
    return {"z0": _relative(ours, theirs), "points": len(both)}


def _modes_table(document: dict) -> str:
    """The throughput of each mode, scipy's and COLNEW's, as a Markdown table."""
    cold_per_s, scipy_per_s = document["modes"][0]["median_per_s"], document["scipy"]["per_s"]
    rows = [
        [
            mode["mode"],
            f"{mode['median_per_s']:.1f}",
            f"{mode['median_per_s'] / cold_per_s:.2f}x",
            f"{mode['median_per_s'] / scipy_per_s:.0f}x",
            mode["failed"],
            f"{mode['warm']}/{mode['cold']}/{mode['fallback']}",
            f"{mode['mean_iterations']:.2f}",
            mode.get("identical_to_warm_serial", "-"),
        ]
        for mode in document["modes"]
    ]
    sampled = len(document["scipy"]["indices"])
    scipy_name = f"scipy solve_bvp (sample of {sampled}, extrapolated)"
    rows.append(
        [scipy_name, f"{scipy_per_s:.2f}", f"{scipy_per_s / cold_per_s:.3f}x", "1x", *"----"]
    )
    colnew = document["colnew"]
    if colnew is not None:
        per_s = colnew["per_s"]
        failed = document["grid"][0] * document["grid"][1] - colnew["converged"]
        name = f"COLNEW cold, tol {colnew['tol']:g} (one run)"
        ratios = [f"{per_s / cold_per_s:.2f}x", f"{per_s / scipy_per_s:.0f}x"]
        rows.append([name, f"{per_s:.1f}", *ratios, failed, *"---"])
    header = ["mode", "solves/s (median)", "vs cold serial", "vs scipy", "failed"]
    header += ["warm/cold/fallback", "mean Newton its", "identical to warm serial"]
    return bench_page.table(header, rows)


def _findings(document: dict) -> list[str]:
    """The run's ratios and agreements, one sentence each."""
    cold, warm, threads = document["modes"][:3]
    found = []
    colnew, agreement = document["colnew"], document["colnew_vs_ours"]
    if colnew is None:
        found.append(
            "COLNEW was not built: its row is skipped (bash ../shared/peers/colnew_build.sh)"
        )
    else:
        ratios = ", ".join(
            f"{m['mode']} {m['median_per_s'] / colnew['per_s']:.2f}x" for m in document["modes"]
        )
        found.append(f"ours / COLNEW (cold, tol {colnew['tol']:g}) throughput: {ratios}")
        found.append(
            f"ours (warm serial) vs COLNEW: max relative difference of z(0) {agreement['z0']:.2g} "
            f"over {agreement['points']} points converged by both"
        )
    speed_up = warm["median_per_s"] / cold["median_per_s"]
    found.append(
        f"warm starts cut the wall time per point {speed_up:.2f}x"
        f" ({1e3 / cold['median_per_s']:.1f} ms cold, {1e3 / warm['median_per_s']:.1f} ms warm;"
        f" median solve_time_s {cold['median_solve_ms']:.2f} ms cold,"
        f" {warm['median_solve_ms']:.2f} ms warm)"
    )
    found.append(f"2 threads / 1 thread: {threads['median_per_s'] / warm['median_per_s']:.2f}x")
    found.append(
        f"warm vs cold: max relative difference J* {document['warm_vs_cold']['cost']:.2g}, "
        f"z(0) {document['warm_vs_cold']['z0']:.2g}"
    )
    scipy, versus = document["scipy"], document["scipy_vs_ours"]
    found.append(
        f"ours vs scipy on the sample ({versus['converged']} converged): J* {versus['cost']:.2g}, "
        f"z(0) {versus['z0']:.2g}; scipy mean {1e3 / scipy['per_s']:.0f} ms, median "
        f"{1e3 * statistics.median(scipy['times']):.0f} ms per point"
    )
    return found


def _report(document: dict) -> str:
    """A run's results in Markdown: what ran, the table, the findings."""
    rows, columns = document["grid"]
    what = f"{rows} x {columns} grid over (x0_1, x0_3), T = 6, tol {document['tol']:g}"
    if document["cold_points"] < rows * columns:
        what += f"; cold serial timed on a random sample of {document['cold_points']} points"
    findings = "\n".join(f"- {line}" for line in _findings(document))
    return f"{what}.\n\n{_modes_table(document)}\n\n{findings}"


def page(document: dict) -> str:
    """The docs page's body (Markdown) from a run's results (the ``--json`` document)."""
    return (
        "Throughput of `solve_many` on the value-function grid, `x0_1` in [-4, 4] by `x0_3` in "
        "[-0.4, 0.4] (the paper's other settings), in one process: cold serial (every point by "
        "`solve`), warm serial, warm in 2 threads, a Dask `LocalCluster` of 2 single-threaded "
        "workers on 127.0.0.1 (unless skipped), scipy's `solve_bvp` (tol 1e-10) on a seeded "
        "sample of the points, extrapolated from its mean time per point, and COLNEW, the "
        "paper's solver, cold on every point (when it is built). Each of our modes is timed "
        "over the whole grid; the table gives the medians. {doc}`../design-batch` explains "
        "the warm starts.\n\n" + _report(document)
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", default="81x41", help="points in x0_1 x x0_3 (81x41)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per mode (3)")
    parser.add_argument("--scipy-sample", type=int, default=12, help="scipy points (12)")
    parser.add_argument(
        "--cold-sample",
        type=int,
        help="time cold serial on a seeded random sample of this many points (cold solves "
        "are independent, so the sample's throughput estimates the grid's); default: all",
    )
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster")
    parser.add_argument(
        "--colnew-tol", type=float, default=1e-8, help="COLNEW's tolerance on the grid (1e-8)"
    )
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    bench_page.add_arguments(parser)
    args = parser.parse_args(argv)
    if bench_page.page_only(args, parser, page, PAGE_TITLE, PAGE_COMMAND):
        return 0
    record = bench_page.provenance()
    shape = tuple(int(n) for n in args.grid.lower().split("x"))
    if len(shape) != 2 or min(shape) < 1 or args.repeats < 1 or args.scipy_sample < 1:
        parser.error("--grid is NxM with N, M >= 1; --repeats and --scipy-sample >= 1")
    problems = _grid(shape)
    _progress(f"{len(problems)} points, {args.repeats} repeats per mode")

    bb.solve_many(problems[:32], tol=TOL, progress=False)  # warm-up: imports, first calls
    cold_points = problems
    if args.cold_sample is not None and args.cold_sample < len(problems):
        rng = np.random.default_rng(20261213)
        picked = sorted(rng.choice(len(problems), size=args.cold_sample, replace=False))
        cold_points = [problems[i] for i in picked]
    modes = [
        _time_mode("cold serial", cold_points, args.repeats, workers=1, warm_start=False),
        _time_mode("warm serial", problems, args.repeats, workers=1),
        _time_mode("warm, 2 threads", problems, args.repeats, workers=2),
    ]
    cluster, client = (None, None) if args.no_dask else _dask_client()
    if client is not None:
        try:
            bb.solve_many(problems[:64], tol=TOL, client=client, progress=False)  # warm-up
            modes.append(_time_mode("Dask, 2 workers", problems, args.repeats, client=client))
        finally:
            client.close()
            cluster.close()

    colnew = _colnew_grid(shape, args.colnew_tol)
    ref = _load_reference()
    sample = _scipy_sample(ref, problems, args.scipy_sample)
    # Throughput is points over total time, so scipy's is extrapolated from the sample's mean
    # time per point (its median would flatter scipy: its hard points take seconds).
    scipy_per_s = len(sample["times"]) / sum(sample["times"])
    cold = modes[0]
    warm = modes[1]
    for mode in modes[1:]:
        same = all(
            np.array_equal(a.z0, b.z0) and a.cost == b.cost
            for a, b in zip(mode["solutions"], warm["solutions"])
        )
        mode["identical_to_warm_serial"] = same if mode is not warm else True
    warm_by_problem = dict(zip(problems, warm["solutions"]))
    warm_vs_cold = _agreement(
        [warm_by_problem[s.problem] for s in cold["solutions"]], cold["solutions"]
    )
    scipy_costs = [
        (warm["solutions"][i].cost, r["cost"], warm["solutions"][i].z0, np.asarray(r["z0"]))
        for i, r in zip(sample["indices"], sample["results"])
        if r["success"] and warm["solutions"][i].converged
    ]
    scipy_vs_ours = {
        "cost": max(abs(a - b) / max(abs(b), 1.0) for a, b, _, _ in scipy_costs),
        "z0": max(
            float(np.max(np.abs(za - zb) / np.maximum(np.abs(zb), 1.0)))
            for _, _, za, zb in scipy_costs
        ),
        "converged": f"{len(scipy_costs)}/{len(sample['indices'])}",
    }

    colnew_vs_ours = None if colnew is None else _colnew_agreement(colnew, warm["solutions"])
    document = {
        "grid": list(shape),
        "tol": TOL,
        "cold_points": len(cold_points),
        "modes": [{k: v for k, v in m.items() if k != "solutions"} for m in modes],
        "scipy": {
            "per_s": scipy_per_s,
            "times": sample["times"],
            "indices": sample["indices"],
        },
        "warm_vs_cold": warm_vs_cold,
        "scipy_vs_ours": scipy_vs_ours,
        "colnew": None
        if colnew is None
        else {"tol": colnew["tol"], "per_s": colnew["per_s"], "converged": colnew["converged"]},
        "colnew_vs_ours": colnew_vs_ours,
        "provenance": record,
    }
    print(_report(document))
    print(
        f"\n{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, ballbeam-cpp {bb.__version__}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(document, indent=2), encoding="utf-8")
    if args.docs:
        bench_page.write_page(args.docs, PAGE_TITLE, PAGE_COMMAND, document, page(document))
    return 0


if __name__ == "__main__":
    sys.exit(main())
