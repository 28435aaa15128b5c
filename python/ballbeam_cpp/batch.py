"""Many solves at once: :func:`solve_many`, parallel threads with warm starts.

A sweep over nearby problems (the value function ``J*(x0)`` over a grid, or its change with
``T``, the weights or the limits) is much cheaper when each shooting solve starts from the
nodes of a solved neighbour instead of the linear-quadratic guess. To keep the results
reproducible bit for bit, the warm-start dependency must not depend on the number of
threads nor on the input order, so:

1. the points are sorted by their parameter vector ``(T, x0, xf, alpha, beta, Q, R)`` and,
   within each horizon ``T``, ordered along a greedy nearest-neighbour path that starts from
   the first sorted point (distances scaled by each parameter's spread over the batch);
2. that order is cut into chunks of ``chunk_size`` consecutive points;
3. each chunk is solved sequentially, each point warm-started from the previous point of its
   chunk, and the chunks are solved in parallel threads (the C++ core releases the GIL).

A warm start extrapolates the last two solutions of the chunk along the path (a secant
predictor, when the step goes on in the same direction), and runs on the last solution's
mesh, or on one twice as fine where that fails or converges slowly (the chunk keeps the
finer mesh): see _extrapolation and _SLOW_WARM_ITERATIONS.

The result of a point thus depends only on the batch's *set* of problems and ``chunk_size``.

Interruption. All chunk solves of one call share a :class:`ballbeam_cpp.CancelToken`. When
the main thread gets KeyboardInterrupt (Ctrl-C) or any exception while it waits for the
chunks, it sets the token, so that the running solves stop within milliseconds (Ctrl-C
itself only reaches the main thread), cancels the chunks not yet started, waits for the
worker threads to finish and re-raises. A chunk whose solves were stopped raises instead of
returning, so no interrupted solution is ever returned or written to a sweep's table.
"""

from __future__ import annotations

import itertools
import numbers
import os
import sys
from collections.abc import Generator, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from . import _core
from .problem import Problem
from .solution import Solution, Status
from .solve import DEFAULT_TOL, check_options, solve

__all__ = ["Batch", "checked_client", "progress_bar", "solve_many", "worker_count"]

#: Methods whose solves can start from shooting nodes (the hybrid polishes by shooting).
_WARM_METHODS: Final[frozenset[str]] = frozenset({"shooting", "hybrid"})

#: Above this many points of one horizon the O(n^2) nearest-neighbour path is replaced by
#: the lexicographic order (already a path along the fastest-varying parameter on a grid).
_MAX_PATH_POINTS: Final[int] = 20_000

#: When a warm start from the neighbour fails, the step to it is halved up to this many times
#: (at most 2^depth warm solves through intermediate problems) before a cold start: a failed
#: warm start costs a few Newton iterations, a cold start where warm ones fail often a
#: mesh ladder of several meshes.
_CONTINUATION_DEPTH: Final[int] = 2

#: A warm start runs on the previous solution's mesh, or on one twice as fine (its nodes read
#: from the previous solution's dense output) when that fails or needed more than
#: _SLOW_WARM_ITERATIONS Newton iterations. The finer mesh is kept for the rest of the chunk,
#: up to _MAX_WARM_SEGMENTS. Far out on the value-function grid (x0_1 * x0_3 < 0) a 4-segment
#: warm start fails (67 ms per failure) and an 8-segment one needs 14 iterations (45 ms), where
#: 16 segments take 6 (24 ms); near the origin 4 segments take 7.7 (15 ms).
_SLOW_WARM_ITERATIONS: Final[int] = 12
_MAX_WARM_SEGMENTS: Final[int] = 64

#: The longest extrapolation of a warm start, in units of the last step (see _extrapolation).
_MAX_EXTRAPOLATION: Final[float] = 2.0

#: Chunks in flight per Dask worker thread: enough to keep every thread busy while results
#: stream back, few enough that an interrupted sweep leaves little work to cancel.
_DASK_CHUNKS_PER_THREAD: Final[int] = 2

#: Longest wait of the main thread for a chunk before it looks at its signals again: Ctrl-C
#: delivered to a worker thread (the kernel may pick any thread) only wakes a main thread
#: that is blocked without a timeout when a chunk finishes.
_WAIT_S: Final[float] = 0.05

#: A finished chunk: the input indices of its points and their solutions, in chunk order.
Completed = tuple[list[int], list[Solution]]


class _Cancelled(Exception):
    """A chunk's solves were stopped by the batch's cancel token (never leaves the batch)."""


