"""Rating maps: :func:`rate_controllers` and ``ballbeam-cpp compare --vary``.

A rating map rates controllers against the optimum over a whole grid of problems, such as a
region of initial states: the optimum at every point is solved as a sweep solves it (the same
chunks, warm starts and table machinery), and each controller is designed for the point's
problem and simulated from it by the worker that solved the point. Each (point, controller) is
one row of the table, written as the chunks finish (docs/design-compare.md).
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, Union

import numpy as np
import numpy.typing as npt

from . import _core, _display
from ._table import Row, Schema, Table, checked_path
from .batch import Batch
from .compare import (
    ControllerRun,
    _named,
    _rate,
    contradicts,
    recheck_optimum,
    require_fixed_time,
)
from .controllers import Controller, optimal_open_loop
from .problem import Problem
from .solution import Solution
from .solve import DEFAULT_TOL, default_method
from .sweep import _PROBLEM_COLUMNS, _axes, _axes_of, _grid, _problem_values, _row, _solve_into

__all__ = [
    "MAP_COLUMNS",
    "MAP_SUMMARY_COLUMNS",
    "ControllerDesign",
    "RatingMap",
    "rate_controllers",
    "read_rating_map",
]

#: What :func:`rate_controllers` takes for a controller: one used as is at every point, or a
#: factory ``controller = factory(problem)`` called with each point's problem (returning
#: ``None`` for the optimum's own control replayed open loop).
ControllerDesign = Union[Controller, _core.Controller, Callable[[Problem], Any]]

#: The columns of the optimum, shared by a point's rows, as a sweep's table has them.
_OPTIMUM: Final = (
    *(*_PROBLEM_COLUMNS, "free_final"),
    *("method", "tol", "status", "converged", "start"),
)

#: Each column of a controller's run and the :class:`ControllerRun` field it holds.
_RUN: Final[tuple[tuple[str, str], ...]] = (
    ("run_status", "status"),
    ("J", "cost"),
    ("ratio", "ratio"),
    ("final_error", "terminal_error"),
    ("diverged", "diverged"),
    ("diverged_at", "diverged_at"),
    ("limits_broken", "violations"),
    ("violations", "violations"),
    ("max_u", "peak_u"),
    ("max_theta", "peak_theta"),
    ("max_r", "peak_r"),
    ("run_message", "message"),
)

#: The table's columns and their types, in order: ``index`` (the row, ``point * controllers
#: + k`` for the k-th controller), ``point`` (the grid point, C order), the point's problem and
#: optimum (as in a sweep's table, ``J_opt`` its cost), the controller's name and its run.
MAP_COLUMNS: Final[tuple[tuple[str, str], ...]] = (
    ("index", "int"),
    ("point", "int"),
    *((name, "float") for name in _PROBLEM_COLUMNS),
    ("free_final", "str"),
    ("method", "str"),
    ("tol", "float"),
    ("status", "str"),
    ("converged", "bool"),
    ("start", "str"),
    ("J_opt", "float"),
    ("controller", "str"),
    ("run_status", "str"),
    ("J", "float"),
    ("ratio", "float"),
    ("final_error", "float"),
    ("diverged", "bool"),
    ("diverged_at", "float"),
    ("limits_broken", "bool"),
    ("violations", "str"),
    ("max_u", "float"),
    ("max_theta", "float"),
    ("max_r", "float"),
    ("solve_time_s", "float"),
    ("run_time_s", "float"),
    ("message", "str"),
    ("run_message", "str"),
)

#: The columns a map run with ``in_memory=False`` returns (with ``index``): those of its
#: summary.
MAP_SUMMARY_COLUMNS: Final = ("controller", "ratio", "diverged", "limits_broken", "converged")

_MAP: Final = Schema(
    "rating map",
    MAP_COLUMNS,
    ("index", "point", *_PROBLEM_COLUMNS, "free_final", "method", "tol", "controller"),
    unit="row",
    flags="--vary, problem and --controller flags",
)


def _run_values(run: ControllerRun) -> Row:
    """A run's columns (``violations`` joined by ``;``; NaN for a run that reached T)."""
    values: Row = {column: getattr(run, name) for column, name in _RUN}
    values.update(limits_broken=bool(run.violations), violations=";".join(run.violations))
    return {**values, "diverged_at": math.nan if run.diverged_at is None else run.diverged_at}


