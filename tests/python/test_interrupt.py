"""Stopping solves: max_time, CancelToken, Ctrl-C (KeyboardInterrupt) in solve, solve_many,
sweeps and the CLI; iteration limits.

No test here passes or fails on wall-clock time. Interrupts come after a delay, but what is
checked is the outcome (status, exception, threads joined, the next solve unchanged) and
work: a stopped solve did less of it than the uninterrupted one, counted in right-hand-side
evaluations and Ipopt iterations, or in the solving thread's CPU time, at less than
half. The promise that a stop is seen within one poll's work, and nothing runs after it,
is tested by counting polls in tests/cpp/test_stop.cpp; tools/bench_interrupt.py measures
the latency in milliseconds.
"""

from __future__ import annotations

import _thread
import contextlib
import json
import math
import pickle
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from paper import default_sigint

import ballbeam_cpp
from ballbeam_cpp import CancelToken, Problem, Solution, Status, read_sweep, run_sweep, solve
from ballbeam_cpp import batch as batch_module
from ballbeam_cpp.cli import main

#: A hard case: far initial state, heavy weights, long horizon. Uninterrupted (measured on
#: the 2-core development machine, CPU time): shooting 0.02 s (from the collocation seed; 0.9
#: s on 183 segments from the LQ guess before it), collocation 0.3 s on 1600 intervals (0.75 s
#: before its Jacobian and Hessian became dense blocks), the hybrid 0.15 s.
HARD = Problem(T=20.0, x0=(-3.0, 0.5, 0.3, -0.5), Q=(10.0, 1.0, 10.0, 1.0), R=0.1)

#: Solves of at least ~1 s to interrupt, and what they are made of (measured as above):
#: shooting with R = 0.01 and T = 80 on a mesh of 3452 segments from the LQ guess, 1.3-1.6 s
#: (44-65 Newton iterations; with T = 45 on 1942 segments, 1.2 s before the block LU, it took
#: 0.75-0.8 s, too close to the 0.4 s of CPU two workers spend before DELAY_S; on its own mesh,
#: from the collocation seed, it takes 0.1 s, and the
#: T = 20 case 0.02 s); collocation with mesh refinement from 3200 intervals to tol 1e-10,
#: 1.8-2.0 s in 10 Ipopt solves of at most 3472 intervals (a poll per Ipopt iteration, the
#: longest step being one solve's set-up, well below 0.2 s; from 400 intervals it took 0.55 s
#: since the dense blocks, too close to twice DELAY_S); the hybrid on shooting's problem with a
#: coarse collocation on 4000 intervals (4544 once graded), 1.35-1.5 s: its shooting from that
#: seed fails and it goes on from the LQ guess (on its own coarse mesh of 1136 intervals it
#: takes 0.4 s since the dense blocks).
LONG: dict[str, tuple[Problem, dict[str, Any]]] = {
    "shooting": (HARD.replace(R=0.01, T=80.0), {"segments": 3452}),
    "collocation": (HARD, {"intervals": 3200, "mesh_tol": 1e-10}),
    "hybrid": (HARD.replace(R=0.01, T=45.0), {"intervals": 4000}),
}

#: When the interrupt comes: well inside every solve above.
DELAY_S = 0.2

#: An interrupted solve's CPU time against the whole solve's: interrupted after DELAY_S
#: (0.2 s) with at most ~0.3 s of work to the next poll (an Ipopt set-up), it uses under
#: 0.5 s of the >= 3 s; a half leaves a factor of 2 for noise and faster machines.
STOPPED_WORK_FRACTION = 0.5


def _work(solution: Solution) -> int:
    """What a solve did, in counts: its integrators' right-hand-side evaluations (shooting,
    and the hybrid's shooting stage) plus its Ipopt iterations (collocation, the hybrid's
    coarse stage)."""
    return int(solution.stats.get("rhs_evals", 0)) + (solution.ipopt_iterations or 0)


_UNINTERRUPTED: dict[str, tuple[Solution, float]] = {}


def _uninterrupted(method: str) -> Solution:
    """LONG[method] solved to the end (once per test session: about 5 s in all)."""
    if method not in _UNINTERRUPTED:
        problem, options = LONG[method]
        cpu = time.thread_time()
        solution = solve(problem, method, **options)
        _UNINTERRUPTED[method] = (solution, time.thread_time() - cpu)
        assert solution.converged
    return _UNINTERRUPTED[method][0]


def _uninterrupted_cpu(method: str) -> float:
    """The CPU time the solving thread spent on _uninterrupted(method)."""
    _uninterrupted(method)
    return _UNINTERRUPTED[method][1]


