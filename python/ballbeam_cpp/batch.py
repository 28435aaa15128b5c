"""Many solves at once: :func:`solve_many`, parallel threads (or worker processes for
collocation) with warm starts.

The solve order, the warm starts, the interruption and the constants: docs/design-batch.md.
"""

from __future__ import annotations

import itertools
import multiprocessing
import numbers
import os
import pickle
import signal
import traceback
import warnings
from collections.abc import Callable, Generator, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from multiprocessing import connection
from multiprocessing.connection import Connection
from typing import Any, Final, Optional

import numpy as np
import numpy.typing as npt

from . import _core
from .problem import Problem
from .solution import Solution, Status
from .solve import DEFAULT_TOL, check_options, solve

__all__ = ["Batch", "progress_bar", "solve_many"]

#: The method a point falls back to when cold shooting fails.
_FALLBACK: Final = "hybrid"
#: Methods whose solves can start from shooting nodes (the hybrid polishes by shooting).
_WARM_METHODS: Final[frozenset[str]] = frozenset({"shooting", "hybrid"})

#: Most points of one horizon ordered by nearest-neighbour path (above: lexicographic order).
_MAX_PATH_POINTS: Final[int] = 20_000
#: How many times the step to a neighbour is halved when a warm start from it fails.
_CONTINUATION_DEPTH: Final[int] = 2
#: Newton iterations above which a warm start's mesh is refined for the rest of its chunk.
_SLOW_WARM_ITERATIONS: Final[int] = 12
#: Finest mesh a warm start refines to.
_MAX_WARM_SEGMENTS: Final[int] = 64
#: The longest extrapolation of a warm start, in units of the last step.
_MAX_EXTRAPOLATION: Final[float] = 2.0
#: Chunks in flight per thread (local or Dask): enough to keep each busy, and the memory of
#: a batch's points in flight is that of these chunks, not of the batch.
_CHUNKS_PER_THREAD: Final[int] = 2
#: Longest wait of the main thread for a chunk before it looks at its signals again.
_WAIT_S: Final[float] = 0.05
#: Methods whose solves hold the process-wide Ipopt/MUMPS mutex: in worker processes.
_PROCESS_METHODS: Final[frozenset[str]] = frozenset({"collocation", "hybrid"})
#: How worker processes start: forked from a clean server process (not from this one,
#: whose threads may hold locks), where the platform has one.
_START_METHOD: Final[str] = (
    "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
)
#: What the forkserver imports before it forks the workers (multiprocessing's default,
#: ``__main__``, and this module): 0.03 s to start a worker instead of 0.17 s.
_PRELOAD: Final = ["__main__", __name__]
#: How long a terminated worker process gets to exit before it is killed.
_TERMINATE_S: Final[float] = 2.0


class _Cancelled(Exception):
    """A chunk's solves were stopped by the batch's cancel token (never leaves the batch)."""


#: Entries of :func:`_key`.
_KEY_SIZE: Final[int] = 16


def _key(problem: Problem) -> tuple[float, ...]:
    """The parameter vector ``(T, x0, xf, alpha, beta, Q, R)`` the points are sorted by."""
    states = np.concatenate((problem.x0, problem.xf)).tolist()
    return (problem.T, *states, problem.alpha, problem.beta, *problem.Q.tolist(), problem.R)


def _extrapolation(before: Solution | None, previous: Solution, problem: Problem) -> float:
    """The secant step from ``previous`` towards ``problem`` (docs/design-batch.md)."""
    if before is None or not before.converged or before.problem.T != problem.T:
        return 0.0
    a, b, c = (np.asarray(_key(p)) for p in (before.problem, previous.problem, problem))
    length2 = float((b - a) @ (b - a))
    if length2 == 0.0:
        return 0.0
    return min(max(float((c - b) @ (b - a)) / length2, 0.0), _MAX_EXTRAPOLATION)