def _not_run(message: str) -> Row:
    """The run columns of a controller that could not run at a point."""
    values: Row = {column: math.nan for column, _ in _RUN}
    values.update(run_status="not_run", diverged=False, limits_broken=False, violations="")
    return {**values, "run_message": message}


def _controller(design: Any, optimum: Solution) -> Any:
    """The controller of ``design`` at the point of ``optimum`` (None: none can be made)."""
    if isinstance(design, (Controller, _core.Controller)):
        return design
    made = design(optimum.problem)
    if made is None and optimum.converged:  # the optimum replayed
        return optimal_open_loop(optimum)
    return made


@dataclass(frozen=True)
class _Rater:
    """What the worker that solved a point makes of its optimum: one row per controller."""

    names: tuple[str, ...]
    designs: tuple[Any, ...]

    def __call__(self, point: int, optimum: Solution) -> list[Row]:
        """The point's rows; a run that contradicts J* re-solves the optimum first (as
        :func:`~ballbeam_cpp.compare` does)."""
        rows, low = self._rows(point, optimum)
        if low is None:
            return rows
        again, note = recheck_optimum(optimum.problem, optimum, low.name, low.cost)
        if again is not optimum:
            rows, _ = self._rows(point, again)
        return [{**row, "message": f"{row['message']}; {note}"} for row in rows]

    def _rows(self, point: int, optimum: Solution) -> tuple[list[Row], ControllerRun | None]:
        """The rows, and the cheapest run that contradicts J* (None: none does)."""
        solved = _row(point, optimum)
        shared: Row = {name: solved[name] for name in _OPTIMUM}
        cost = optimum.cost if optimum.converged else math.nan
        shared.update(point=point, J_opt=cost, solve_time_s=solved["solve_time_s"])
        shared["message"] = solved["message"]
        rows = []
        low: ControllerRun | None = None
        for k, (name, design) in enumerate(zip(self.names, self.designs)):
            started = time.perf_counter()
            controller = _controller(design, optimum)
            if controller is None:
                values = _not_run(f"no optimum to replay: {optimum.message}")
            else:
                run = _rate(name, optimum.problem, controller, cost)
                if contradicts(run, optimum) and (low is None or run.cost < low.cost):
                    low = run
                values = _run_values(run)
            index = point * len(self.names) + k
            row = {"index": index, **shared, "controller": name, **values}
            rows.append({**row, "run_time_s": time.perf_counter() - started})
        return rows, low


def _checked_design(name: str, design: Any, problem: Problem) -> None:
    """Refuse a design that is no controller, or a factory that does not make one at the
    grid's first point (before any solve)."""
    if isinstance(design, (Controller, _core.Controller)):
        return
    if not callable(design):
        raise TypeError(
            f"controller {name!r} must be a Controller, a _core.Controller or a factory "
            f"controller = factory(problem), got {type(design).__name__}"
        )
    try:
        made = design(problem)
    except TypeError as error:
        raise TypeError(
            f"controller {name!r}: a callable in a rating map is a factory called with each "
            f"point's Problem, and this one raised TypeError: {error} (give a control law "
            "u = f(t, x) as lambda problem: f)"
        ) from error
    if made is not None and not callable(made) and not isinstance(made, Controller):
        raise TypeError(
            f"controller {name!r}: its factory must return a Controller, a _core.Controller, "
            f"a callable u = f(t, x) or None (the optimum replayed), got {type(made).__name__}"
        )