@contextlib.contextmanager
def interrupt_main_after(delay: float) -> Iterator[None]:
    """Simulate Ctrl-C in the main thread after ``delay`` seconds."""
    timer = threading.Timer(delay, _thread.interrupt_main)
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        timer.join()


# -- max_time -----------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["shooting", "collocation", "hybrid"])
def test_max_time_gives_time_limit_after_part_of_the_work(method: str) -> None:
    problem, options = LONG[method]
    solution = solve(problem, method, max_time=0.05, **options)
    assert solution.status is Status.time_limit
    assert not solution.converged
    assert solution.message.startswith("time limit of 0.05 s reached after ")
    assert math.isnan(solution.cost)
    assert np.isnan(solution.z0).all()
    assert solution.t.size == 0
    # Whole, each of these solves takes 1.2-2 s of CPU time (see LONG).
    assert _work(solution) < _work(_uninterrupted(method))
    document = solution.to_dict()
    assert document["status"] == "time_limit"
    assert document["options"]["max_time"] == 0.05
    assert json.dumps(document, allow_nan=False)


@pytest.mark.parametrize("method", ["shooting", "collocation", "hybrid"])
def test_a_time_limited_solution_pickles(method: str) -> None:
    problem, options = LONG[method]
    solution = solve(problem, method, max_time=0.01, **options)
    copy = pickle.loads(pickle.dumps(solution))
    assert copy.status is Status.time_limit
    assert copy.message == solution.message
    assert math.isnan(copy.cost)
    assert copy.t.size == 0


def test_a_generous_time_limit_changes_nothing() -> None:
    limited = solve(max_time=60.0)
    plain = solve()
    assert limited.converged
    assert np.array_equal(limited.z0, plain.z0)
    assert limited.cost == plain.cost


def test_statuses_mirror_the_core() -> None:
    assert Status.time_limit == "time_limit"
    assert Status.interrupted == "interrupted"
    assert {member.name for member in Status} == set(ballbeam_cpp._core.Status.__members__)


# -- iteration limits ---------------------------------------------------------------------


def test_max_iter_reaches_ipopt() -> None:
    limited = solve(method="collocation", max_iter=1)
    assert limited.status is Status.max_iterations
    assert limited.iterations == 1
    assert limited.to_dict()["options"]["max_iter"] == 1
    default = solve(method="collocation")
    assert default.converged
    assert default.to_dict()["options"]["max_iter"] == 3000  # Ipopt's own default


def test_max_iter_none_means_each_methods_default() -> None:
    assert solve().to_dict()["options"]["max_iter"] == 100
    assert solve(method="hybrid").to_dict()["options"]["max_iter"] == 100


# -- CancelToken --------------------------------------------------------------------------


def test_cancel_token_stops_a_solve_in_a_worker_thread() -> None:
    token = CancelToken()
    assert not token.is_set()
    results: list[Solution] = []
    problem, options = LONG["shooting"]
    worker = threading.Thread(
        target=lambda: results.append(solve(problem, cancel=token, **options))
    )
    worker.start()
    time.sleep(DELAY_S)
    token.set()
    worker.join(timeout=30.0)  # a guard against a hang: the solve stops or finishes first
    assert not worker.is_alive()
    assert token.is_set()
    (solution,) = results
    assert solution.status is Status.interrupted
    assert solution.message.startswith("cancelled after ")
    assert math.isnan(solution.cost)
    assert _work(solution) < _work(_uninterrupted("shooting"))


def test_a_set_token_stops_every_method_at_once() -> None:
    token = CancelToken()
    token.set()
    for method in ("shooting", "collocation", "hybrid"):
        assert solve(method=method, cancel=token).status is Status.interrupted


# -- Ctrl-C in solve ----------------------------------------------------------------------


@pytest.mark.parametrize("method", sorted(LONG))
def test_ctrl_c_stops_a_long_solve_promptly(method: str) -> None:
    problem, options = LONG[method]
    before = _uninterrupted(method)
    whole_cpu = _uninterrupted_cpu(method)
    cpu = time.thread_time()
    with interrupt_main_after(DELAY_S), pytest.raises(KeyboardInterrupt):
        solve(problem, method, **options)
    # Stopped, not finished (a finished solve would raise KeyboardInterrupt too, on return).
    assert time.thread_time() - cpu < STOPPED_WORK_FRACTION * whole_cpu
    # Nothing of the interrupted solve remains: the next one gives the same answer, bit for
    # bit (collocation too: MUMPS orders with AMD, not the randomised SCOTCH or METIS).
    after = solve(problem, method, **options)
    assert after.converged
    np.testing.assert_array_equal(after.z0, before.z0)
    assert after.cost == before.cost