def _key(problem: Problem) -> tuple[float, ...]:
    """The parameter vector ``(T, x0, xf, alpha, beta, Q, R)`` the points are sorted by."""
    states = np.concatenate((problem.x0, problem.xf)).tolist()
    return (problem.T, *states, problem.alpha, problem.beta, *problem.Q.tolist(), problem.R)


def _extrapolation(before: Solution | None, previous: Solution, problem: Problem) -> float:
    """How far to extrapolate the solution along the line from ``before`` to ``previous``
    towards ``problem``: the projection of the step to ``problem`` onto that line, in units
    of the line's length, within [0, _MAX_EXTRAPOLATION]; 0 without ``before`` or when the
    horizons differ. Straight on along a grid line it is 1 (a secant predictor, whose error
    is O(h^2) where the plain warm start's is O(h)); at a turn of the path, 0."""
    if before is None or not before.converged or before.problem.T != problem.T:
        return 0.0
    a = np.asarray(_key(before.problem))
    b = np.asarray(_key(previous.problem))
    line = b - a
    length2 = float(line @ line)
    if length2 == 0.0:
        return 0.0
    step = float((np.asarray(_key(problem)) - b) @ line) / length2
    return min(max(step, 0.0), _MAX_EXTRAPOLATION)


def _nearest_neighbour_path(points: npt.NDArray[np.float64]) -> list[int]:
    """A greedy nearest-neighbour path through ``points`` (rows), from row 0.

    Ties go to the lowest row, so the path depends only on the rows' values and order
    (which the caller makes canonical by sorting).
    """
    n = points.shape[0]
    if n <= 2 or n > _MAX_PATH_POINTS:
        return list(range(n))
    spread = points.max(axis=0) - points.min(axis=0)
    scaled = (points - points.min(axis=0)) / np.where(spread > 0.0, spread, 1.0)
    visited = np.zeros(n, dtype=bool)
    path = [0]
    visited[0] = True
    for _ in range(n - 1):
        distance = np.sum((scaled - scaled[path[-1]]) ** 2, axis=1)
        distance[visited] = np.inf
        nearest = int(np.argmin(distance))
        path.append(nearest)
        visited[nearest] = True
    return path


def _solve_order(problems: Sequence[Problem]) -> list[int]:
    """Input indices in the canonical solve order (independent of the input order)."""
    keys = [_key(problem) for problem in problems]
    ordered = sorted(range(len(problems)), key=lambda i: keys[i])  # stable: ties keep input
    order: list[int] = []
    for _, same_horizon in itertools.groupby(ordered, key=lambda i: keys[i][0]):
        group = list(same_horizon)
        points = np.array([keys[i][1:] for i in group], dtype=np.float64)
        order.extend(group[k] for k in _nearest_neighbour_path(points))
    return order