def _check_picklable(names: Sequence[str], designs: Sequence[Any]) -> None:
    """Refuse, before any solve, a controller that cannot be sent to Dask workers."""
    from distributed.protocol.pickle import dumps

    for name, design in zip(names, designs):
        try:
            dumps(design)  # type: ignore[no-untyped-call]
        except Exception as error:  # whatever the pickler raises
            raise ValueError(
                f"controller {name!r} cannot be sent to the Dask workers ({error}): give a "
                "picklable one, such as a function or class of an importable module, or "
                "rate on this machine (no client, no --dask)"
            ) from None


def rate_controllers(
    problem: Problem | None,
    controllers: Mapping[str, ControllerDesign] | Sequence[ControllerDesign],
    vary: Mapping[str, Sequence[float]],
    output: str | os.PathLike[str] | None = None,
    method: str | None = None,
    tol: float = DEFAULT_TOL,
    *,
    workers: int | None = None,
    warm_start: bool = True,
    chunk_size: int = 16,
    client: Any = None,
    resume: bool = False,
    progress: bool = True,
    in_memory: bool = True,
    **solve_options: Any,
) -> RatingMap:
    """Rate controllers against the optimum at every point of a grid: a rating map.

    The optimum at each point is solved as :func:`ballbeam_cpp.run_sweep` solves it; the
    worker that solved a point then makes each controller for the point's problem and runs
    it as :func:`ballbeam_cpp.compare` does.

    Parameters
    ----------
    problem : Problem or None
        The fixed parameters (``None``: the paper's).
    controllers : mapping of name to controller or factory, or sequence of them
        A :class:`~ballbeam_cpp.controllers.Controller` or ``_core.Controller`` is used as is
        at every point; any other callable is a factory, ``controller = factory(problem)``
        with each point's problem (such as :func:`ballbeam_cpp.controllers.lqr`), returning
        what ``compare`` takes or ``None`` (the optimum replayed open loop). Unnamed ones
        take their ``name`` or ``__name__``.
    vary, resume, progress
        As in :func:`ballbeam_cpp.run_sweep`.
    in_memory : bool, default True
        Return the whole table. If False (with ``output``), the map holds only what its
        summary needs (:data:`MAP_SUMMARY_COLUMNS`, about 20 bytes a row) and returns that;
        the whole table is at ``output`` (:func:`read_rating_map`).
    output : path, optional
        The table (``.csv``, ``.npz``, ``.parquet``), as in ``run_sweep``; None: memory only.
    method : str, optional
        The optimum's; default shooting, collocation if a point has limits.
    tol, workers, warm_start, chunk_size, client, **solve_options
        As in :func:`ballbeam_cpp.solve_many`; with ``client`` the controllers must pickle.

    Returns
    -------
    RatingMap
        One row per point and controller, in grid order (:data:`MAP_COLUMNS`, only
        :data:`MAP_SUMMARY_COLUMNS` and ``index`` unless ``in_memory``); a diverged run or a
        failed optimum is a row, not an error.

    Raises
    ------
    TypeError, ValueError
        If a controller, a factory's at the first point, a varied value, an option or
        ``output`` is invalid (as in ``run_sweep``), checked before any solve.
    KeyboardInterrupt
        When interrupted; the rows finished so far are on disk. What a factory or a Python
        controller raises comes through unchanged.

    Examples
    --------
    >>> import ballbeam_cpp
    >>> from ballbeam_cpp import controllers
    >>> vary = {"x0_1": [2.0, 3.0]}
    >>> table = ballbeam_cpp.rate_controllers(None, [controllers.lqr], vary, progress=False)
    >>> table.controllers, [round(float(r), 4) for r in table["ratio"]]
    (('lqr',), [1.0003, 1.0048])
    """
    base = Problem() if problem is None else problem
    if not isinstance(base, Problem):
        raise TypeError(f"problem must be a Problem or None, got {type(base).__name__}")
    axes = _axes(vary)
    if resume and output is None:
        raise ValueError("resume needs the output table to continue")
    target = None if output is None else checked_path(output, bool(resume))
    problems = _grid(base, axes)
    require_fixed_time(problems[0])  # free_T is the same at every point
    names, designs = _designs(controllers, problems[0], client is not None)
    limited = any(default_method(point) == "collocation" for point in problems)
    method = method or ("collocation" if limited else "shooting")
    batch = Batch(problems, method, tol, workers, client, warm_start, chunk_size, solve_options)
    if not isinstance(in_memory, (bool, np.bool_)):
        raise ValueError(f"in_memory must be True or False, got {in_memory!r}")
    if not in_memory and output is None:
        raise ValueError("in_memory=False needs the output table to hold the rows")
    keep = None if in_memory else MAP_SUMMARY_COLUMNS
    table = Table(_MAP, target, list(axes), len(batch.problems) * len(names), keep)
    if resume:
        table.resume(functools.partial(_planned, batch, names))
    _solve_into(table, batch, _Rater(names, designs), len(names), bool(progress))
    return RatingMap(table.arrays(), axes, names)


