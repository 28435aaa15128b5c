"""Collocation and hybrid batches in worker processes: the same results whatever the number
of workers, and every way of stopping early (closing the stream, Ctrl-C, a killed worker, a
chunk that raises) ends the workers without a hang.

Collocation holds one process-wide mutex around Ipopt/MUMPS, so ``workers > 1`` runs those
batches in processes (docs/design-batch.md, "Worker processes"). What is checked is the
outcome (results bit for bit, exceptions, processes gone), never wall-clock time; a hang is
bounded by the ``timeout`` marks.
"""

from __future__ import annotations

import _thread
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from paper import default_sigint, interrupt_after, same_columns, wait_for_rows

from ballbeam_cpp import (
    Problem,
    Solution,
    controllers,
    rate_controllers,
    read_sweep,
    run_sweep,
    solve_many,
)
from ballbeam_cpp import batch as batch_module
from ballbeam_cpp.rating import MAP_COLUMNS
from ballbeam_cpp.sweep import COLUMNS

#: Eight points of a limited problem (umax = 1.5 binds near the start for x0_1 >= 1):
#: collocation's, on a small mesh (40 intervals: 30 ms a solve on the development machine).
LIMITED = Problem(umax=1.5)
X0_1 = tuple(np.linspace(1.0, 3.0, 8))
SMALL = {"intervals": 40}
#: Two points a chunk: four chunks, so that both workers have two.
CHUNK = 2

#: Collocation solves of about 3 s to interrupt or kill (test_interrupt.py's LONG collocation:
#: 10 Ipopt solves of at most 1334 intervals); the interrupt or kill comes well inside them.
HARD = Problem(T=20.0, x0=(-3.0, 0.5, 0.3, -0.5), Q=(10.0, 1.0, 10.0, 1.0), R=0.1)
HARD_OPTIONS: dict[str, Any] = {"intervals": 400, "mesh_tol": 1e-10}
DELAY_S = 0.5

#: Every sweep column but the wall-clock time is reproducible bit for bit.
REPRODUCIBLE = [name for name, _ in COLUMNS if name != "solve_time_s"]