def _nearest_neighbour_path(points: npt.NDArray[np.float64]) -> list[int]:
    """A greedy nearest-neighbour path through ``points`` (rows) from row 0, ties to the lowest."""
    n = points.shape[0]
    if n <= 2 or n > _MAX_PATH_POINTS:
        return list(range(n))
    low = points.min(axis=0)
    spread = points.max(axis=0) - low
    scaled = (points - low) / np.where(spread > 0.0, spread, 1.0)
    path = [0]
    left = np.arange(n) > 0  # the rows not yet on the path
    for _ in range(n - 1):
        distance = np.sum((scaled - scaled[path[-1]]) ** 2, axis=1)
        path.append(int(np.argmin(np.where(left, distance, np.inf))))
        left[path[-1]] = False
    return path


def _solve_order(keys: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Input indices in the canonical solve order (independent of the input order), from the
    points' :func:`_key` rows."""
    ordered = np.lexsort(keys.T[::-1])  # by T, then x0_1, ...; stable: ties keep input order
    horizons = keys[ordered, 0]
    starts = [0, *(np.flatnonzero(horizons[1:] != horizons[:-1]) + 1).tolist(), ordered.size]
    parts = [np.zeros(0, dtype=np.int64)]
    for start, stop in zip(starts[:-1], starts[1:]):
        group = ordered[start:stop]
        parts.append(group[_nearest_neighbour_path(keys[group, 1:])])
    return np.concatenate(parts).astype(np.int64)


#: The options of a batch a warm start keeps: it is shooting on its own mesh, from its nodes.
_WARM_OPTIONS: Final = ("tol", "max_iter", "output_points", "verbose", "max_time", "cancel")


class _Solver:
    """Solves one chunk: warm from the previous point, else cold, else the hybrid."""

    def __init__(
        self,
        method: str,
        tol: float,
        warm_start: bool,
        options: dict[str, Any],
        cancel: _core.CancelToken | None = None,
    ):
        self.method = method
        self.warm_start = warm_start and method in _WARM_METHODS
        self.min_segments = 0  # the chunk's finest warm mesh so far
        self.cancel = cancel
        self.options = {**options, "tol": tol, "cancel": cancel}
        kept = {name: value for name, value in self.options.items() if name in _WARM_OPTIONS}
        self.warm_options: dict[str, Any] = {"continuation": False, **kept}

    def _warm(
        self, problem: Problem, previous: Solution, before: Solution | None = None, depth: int = 0
    ) -> Solution | None:
        """Warm shooting from ``previous`` (secant from ``before``), bisecting ``depth`` deep."""
        # A free-T point runs its own search for T (its result's horizon is its T_opt).
        if not previous.converged or previous.problem.T != problem.T or problem.free_T:
            return None
        step = _extrapolation(before, previous, problem)
        coarse = max(previous.segments or 0, self.min_segments)
        meshes = [coarse, 2 * coarse] if 2 * coarse <= _MAX_WARM_SEGMENTS else [coarse]
        for segments in meshes:
            # initial_guess's nodes are at uniform times, whatever the previous mesh (the
            # collocation seed grades its own).
            times = _core.uniform_grid(problem.T, segments + 1)[:-1]
            nodes = previous(times)
            if before is not None and step != 0.0:
                nodes = nodes + step * (nodes - before(times))
            solution = solve(problem, "shooting", initial_guess=nodes.T, **self.warm_options)
            if self._final(solution):
                if solution.converged:  # a slow one refines the chunk's later warm starts
                    slow = solution.iterations > _SLOW_WARM_ITERATIONS
                    finer = min(2 * segments if slow else segments, _MAX_WARM_SEGMENTS)
                    self.min_segments = max(self.min_segments, finer)
                return solution.with_start("warm")
        if depth == 0:
            return None
        middle = problem.replace(
            **{
                name: (getattr(previous.problem, name) + getattr(problem, name)) / 2.0
                for name in ("x0", "xf", "Q", "R", "alpha", "beta")
            }
        )
        halfway = self._warm(middle, previous, depth=depth - 1)
        return None if halfway is None else self._warm(problem, halfway, depth=depth - 1)

    def _final(self, solution: Solution) -> bool:
        """Whether ``solution`` is the point's answer; raises if the batch was cancelled."""
        cancelled = self.cancel is not None and self.cancel.is_set()
        if cancelled or solution.status is Status.interrupted:
            raise _Cancelled
        return solution.converged or solution.status is Status.time_limit

    def chunk(self, problems: Sequence[Problem]) -> list[Solution]:
        return list(self.solutions(problems))

    def solutions(self, problems: Sequence[Problem]) -> Iterator[Solution]:
        """The chunk's solutions one by one; only the last two converged ones are kept."""
        last: Solution | None = None  # the chunk's last converged solution
        before: Solution | None = None  # and the one before it
        for problem in problems:
            solution = None
            if self.warm_start and last is not None:
                solution = self._warm(problem, last, before, _CONTINUATION_DEPTH)
            if solution is None:
                solution = solve(problem, self.method, **self.options).with_start("cold")
                if not self._final(solution) and self.method == "shooting":
                    solution = solve(problem, _FALLBACK, **self.options).with_start("fallback")
                    self._final(solution)  # raises if the batch was cancelled meanwhile
            yield solution
            if solution.converged:
                before, last = last, solution


#: A chunk: the input indices of its points, in solve order.
Chunk = npt.NDArray[np.int64]
#: How a batch solves each chunk: method, tol, warm_start and the solve options.
_Settings = tuple[str, float, bool, dict[str, Any]]
#: What the worker makes of each solution of a chunk, from its input index: a sweep's rows, a
#: rating map's (rows are small, so that is what comes back); ``None`` keeps the solutions.
Finish = Optional[Callable[[int, Solution], Any]]
#: Chunks (their input indices) with what they gave, solutions or ``finish``'s, as they finish.
_Stream = Generator[tuple[Chunk, list[Any]], None, None]


def _solve_chunk(
    chunk: Iterable[int],
    problems: Sequence[Problem],
    settings: _Settings,
    finish: Finish = None,
    cancel: _core.CancelToken | None = None,
) -> tuple[str, list[Any]]:
    """The worker's package version and the results of one chunk (its solutions, or what
    ``finish`` makes of each). Nothing but the chunk's own points goes into them: whichever
    worker runs a chunk, and however often (Dask re-runs the chunks of a lost worker), the
    results are the same."""
    solutions = _Solver(*settings, cancel).solutions(problems)
    if finish is None:
        return str(_core.__version__), list(solutions)
    return str(_core.__version__), [finish(i, s) for i, s in zip(chunk, solutions)]


class _RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker process (its ``__cause__``)."""

    def __str__(self) -> str:
        return str(self.args[0])


def _portable(error: Exception) -> Exception:
    """``error`` if it survives pickling both ways, else a RuntimeError that names it."""
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:  # whatever the pickler raises
        return RuntimeError(f"{type(error).__name__}: {error}")
    return error


def _work(tasks: Connection, settings: _Settings, finish: Finish) -> None:
    """A worker process: solve each task ``(indices, points)``, a chunk or part of one, it
    receives on ``tasks`` and send back ``("done", (version, results))`` or ``("raised",
    (error, traceback))``, until the parent closes its end (or terminates the process)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it terminates us
    while True:
        try:
            part, points = tasks.recv()
        except (EOFError, OSError):  # the parent has gone
            return
        try:
            reply: tuple[str, Any] = ("done", _solve_chunk(part, points, settings, finish))
        except Exception as error:
            reply = ("raised", (_portable(error), traceback.format_exc()))
        try:
            tasks.send(reply)
        except (EOFError, OSError):
            return
        except Exception as error:  # the results do not pickle
            tasks.send(("raised", (_portable(error), traceback.format_exc())))


class _Worker:
    """A worker process of :meth:`Batch.stream`, the pipe its tasks go through, and the
    points it is solving (a chunk, or part of one)."""

    def __init__(self, context: Any, settings: _Settings, finish: Finish) -> None:
        self.part: Chunk | None = None
        self.replied = False  # whether it ever sent results back
        self.tasks, theirs = context.Pipe()
        self.process = context.Process(
            target=_work, args=(theirs, settings, finish), name="ballbeam-cpp worker", daemon=True
        )
        try:
            self.process.start()
        finally:  # its end of the pipe is the worker's alone (it sees the end of file)
            theirs.close()

    def submit(self, part: Chunk, points: list[Problem]) -> None:
        self.part = part
        try:
            self.tasks.send((part, points))
        except (EOFError, OSError):
            raise RuntimeError(self.death()) from None

    def results(self) -> list[Any]:
        """The results of the points it finished (raises what their solves raised)."""
        try:
            outcome, value = self.tasks.recv()
        except (EOFError, OSError):
            raise RuntimeError(self.death()) from None
        self.part, self.replied = None, True
        if outcome == "raised":
            error, text = value
            raise error from _RemoteTraceback(f"in worker process {self.process.pid}:\n{text}")
        version, results = value
        if version != _core.__version__:
            raise RuntimeError(
                f"a worker process runs ballbeam-cpp {version}, this process "
                f"{_core.__version__}: was the package replaced while the batch ran?"
            )
        return list(results)

    def death(self) -> str:
        """What happened to the process, which has ended."""
        self.process.join(_TERMINATE_S)
        code = self.process.exitcode
        how = f"exit code {code}: its error is on stderr"
        if code is not None and code < 0:
            how = f"killed by {signal.Signals(-code).name}"
        elif code == 1 and not self.replied:  # the worker's Python may have failed to start
            how += '; a script needs `if __name__ == "__main__":` for worker processes'
        return (
            f"a worker process of the batch (pid {self.process.pid}) died while solving the "
            f"points {self.part} "
            f"({how}); the batch is stopped (the chunks returned so far are complete)"
        )

    def stop(self) -> None:
        """Terminate the process (a running solve with it)."""
        if self.process.is_alive():
            self.process.terminate()

    def join(self) -> None:
        """Wait for the process to exit after :meth:`stop` (kill it if it will not)."""
        self.process.join(_TERMINATE_S)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.tasks.close()


def progress_bar(total: int, done: int, enabled: bool, label: str) -> Any:
    """A tqdm bar (on stderr) with count, rate and ETA (a disabled one when not ``enabled``)."""
    from tqdm import tqdm

    return tqdm(
        total=total, initial=done, unit="solve", desc=label, disable=not enabled, dynamic_ncols=True
    )


def _count(name: str, value: object, rule: str = "an integer >= 1") -> int:
    """``value`` as an int if it is an integer >= 1 (not a bool); else a ValueError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be {rule}, got {value!r}")
    return int(value)


class Batch:
    """A validated batch: its problems, where and how to solve them (the arguments of
    :func:`solve_many`) and its canonical chunks, which depend only on the set of problems and
    ``chunk_size`` (:meth:`stream` solves any subset of them)."""

    def __init__(
        self,
        problems: Iterable[Problem],
        method: str,
        tol: float,
        workers: int | None,
        client: Any,
        warm_start: bool,
        chunk_size: int,
        options: dict[str, Any],
    ) -> None:
        self.workers = os.cpu_count() or 1
        if workers is not None:
            self.workers = _count("workers", workers, "None or an integer >= 1")
        if client is not None and not callable(getattr(client, "submit", None)):
            raise ValueError(
                f"client must be None or a dask.distributed.Client, got {type(client).__name__}"
            )
        self.client = client
        if not isinstance(problems, Iterable):
            raise TypeError(
                f"problems must be an iterable of Problem, got {type(problems).__name__}"
            )
        if "cancel" in options:
            raise ValueError(
                "cancel is not an option of a batch: it stops its own solves on Ctrl-C or an error"
            )
        # A sequence (such as a sweep's grid, which makes its points when asked) is kept as
        # it is: the batch holds one key row and one index per point, not their problems.
        self.problems = problems if isinstance(problems, Sequence) else list(problems)
        keys = np.empty((len(self.problems), _KEY_SIZE), dtype=np.float64)
        for index, problem in enumerate(self.problems):
            if not isinstance(problem, Problem):
                raise TypeError(
                    f"problems[{index}] must be a Problem, got {type(problem).__name__}"
                )
            keys[index] = _key(problem)
            # The options are checked with each point, so that a limit the method cannot
            # model is an error now, not in a worker hours later.
            check_options(problem, method, tol=tol, **options)
        if not self.problems:  # the paper's problem stands in for the points
            check_options(None, method, tol=tol, **options)
        size = _count("chunk_size", chunk_size)
        if not isinstance(warm_start, (bool, np.bool_)):
            raise ValueError(f"warm_start must be True or False, got {warm_start!r}")
        self.method = method
        self.tol = float(tol)
        self.settings: _Settings = (method, self.tol, bool(warm_start), options)
        order = _solve_order(keys)
        self.chunks = [order[i : i + size] for i in range(0, order.size, size)]

    def method_of(self, start: str) -> str:
        """The method of a point's solution, from its ``Solution.start``: the hybrid for a
        shooting batch's fallback, else the batch's."""
        return _FALLBACK if start == "fallback" and self.method == "shooting" else self.method

    def solve(self, progress: bool) -> list[Solution]:
        """The solutions of all the problems, in their order, with a progress bar."""
        results: dict[int, Solution] = {}
        with progress_bar(len(self.problems), 0, progress, "solve_many") as bar:
            for chunk, solutions in self.stream(self.chunks):
                results.update(zip(chunk, solutions))
                bar.update(len(chunk))
        return [results[index] for index in range(len(self.problems))]

    def stream(self, chunks: Sequence[Chunk], finish: Finish = None) -> _Stream:
        """Yield each of ``chunks`` with its solutions (or what ``finish``, run by the worker
        that solved them, makes of each) as it finishes, in any order, solved in threads, in
        worker processes (collocation and the hybrid, docs/design-batch.md) or on the Dask
        client; closing it early (an exception, Ctrl-C) stops and drops the running chunks,
        cancels the others and waits for the threads or terminates the processes."""
        if self.client is not None:
            yield from self._stream_dask(chunks, self.client, finish)
        elif self._in_processes(chunks, finish):
            yield from self._stream_processes(chunks, finish)
        else:
            yield from self._stream_threads(chunks, finish)

    def _in_processes(self, chunks: Sequence[Chunk], finish: Finish) -> bool:
        """Whether ``chunks`` go to worker processes: two or more workers for the chunks of
        a method that holds the Ipopt/MUMPS mutex, outside a daemonic process (such as a
        ``multiprocessing.Pool``'s worker, which may not start processes), and a ``finish``
        that pickles (else a warning, and threads)."""
        if self.method not in _PROCESS_METHODS or min(self.workers, len(chunks)) < 2:
            return False
        if multiprocessing.current_process().daemon:
            return False
        try:
            pickle.dumps(finish)
        except Exception as error:  # whatever the pickler raises
            warnings.warn(
                f"the batch is solved in threads, one {self.method} solve at a time (MUMPS "
                f"is not thread-safe), not in {self.workers} worker processes: what it makes "
                f"of each solution, {finish!r}, does not pickle ({error}). The results are "
                "the same; picklable controllers (functions or classes of a module) would "
                "use every core",
                RuntimeWarning,
                stacklevel=3,
            )
            return False
        return True

    def _stream_threads(self, chunks: Sequence[Chunk], finish: Finish) -> _Stream:
        cancel = _core.CancelToken()
        threads = max(1, min(self.workers, len(chunks)))
        pool = ThreadPoolExecutor(max_workers=threads)
        todo = iter(chunks)
        live: dict[Any, Any] = {}  # the submitted chunks not yet returned, in chunk order

        def submit(count: int) -> None:  # the points of a chunk are made when it is submitted
            for chunk in itertools.islice(todo, count):
                points = self._points(chunk)
                live[pool.submit(_solve_chunk, chunk, points, self.settings, finish, cancel)] = (
                    chunk
                )

        try:
            submit(_CHUNKS_PER_THREAD * threads)
            while live:
                done = wait(live, timeout=_WAIT_S, return_when=FIRST_COMPLETED).done
                for future in [future for future in live if future in done]:
                    chunk = live.pop(future)
                    submit(1)
                    yield chunk, future.result()[1]
        finally:
            cancel.set()  # stops the running solves; the queued chunks never start
            pool.shutdown(wait=True, cancel_futures=True)

    def _stream_processes(self, chunks: Sequence[Chunk], finish: Finish) -> _Stream:
        context = multiprocessing.get_context(_START_METHOD)
        if _START_METHOD == "forkserver":  # workers forked with the package imported
            multiprocessing.get_context("forkserver").set_forkserver_preload(_PRELOAD)
        tasks = self._tasks(chunks)
        workers: list[_Worker] = []
        place: dict[_Worker, tuple[int, int]] = {}  # a busy worker's chunk, its offset there
        made: dict[int, list[Any]] = {}  # the results of the chunks under way, point by point
        left: dict[int, int] = {}  # their points not yet back

        def give(worker: _Worker) -> None:  # its next task, if any is left
            task = next(tasks, None)
            if task is not None:
                k, offset, part = task
                if offset == 0:
                    made[k], left[k] = [None] * len(chunks[k]), len(chunks[k])
                place[worker] = (k, offset)
                worker.submit(part, self._points(part))

        try:
            for _ in range(min(self.workers, len(chunks))):
                workers.append(_Worker(context, self.settings, finish))
                give(workers[-1])
            while busy := [worker for worker in workers if worker.part is not None]:
                # A worker's pipe is readable when its results came, or it died (end of file).
                waited = [worker.tasks for worker in busy] + [w.process.sentinel for w in busy]
                ready = connection.wait(waited, timeout=_WAIT_S)
                for worker in busy:
                    if worker.tasks in ready:
                        results = worker.results()
                        k, offset = place.pop(worker)
                        made[k][offset : offset + len(results)] = results
                        left[k] -= len(results)
                        give(worker)
                        if left[k] == 0:
                            del left[k]
                            yield chunks[k], made.pop(k)
                    elif worker.process.sentinel in ready:
                        raise RuntimeError(worker.death())
        finally:
            for worker in workers:  # kills the running solves; the other tasks never start
                worker.stop()
            for worker in workers:
                worker.join()

    def _tasks(self, chunks: Sequence[Chunk]) -> Iterator[tuple[int, int, Chunk]]:
        """The worker processes' tasks, in order: a chunk's position in ``chunks``, the offset
        of the task's points in the chunk, and those points. A chunk goes whole, or point by
        point where each point is solved cold on its own (collocation): the same results, and
        no worker idles while another ends a long chunk."""
        for k, chunk in enumerate(chunks):
            if self.method in _WARM_METHODS:
                yield k, 0, chunk
            else:
                yield from ((k, offset, chunk[offset : offset + 1]) for offset in range(len(chunk)))

    def _stream_dask(self, chunks: Sequence[Chunk], client: Any, finish: Finish) -> _Stream:
        from dask.distributed import as_completed

        threads = sum(client.nthreads().values())
        if threads < 1:
            raise RuntimeError("the Dask cluster has no workers")
        live: dict[Any, Chunk] = {}  # the submitted chunks not yet returned
        running: Any = as_completed()  # type: ignore[no-untyped-call]

        def submit(more: Iterable[Chunk]) -> None:
            for chunk in more:
                arguments = (chunk, self._points(chunk), self.settings, finish)
                future = client.submit(_solve_chunk, *arguments, pure=False)
                live[future] = chunk
                running.add(future)

        todo = iter(chunks)
        submit(itertools.islice(todo, _CHUNKS_PER_THREAD * threads))
        try:
            for future in running:
                chunk = live.pop(future)
                version, solutions = future.result()
                if version != _core.__version__:
                    raise RuntimeError(
                        f"a Dask worker runs ballbeam-cpp {version}, this process "
                        f"{_core.__version__}: install the same version on every worker"
                    )
                submit(itertools.islice(todo, 1))
                future.release()
                yield chunk, solutions
        finally:
            if live:
                client.cancel(list(live))

    def _points(self, chunk: Chunk) -> list[Problem]:
        return [self.problems[i] for i in chunk]


def solve_many(
    problems: Iterable[Problem],
    method: str = "shooting",
    tol: float = DEFAULT_TOL,
    *,
    workers: int | None = None,
    warm_start: bool = True,
    progress: bool = True,
    chunk_size: int = 16,
    client: Any = None,
    **solve_options: Any,
) -> list[Solution]:
    """Solve many problems in parallel, warm-starting each from a solved neighbour.

    Parameters
    ----------
    problems : iterable of Problem
        The problems.
    method, tol
        As in :func:`ballbeam_cpp.solve`.
    workers : int, optional
        Number of threads, >= 1 (``None``: ``os.cpu_count()``), or of worker processes for
        collocation and the hybrid (whose Ipopt solves cannot share a process); ignored with
        ``client``.
    warm_start : bool, default True
        Start each shooting or hybrid solve from the nodes of the previous point of its chunk
        with the same ``T`` (collocation is always cold).
    progress : bool, default True
        Show a progress bar (count, rate, ETA) on stderr.
    chunk_size : int, default 16
        Points per chunk, >= 1: a chunk is solved sequentially, the chunks in parallel.
    client : dask.distributed.Client, optional
        Solve the chunks on this Dask cluster instead, with the same results (its workers
        need this version of ballbeam-cpp).
    **solve_options
        Other options of :func:`ballbeam_cpp.solve` but ``cancel``; a point whose solve runs
        out of ``max_time`` is returned with ``Status.time_limit``.

    Returns
    -------
    list of Solution
        One per problem, in the input order; a failed solve is returned, not raised.
        ``Solution.start`` says how each was obtained: ``"warm"``, ``"cold"`` (by
        :func:`ballbeam_cpp.solve`) or ``"fallback"`` (the hybrid after cold shooting failed).

    Raises
    ------
    TypeError, ValueError
        If a problem or an option is invalid (as in :func:`ballbeam_cpp.solve`), checked
        for every point before any is solved.

    Notes
    -----
    Each result depends only on the set of problems and ``chunk_size`` (docs/design-batch.md);
    with ``warm_start=False`` it is that of ``solve(problem, method, tol, ...)``. On Ctrl-C the
    running solves stop within milliseconds and ``KeyboardInterrupt`` is raised.

    The solutions are kept whole, trajectory and all: measured, about 28 kB of memory each
    for shooting on the paper's case (301 output points) and about 0.4 MB for collocation
    (480 intervals). For many points, :func:`ballbeam_cpp.run_sweep` keeps one row of a few
    hundred bytes per point instead, or a few bytes with ``in_memory=False``.
    """
    if not isinstance(progress, (bool, np.bool_)):
        raise ValueError(f"progress must be True or False, got {progress!r}")
    batch = Batch(problems, method, tol, workers, client, warm_start, chunk_size, solve_options)
    return batch.solve(bool(progress))