def _designs(
    controllers: Mapping[str, Any] | Sequence[Any], first: Problem, dask: bool
) -> tuple[tuple[str, ...], tuple[Any, ...]]:
    """The controllers' names and designs, checked at the ``first`` point (and to pickle
    for ``dask``)."""
    named = _named(controllers)
    names, designs = tuple(name for name, _ in named), tuple(design for _, design in named)
    if not names or len(set(names)) != len(names):
        raise ValueError(f"controllers must have distinct names, at least one, got {names!r}")
    for name, design in named:
        _checked_design(name, design, first)
    if dask:
        _check_picklable(names, designs)
    return names, designs


def _planned(batch: Batch, names: Sequence[str], index: int, recorded: Row) -> Row:
    """The identity of the map's row ``index``: its point's problem, solver and controller."""
    point, k = divmod(index, len(names))
    row: Row = {"index": index, "point": point, **_problem_values(batch.problems[point])}
    row.update(method=batch.method_of(recorded["start"]), tol=batch.tol)
    return {**row, "controller": names[k]}


def read_rating_map(path: str | os.PathLike[str]) -> RatingMap:
    """Read a rating map's table written by :func:`rate_controllers`.

    Parameters
    ----------
    path : str or path-like
        The table (``.csv``, ``.npz`` or ``.parquet``).

    Returns
    -------
    RatingMap
        The table in grid order, with the rows still only in the journal of an interrupted
        NPZ or Parquet map; the controllers in order of first appearance, and the axes as
        :func:`ballbeam_cpp.read_sweep` gives them (none for CSV).

    Raises
    ------
    FileNotFoundError
        If there is no table at ``path``.
    ValueError
        If ``path`` is not the name or the file of a rating map's table.
    """
    columns, varied = _MAP.read(path)
    names = tuple(dict.fromkeys(columns["controller"].tolist()))
    return RatingMap(columns, _axes_of(columns, varied), names)