class _Solver:
    """Solves one chunk: warm from the previous point, else cold, else the hybrid.

    Every solve gets ``max_time`` (if any) to itself; a point whose solve runs out of time
    is reported as such, without trying the next kind of start.
    """

    def __init__(
        self,
        method: str,
        tol: float,
        warm_start: bool,
        options: dict[str, Any],
        cancel: _core.CancelToken | None = None,
    ):
        self.method = method
        self.tol = tol
        self.warm_start = warm_start and method in _WARM_METHODS
        self.min_segments = 0  # the chunk's finest warm mesh so far (see _SLOW_WARM_ITERATIONS)
        self.cancel = cancel
        self.options = dict(options) if cancel is None else {**options, "cancel": cancel}
        # What a warm start keeps of the batch's options: it is shooting on its own mesh,
        # from the nodes it is given.
        self.warm_options: dict[str, Any] = {
            "continuation": False,
            **{
                name: self.options[name]
                for name in ("max_iter", "output_points", "verbose", "max_time", "cancel")
                if name in self.options
            },
        }

    def _warm(
        self, problem: Problem, previous: Solution, before: Solution | None = None
    ) -> Solution | None:
        """Shooting from ``previous``'s trajectory (extrapolated along the line from
        ``before``, if given), on its mesh or a finer one; ``None`` when it does not apply or
        fails (other than by running out of time)."""
        same_horizon = previous.converged and previous.problem.T == problem.T
        if not same_horizon or previous.method not in _WARM_METHODS or problem.limits:
            return None
        step = _extrapolation(before, previous, problem)
        segments = max(previous.segments or 0, self.min_segments)
        solution = self._warm_on(problem, previous, segments, before, step)
        if solution is None and 2 * segments <= _MAX_WARM_SEGMENTS:
            segments *= 2
            solution = self._warm_on(problem, previous, segments, before, step)
        if solution is not None and solution.converged:
            if solution.iterations > _SLOW_WARM_ITERATIONS:
                segments *= 2
            self.min_segments = max(self.min_segments, min(segments, _MAX_WARM_SEGMENTS))
        return solution

    def _warm_on(
        self,
        problem: Problem,
        previous: Solution,
        segments: int,
        before: Solution | None,
        step: float,
    ) -> Solution | None:
        """Shooting on ``segments`` uniform segments from ``previous``'s trajectory, plus
        ``step`` times its difference from ``before``'s."""
        # Node values z(t_k), k = 0..N-1, from the previous solution's dense output (exact at
        # the nodes it integrates from, integrated between them); the first node's state is
        # the new x0.
        if segments == previous.segments and previous.node_times is not None:
            times = previous.node_times[:-1]
        else:
            times = np.linspace(0.0, problem.T, segments + 1)[:-1]
        nodes = previous(times)
        if before is not None and step != 0.0:
            nodes = nodes + step * (nodes - before(times))
        guess = np.ascontiguousarray(nodes.T)
        solution = solve(problem, "shooting", self.tol, initial_guess=guess, **self.warm_options)
        solution = solution.with_start("warm")
        return solution if self._final(solution) else None

    def _final(self, solution: Solution) -> bool:
        """Whether ``solution`` is the point's answer; raises if the batch was cancelled."""
        if solution.status is Status.interrupted or (
            self.cancel is not None and self.cancel.is_set()
        ):
            raise _Cancelled
        return solution.converged or solution.status is Status.time_limit

    def _continued(
        self, problem: Problem, previous: Solution, depth: int, before: Solution | None = None
    ) -> Solution | None:
        """Shooting from ``previous`` (extrapolated from ``before``); when that fails,
        through the problem halfway between the two (every parameter but ``T``
        interpolated), recursively ``depth`` times."""
        direct = self._warm(problem, previous, before)
        if direct is not None or depth == 0 or previous.problem.T != problem.T:
            return direct
        middle = problem.replace(
            **{
                name: (getattr(previous.problem, name) + getattr(problem, name)) / 2.0
                for name in ("x0", "xf", "Q", "R", "alpha", "beta")
            }
        )
        halfway = self._continued(middle, previous, depth - 1)
        if halfway is None:
            return None
        return self._continued(problem, halfway, depth - 1)

    def chunk(self, problems: Sequence[Problem]) -> list[Solution]:
        solutions: list[Solution] = []
        last: Solution | None = None  # the chunk's last converged solution
        before: Solution | None = None  # and the one before it
        for problem in problems:
            solution = None
            if self.warm_start and last is not None:
                solution = self._continued(problem, last, _CONTINUATION_DEPTH, before)
            if solution is None:
                solution = solve(problem, self.method, self.tol, **self.options).with_start("cold")
                if not self._final(solution) and self.method == "shooting":
                    fallback = solve(problem, "hybrid", self.tol, **self.options)
                    solution = fallback.with_start("fallback")
                    self._final(solution)  # raises if the batch was cancelled meanwhile
            solutions.append(solution)
            if solution.converged:
                before, last = last, solution
        return solutions


#: How a batch solves each chunk: method, tol, warm_start and the solve options.
_Settings = tuple[str, float, bool, dict[str, Any]]


def _solve_chunk(
    problems: Sequence[Problem], settings: _Settings, cancel: _core.CancelToken | None = None
) -> tuple[str, list[Solution]]:
    """Solve one chunk; runs in a thread (with the batch's ``cancel`` token) or on a Dask
    worker (without: a token does not cross processes).

    Returns the worker's package version with the solutions, so that a cluster whose
    workers run another version of ballbeam-cpp is detected rather than mixed in.
    """
    solver = _Solver(*settings, cancel)
    return str(_core.__version__), solver.chunk(problems)