@pytest.fixture
def started(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The worker processes the batches of a test start (``multiprocessing`` Process objects)."""
    processes: list[Any] = []

    class Recorded(batch_module._Worker):
        def __init__(self, *args: Any) -> None:
            super().__init__(*args)
            processes.append(self.process)

    monkeypatch.setattr(batch_module, "_Worker", Recorded)
    return processes


def _gone(pid: int) -> bool:
    """Whether no process ``pid`` exists (a worker that was joined has been reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def _all_gone(processes: list[Any]) -> None:
    assert processes, "no worker process was started"
    assert all(_gone(process.pid) for process in processes)


def _same_solutions(a: list[Solution], b: list[Solution]) -> None:
    assert len(a) == len(b)
    for left, right in zip(a, b):
        assert left.problem == right.problem
        assert left.status == right.status and left.start == right.start
        assert np.array_equal(left.z0, right.z0)
        assert left.cost == right.cost
        assert np.array_equal(left.t, right.t) and np.array_equal(left.x, right.x)


def _same_tables(a: Any, b: Any, names: list[str] = REPRODUCIBLE) -> None:
    same_columns(a, b, names)


def _after(delay: float, action: Any) -> threading.Timer:
    timer = threading.Timer(delay, action)
    timer.start()
    return timer


# -- the same results whatever the number of workers --------------------------------------


def test_solve_many_collocation_in_processes_is_bit_identical(started: list[Any]) -> None:
    problems = [LIMITED.replace(x0=(x, 0.0, 0.0, 0.0)) for x in X0_1]
    one = solve_many(problems, "collocation", workers=1, chunk_size=CHUNK, progress=False, **SMALL)
    assert not started  # one worker: threads
    two = solve_many(problems, "collocation", workers=2, chunk_size=CHUNK, progress=False, **SMALL)
    assert len(started) == 2
    assert all(s.converged and s.method == "collocation" for s in two)
    _same_solutions(one, two)
    _all_gone(started)


def test_collocation_sweep_in_processes_is_bit_identical(
    tmp_path: Path, started: list[Any]
) -> None:
    def sweep(workers: int) -> Any:
        path = tmp_path / f"sweep{workers}.csv"
        options = {"workers": workers, "chunk_size": CHUNK, "progress": False, **SMALL}
        return run_sweep(LIMITED, {"x0_1": X0_1}, path, "collocation", **options)

    one, two = sweep(1), sweep(2)
    assert len(started) == 2
    assert one.failed == 0
    _same_tables(one, two)
    _same_tables(read_sweep(tmp_path / "sweep2.csv"), one)


def test_hybrid_sweep_in_processes_is_bit_identical(tmp_path: Path, started: list[Any]) -> None:
    # The hybrid polishes by shooting, which models no limits: the paper's problem, 4 points.
    vary = {"x0_1": X0_1[::2]}

    def sweep(workers: int) -> Any:
        options = {"workers": workers, "chunk_size": CHUNK, "progress": False}
        return run_sweep(Problem(), vary, tmp_path / f"hybrid{workers}.csv", "hybrid", **options)

    one, two = sweep(1), sweep(2)
    assert len(started) == 2
    # Each chunk's first point is a cold hybrid solve, the second warm shooting.
    assert one.failed == 0 and list(one["start"]) == ["cold", "warm"] * 2
    _same_tables(one, two)


# -- stopping early -----------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_closing_the_stream_early_ends_the_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, started: list[Any]
) -> None:
    # The sweep raises KeyboardInterrupt after its first chunk is in the table.
    interrupt_after(monkeypatch, 1)
    path = tmp_path / "sweep.csv"
    options = {"workers": 2, "chunk_size": CHUNK, "progress": False, **SMALL}
    with pytest.raises(KeyboardInterrupt):
        run_sweep(LIMITED, {"x0_1": X0_1}, path, "collocation", **options)
    _all_gone(started)
    assert len(read_sweep(path)) == CHUNK


@pytest.mark.timeout(60)
def test_ctrl_c_terminates_running_solves(started: list[Any]) -> None:
    problems = [HARD, HARD.replace(R=0.2)]
    timer = _after(DELAY_S, _thread.interrupt_main)
    try:
        with pytest.raises(KeyboardInterrupt):
            solve_many(
                problems, "collocation", workers=2, chunk_size=1, progress=False, **HARD_OPTIONS
            )
    finally:
        timer.cancel()
        timer.join()
    assert len(started) == 2
    _all_gone(started)


@pytest.mark.timeout(60)
def test_a_killed_worker_is_an_error_not_a_hang(started: list[Any]) -> None:
    problems = [HARD, HARD.replace(R=0.2)]

    def kill() -> None:
        os.kill(started[0].pid, signal.SIGKILL)

    timer = _after(DELAY_S, kill)
    try:
        with pytest.raises(RuntimeError, match=r"died while solving .*\(killed by SIGKILL\)"):
            solve_many(
                problems, "collocation", workers=2, chunk_size=1, progress=False, **HARD_OPTIONS
            )
    finally:
        timer.cancel()
        timer.join()
    _all_gone(started)


class Failure(Exception):
    """What the finish below raises in a worker process."""


def _failing_finish(index: int, solution: Solution) -> Any:
    raise Failure(f"point {index} refused")


def test_an_exception_in_a_worker_is_raised_in_the_parent(started: list[Any]) -> None:
    problems = [LIMITED.replace(x0=(x, 0.0, 0.0, 0.0)) for x in X0_1]
    batch = batch_module.Batch(problems, "collocation", 1e-10, 2, None, True, CHUNK, SMALL)
    with pytest.raises(Failure, match=r"point \d refused") as raised:
        list(batch.stream(batch.chunks, _failing_finish))
    assert "in worker process" in str(raised.value.__cause__)
    _all_gone(started)


# -- what does not pickle -----------------------------------------------------------------


def test_an_unpicklable_finish_falls_back_to_threads(started: list[Any]) -> None:
    # A rating map's lambda factory does not pickle; the map's optimum is collocation's (umax).
    vary = {"x0_1": X0_1[:4]}
    options = {"workers": 2, "chunk_size": 1, "progress": False, **SMALL}
    processes = rate_controllers(LIMITED, {"lqr": controllers.lqr}, vary, **options)
    assert len(started) == 2
    wrapped = {"lqr": lambda problem: controllers.lqr(problem)}
    with pytest.warns(RuntimeWarning, match="solved in threads.*does not pickle"):
        threads = rate_controllers(LIMITED, wrapped, vary, **options)
    assert len(started) == 2  # no more
    timings = {"solve_time_s", "run_time_s"}
    _same_tables(processes, threads, [name for name, _ in MAP_COLUMNS if name not in timings])


# -- the CLI ------------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_cli_ctrl_c_with_worker_processes_keeps_the_rows_done(tmp_path: Path) -> None:
    # 24 points in 12 chunks of 2 on 2 worker processes (about 1 s of solving); Ctrl-C once 4
    # rows are on disk.
    command = [sys.executable, "-m", "ballbeam_cpp", "sweep", "--method", "collocation"]
    command += ["--umax", "1.5", "--vary", "x0_1=1:3:24", "--chunk-size", "2", "--workers", "2"]
    command += ["--intervals", "40"]
    path = tmp_path / "sweep.csv"
    process = subprocess.Popen(
        [*command, "--output", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=default_sigint,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    wait_for_rows(path, 4, process, 60.0)
    os.killpg(process.pid, signal.SIGINT)  # as Ctrl-C: to the workers too, which ignore it
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130
    assert b"interrupted; the points done are saved" in stderr
    assert b"Traceback" not in stderr
    assert 4 <= len(read_sweep(path)) < 24
    resumed = subprocess.run(
        [*command, "--resume", "--no-progress", "--output", str(path)],
        capture_output=True,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr
    whole = tmp_path / "whole.csv"
    uninterrupted = subprocess.run(
        [*command, "--workers", "1", "--no-progress", "--output", str(whole)],
        capture_output=True,
        check=False,
    )
    assert uninterrupted.returncode == 0, uninterrupted.stderr
    _same_tables(read_sweep(path), read_sweep(whole))