# -- Ctrl-C in solve_many and sweeps ------------------------------------------------------

#: Four hard points (shooting, about 1.3 s each with LONG's options), one per chunk, on two
#: threads.
BATCH = [LONG["shooting"][0].replace(x0=(-3.0 + 0.1 * i, 0.5, 0.3, -0.5)) for i in range(4)]
BATCH_OPTIONS = LONG["shooting"][1]


def _threads_after_a_batch() -> int:
    # tqdm starts its monitor thread once per process: take the baseline after a batch.
    ballbeam_cpp.solve_many([Problem()], workers=1, progress=False)
    return threading.active_count()


def test_ctrl_c_stops_solve_many_and_its_threads() -> None:
    baseline = _threads_after_a_batch()
    one_point_cpu = _uninterrupted_cpu("shooting")
    cpu = time.process_time()
    with interrupt_main_after(DELAY_S), pytest.raises(KeyboardInterrupt):
        ballbeam_cpp.solve_many(BATCH, workers=2, chunk_size=1, progress=False, **BATCH_OPTIONS)
    # The worker threads' solves stopped through the batch's token and were joined: the
    # process did less work than one of the four points needs alone (about 3 s of CPU).
    assert threading.active_count() == baseline
    assert time.process_time() - cpu < STOPPED_WORK_FRACTION * one_point_cpu
    # And the process is fine: a batch solves as usual afterwards.
    (again,) = ballbeam_cpp.solve_many([Problem()], workers=2, progress=False)
    assert again.converged
    assert np.array_equal(again.z0, solve().z0)


def test_ctrl_c_in_a_sweep_writes_no_interrupted_row(tmp_path: Path) -> None:
    path = tmp_path / "sweep.csv"
    baseline = _threads_after_a_batch()
    vary = {"x0_1": (-3.0, -2.9, -2.8, -2.7)}
    with interrupt_main_after(DELAY_S), pytest.raises(KeyboardInterrupt):
        run_sweep(BATCH[0], vary, path, workers=2, chunk_size=1, progress=False, **BATCH_OPTIONS)
    assert threading.active_count() == baseline
    partial = read_sweep(path)
    assert len(partial) < 4
    assert all(status == "converged" for status in partial["status"])


def test_a_cancelled_chunk_is_never_returned() -> None:
    token = CancelToken()
    token.set()
    solver = batch_module._Solver("shooting", 1e-10, True, {}, token)
    with pytest.raises(batch_module._Cancelled):
        solver.chunk([Problem()])


def test_a_batch_refuses_a_cancel_option() -> None:
    with pytest.raises(ValueError, match="cancel is not an option of a batch"):
        ballbeam_cpp.solve_many([Problem()], cancel=CancelToken(), progress=False)


def test_max_time_reaches_every_point_of_a_batch() -> None:
    solutions = ballbeam_cpp.solve_many(
        BATCH[:2], workers=1, progress=False, max_time=0.05, **BATCH_OPTIONS
    )
    assert [s.status for s in solutions] == [Status.time_limit] * 2
    assert [s.start for s in solutions] == ["cold", "cold"]  # no fallback after a time limit


# -- the CLI ------------------------------------------------------------------------------


def test_cli_max_time_exits_1_with_status_time_limit(capsys: pytest.CaptureFixture[str]) -> None:
    # From x0 = (-6, 0, 1, 0) the solve fails after about 8 s (the continuation in x0 stalls).
    code = main(["solve", "--max-time", "0.01", "--json", "--x0=-6,0,1,0"])
    document = json.loads(capsys.readouterr().out)
    assert code == 1
    assert document["status"] == "time_limit"
    assert document["options"]["max_time"] == 0.01


def test_cli_ctrl_c_in_solve_exits_130_without_traceback() -> None:
    command = [
        sys.executable,
        "-m",
        "ballbeam_cpp",
        "solve",
        "--T",
        "45",
        "--x0=-3,0.5,0.3,-0.5",
        "--Q",
        "10,1,10,1",
        "--R",
        "0.01",
        "--segments",
        "1942",
        "--verbose",
    ]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=default_sigint
    )
    try:
        assert process.stderr is not None
        # The verbose log's first line comes from the solver itself: it is running. (LONG's
        # shooting case: that line is its first Newton iteration's of 56, 1.3 s in all.)
        first = process.stderr.readline()
        assert first.startswith(b"  newton   1 ")
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)  # a guard against a hang
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    # Stopped, not finished: a finished solve exits 0 and prints its result.
    assert process.returncode == 130
    assert stdout == b""
    assert stderr.endswith(b"ballbeam-cpp solve: interrupted\n")
    assert b"Traceback" not in stderr