def progress_bar(total: int, done: int, enabled: bool, label: str) -> Any:
    """A tqdm bar on stderr with count, rate and ETA (a disabled one when not ``enabled``)."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=done,
        unit="solve",
        desc=label,
        file=sys.stderr,
        disable=not enabled,
        dynamic_ncols=True,
        leave=True,
    )


class Batch:
    """A validated batch: its problems, solve settings and canonical chunks.

    The chunks depend only on the set of problems and ``chunk_size``; :meth:`stream` solves
    any subset of them (all of them for :func:`solve_many`, the unfinished ones for a
    resumed sweep) in threads or on a Dask cluster.
    """

    def __init__(
        self,
        problems: Iterable[Problem],
        method: str,
        tol: float,
        warm_start: bool,
        chunk_size: int,
        options: dict[str, Any],
    ) -> None:
        try:
            points = iter(problems)
        except TypeError:
            raise TypeError(
                f"problems must be an iterable of Problem, got {type(problems).__name__}"
            ) from None
        self.problems = list(points)
        for index, problem in enumerate(self.problems):
            if not isinstance(problem, Problem):
                raise TypeError(
                    f"problems[{index}] must be a Problem, got {type(problem).__name__}"
                )
        # The options are checked as solve() checks them, once up front (so that a bad option is
        # an error even without points), then with each point's limits below.
        check_options(None, method, tol=tol, **{**options, "cancel": None})
        self.tol = float(tol)
        integral = isinstance(chunk_size, numbers.Integral) and not isinstance(chunk_size, bool)
        if not integral or chunk_size < 1:
            raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
        if not isinstance(warm_start, (bool, np.bool_)):
            raise ValueError(f"warm_start must be True or False, got {warm_start!r}")
        if "cancel" in options:
            raise ValueError(
                "cancel is not an option of a batch: it stops its own solves on Ctrl-C or an error"
            )
        # Every point is checked as solve() would check it, so that a bad option or a limit
        # the method cannot model is an error now, not in a worker after hours of solving.
        for problem in self.problems:
            check_options(problem, method, tol=self.tol, **options)
        self.method = method
        self.warm_start = bool(warm_start)
        self.options = dict(options)
        self.settings: _Settings = (method, self.tol, self.warm_start, self.options)
        order = _solve_order(self.problems)
        size = int(chunk_size)
        self.chunks = [order[i : i + size] for i in range(0, len(order), size)]

    def _run(self, chunk: list[int], cancel: _core.CancelToken) -> list[Solution]:
        return _solve_chunk([self.problems[i] for i in chunk], self.settings, cancel)[1]

    def solve(self, workers: int, client: Any, progress: bool) -> list[Solution]:
        """The solutions of all the problems, in their order, with a progress bar."""
        results: dict[int, Solution] = {}
        with progress_bar(len(self.problems), 0, progress, "solve_many") as bar:
            for chunk, solutions in self.stream(self.chunks, workers, client):
                # Each chunk's solutions land at their indices, whatever the finishing order.
                results.update(zip(chunk, solutions))
                bar.update(len(chunk))
        return [results[index] for index in range(len(self.problems))]

    def stream(
        self, chunks: Sequence[list[int]], workers: int, client: Any = None
    ) -> Generator[Completed, None, None]:
        """Yield each of ``chunks`` with its solutions as it finishes (in any order).

        Closing the iterator early (an exception or KeyboardInterrupt here or in the
        consumer) stops the running chunks through the shared cancel token (their results
        are dropped), cancels the chunks not yet started and waits for the worker threads.
        """
        if client is not None:
            yield from self._stream_dask(chunks, client)
            return
        if not chunks:
            return
        cancel = _core.CancelToken()
        pool = ThreadPoolExecutor(max_workers=min(workers, len(chunks)))
        try:
            futures = [pool.submit(self._run, chunk, cancel) for chunk in chunks]
            owner: dict[Future[list[Solution]], int] = {f: i for i, f in enumerate(futures)}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=_WAIT_S, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=owner.__getitem__):
                    yield chunks[owner[future]], future.result()
        finally:
            # Nothing is left to solve after a normal end; otherwise the running solves stop
            # within milliseconds and the queued chunks never start.
            cancel.set()
            pool.shutdown(wait=True, cancel_futures=True)

    def _stream_dask(self, chunks: Sequence[list[int]], client: Any) -> Iterator[Completed]:
        from dask.distributed import as_completed as dask_as_completed

        threads = sum(client.nthreads().values())
        if threads < 1:
            raise RuntimeError("the Dask cluster has no workers")
        pending = iter(chunks)
        owner: dict[str, list[int]] = {}

        def submit(chunk: list[int]) -> Any:
            problems = [self.problems[i] for i in chunk]
            future = client.submit(_solve_chunk, problems, self.settings, pure=False)
            owner[future.key] = chunk
            return future

        live = {
            submit(chunk) for chunk in itertools.islice(pending, _DASK_CHUNKS_PER_THREAD * threads)
        }
        running: Any = dask_as_completed(list(live))  # type: ignore[no-untyped-call]
        try:
            for future in running:
                live.discard(future)
                version, solutions = future.result()
                if version != _core.__version__:
                    raise RuntimeError(
                        f"a Dask worker runs ballbeam-cpp {version}, this process "
                        f"{_core.__version__}: install the same version on every worker"
                    )
                chunk = owner.pop(future.key)
                following = next(pending, None)
                if following is not None:
                    submitted = submit(following)
                    live.add(submitted)
                    running.add(submitted)
                future.release()
                yield chunk, solutions
        finally:
            if live:
                client.cancel(list(live))


def worker_count(workers: object) -> int:
    """The number of threads for ``workers`` (``None``: one per CPU); refuses anything but an
    integer >= 1."""
    if workers is None:
        return os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise ValueError(f"workers must be None or an integer >= 1, got {workers!r}")
    return int(workers)


def checked_client(client: object) -> Any:
    """``client`` if it is ``None`` or looks like a Dask client (it has ``submit``)."""
    if client is not None and not callable(getattr(client, "submit", None)):
        raise ValueError(
            f"client must be None or a dask.distributed.Client, got {type(client).__name__}"
        )
    return client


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
    method : {"shooting", "collocation", "hybrid"}
        As in :func:`ballbeam_cpp.solve`.
    tol : float, default 1e-10
        As in :func:`ballbeam_cpp.solve`.
    workers : int, optional
        Number of threads, >= 1; ``None`` means ``os.cpu_count()``. Ignored with ``client``.
    warm_start : bool, default True
        Start each shooting solve from the nodes of the previous point of its chunk when that
        one converged with the same ``T`` (so the same automatic segment count). Only
        shooting can be warm-started: warm solves use method ``"shooting"`` for methods
        ``"shooting"`` and ``"hybrid"``, and ``"collocation"`` points are all solved cold.
    progress : bool, default True
        Show a progress bar (count, rate, ETA) on stderr.
    chunk_size : int, default 16
        Points per chunk, >= 1: a chunk is solved sequentially (warm starts chain within it),
        the chunks in parallel.
    client : dask.distributed.Client, optional
        Solve the chunks on this Dask cluster instead of in local threads (each worker
        needs the same version of ballbeam-cpp). The results are the same as local ones.
    **solve_options
        Other options of :func:`ballbeam_cpp.solve` (``max_iter``, ``max_time``,
        ``segments``, ``output_points``, ``continuation``, ``intervals``, ``mesh_tol``,
        ``verbose``; not ``cancel``). ``max_time`` bounds each solve: a point whose solve
        runs out of time is returned with ``Status.time_limit`` (no other start is tried
        for it), so such results depend on the machine's speed.

    Returns
    -------
    list of Solution
        One per problem, in the input order; ``Solution.start`` says how each was obtained:
        ``"warm"``; ``"cold"`` (the ordinary :func:`ballbeam_cpp.solve`, the first point of
        a chunk, or after a failed warm start); ``"fallback"`` (method ``"hybrid"`` after
        cold shooting failed). A failed solve is returned, not raised.

    Raises
    ------
    TypeError
        If an element of ``problems`` is not a :class:`Problem`, or an option is unknown.
    ValueError
        If an option is invalid (as in :func:`ballbeam_cpp.solve`), checked for every
        point before any is solved.
    KeyboardInterrupt
        On Ctrl-C: the running solves stop within milliseconds, the worker threads are
        joined and nothing is returned (see the module notes).

    Notes
    -----
    The points are solved in a canonical order (see the module notes): sorted by
    ``(T, x0, xf, alpha, beta, Q, R)``, along a nearest-neighbour path within each ``T``, cut
    into chunks of ``chunk_size``. A point's result depends only on the set of problems and
    ``chunk_size``, so it is bit-for-bit the same whatever ``workers``, the input order and
    whether it ran on a Dask cluster. With ``warm_start=False`` every result is that of
    ``solve(problem, method, tol, ...)``. A warm result converges to the same solution as a
    cold one, to within the tolerance.
    """
    if not isinstance(progress, (bool, np.bool_)):
        raise ValueError(f"progress must be True or False, got {progress!r}")
    threads, dask_client = worker_count(workers), checked_client(client)
    run = Batch(problems, method, tol, warm_start, chunk_size, dict(solve_options))
    return run.solve(threads, dask_client, bool(progress))