class RatingMap:
    """The table of a rating map: one row per grid point and controller, in grid order and,
    at each point, the controllers in order.

    Printed (``str``), and in Jupyter, it shows its size and, per controller, how often it
    diverged or broke a limit and its ratios ``J / J*``; :meth:`to_pandas` gives the table
    as a pandas DataFrame.

    Attributes
    ----------
    columns : dict of str to ndarray
        The table by column (see :data:`MAP_COLUMNS`).
    axes : dict of str to ndarray
        The values of each varied parameter, in grid order (empty for a CSV table read back).
    controllers : tuple of str
        The controllers' names, in order.
    """

    def __init__(
        self,
        columns: dict[str, npt.NDArray[Any]],
        axes: Mapping[str, Sequence[float] | npt.NDArray[np.float64]],
        controllers: Sequence[str],
    ) -> None:
        self.columns = columns
        self.axes = {name: np.asarray(values, dtype=np.float64) for name, values in axes.items()}
        self.controllers = tuple(controllers)

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's shape, one entry per varied parameter."""
        return tuple(values.size for values in self.axes.values())

    def __len__(self) -> int:
        return int(self.columns["index"].size)

    @property
    def points(self) -> int:
        """Number of grid points in the table (its rows over the controllers)."""
        return len(self) // max(1, len(self.controllers))

    def __getitem__(self, name: str) -> npt.NDArray[Any]:
        """A column by name."""
        return self.columns[name]

    @property
    def failed(self) -> int:
        """Number of points whose optimum did not converge."""
        return int(np.count_nonzero(~self.columns["converged"])) // max(1, len(self.controllers))

    def of(self, controller: str) -> dict[str, npt.NDArray[Any]]:
        """The rows of ``controller`` by column, in grid order."""
        if controller not in self.controllers:
            raise KeyError(f"no controller {controller!r}; one of {', '.join(self.controllers)}")
        chosen = self.columns["controller"] == controller
        return {name: values[chosen] for name, values in self.columns.items()}

    def grid(self, name: str, controller: str) -> npt.NDArray[Any]:
        """Column ``name`` of ``controller`` arranged on the grid, shape :attr:`shape`.

        Raises
        ------
        ValueError
            If the table is not that of a complete map with known :attr:`axes`.
        """
        size = math.prod(self.shape)
        complete = np.array_equal(self.columns["index"], np.arange(len(self)))
        if not self.axes or not complete or len(self) != size * len(self.controllers):
            raise ValueError(
                "grid() needs the table of a complete rating map with known axes "
                "(a CSV table read back has none: write NPZ or Parquet to keep them)"
            )
        return self.of(controller)[name].reshape(self.shape)

    def diverged_share(self, controller: str) -> float:
        """The share of the points at which ``controller`` diverged, in [0, 1]."""
        diverged = self.of(controller)["diverged"]
        return float(np.count_nonzero(diverged)) / max(1, diverged.size)

    def to_pandas(self) -> Any:
        """Return the table as a pandas DataFrame, one row per point and controller.

        Returns
        -------
        pandas.DataFrame
            Index ``index`` and the other columns of :data:`MAP_COLUMNS`, with their types;
            copies of :attr:`columns`, equal to them bit for bit.

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install "ballbeam-cpp[pandas]"``).
        """
        return _MAP.frame(self.columns, "RatingMap.to_pandas")

    def _summary(self) -> _display.Summary:
        """The size, and per controller its divergences, broken limits and ratios."""
        number = _display.number
        rows = []
        for name in self.controllers:
            run = self.of(name)
            finite = run["ratio"][np.isfinite(run["ratio"])]
            ratios = (
                (number(np.median(finite)), number(finite.max())) if finite.size else ("-",) * 2
            )
            broke = np.count_nonzero(run["limits_broken"])
            rows.append((name, f"{100 * self.diverged_share(name):.1f} %", str(broke), *ratios))
        header = ("controller", "diverged", "broke limits", "median J/J*", "worst J/J*")
        points = self.points
        grid = " x ".join(map(str, self.shape)) or "unknown (a CSV table)"
        size = _display.Table((("points", str(points)), ("grid", grid)))
        status = f"{points} points, {len(self.controllers)} controllers, {self.failed} failed"
        return _display.Summary(
            "RatingMap", status, self.failed == 0, (size, _display.Table(tuple(rows), header))
        )

    def _repr_html_(self) -> str:
        """Jupyter's view: the size and the controllers' table."""
        return self._summary().html()

    def __str__(self) -> str:
        """The summary as text: the size and the controllers' table."""
        return self._summary().text()

    def __repr__(self) -> str:
        shape = dict(zip(self.axes, self.shape))
        return (
            f"RatingMap(points={self.points}, varied={shape!r}, controllers={self.controllers!r})"
        )
