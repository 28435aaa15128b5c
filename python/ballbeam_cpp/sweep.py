"""Parameter sweeps: :func:`run_sweep`, :func:`read_sweep` and ``ballbeam-cpp sweep``.

A sweep solves the problem over the Cartesian grid of a few varied parameters in the chunks of
:func:`ballbeam_cpp.solve_many` and writes one row per point to a CSV, NPZ or Parquet table as
they finish, so that an interrupted sweep keeps its rows and can resume (docs/design-sweep.md).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any, Final, overload

import numpy as np
import numpy.typing as npt

from . import _display, _table
from ._table import Row, Schema, Table, checked_path
from .batch import Batch, Finish, progress_bar
from .problem import LIMITS, Problem
from .solution import Solution
from .solve import DEFAULT_TOL

__all__ = ["PARAMETERS", "SUMMARY_COLUMNS", "SweepResult", "parse_vary", "read_sweep", "run_sweep"]

#: Entries of the vectors x0, xf and Q, as named here (``x0_1`` is r(0)), and of S.
_ENTRIES: Final = tuple(f"{stem}_{i}" for stem in ("x0", "xf", "Q") for i in range(1, 5))
_S_ENTRIES: Final = tuple(f"S_{i}" for i in range(1, 5))
_Z0: Final = tuple(f"z0_{i}" for i in range(1, 9))

#: Parameters a sweep can vary: the scalars, each entry of x0, xf and Q, ``Q`` (all four
#: weights at once), the limits, the terminal weights of free components and the price of a
#: free final time.
PARAMETERS: Final = (
    *("T", "alpha", "beta", "R", *_ENTRIES[:8], "Q", *_ENTRIES[8:], *LIMITS),
    *(*_S_ENTRIES, "time_weight"),
)

#: Output formats by file suffix.
SUFFIXES: Final[tuple[str, ...]] = _table.SUFFIXES

#: Largest grid a sweep accepts.
MAX_POINTS: Final[int] = 10_000_000

_PROBLEM_COLUMNS: Final = (
    "T",
    "alpha",
    "beta",
    *_ENTRIES,
    "R",
    *LIMITS,
    *_S_ENTRIES,
    "time_weight",
)

#: The table's columns and their types, in order.
COLUMNS: Final[tuple[tuple[str, str], ...]] = (
    ("index", "int"),
    *((name, "float") for name in _PROBLEM_COLUMNS),
    ("free_final", "str"),
    ("method", "str"),
    ("tol", "float"),
    ("status", "str"),
    ("converged", "bool"),
    ("start", "str"),
    ("cost", "float"),
    ("T_opt", "float"),
    *((name, "float") for name in _Z0),
    ("iterations", "int"),
    ("segments", "int"),
    ("boundary_residual", "float"),
    ("intervals", "int"),
    ("max_defect", "float"),
    ("hamiltonian_spread", "float"),
    ("minimum", "str"),
    ("solve_time_s", "float"),
    ("message", "str"),
)
_NAMES: Final[tuple[str, ...]] = tuple(name for name, _ in COLUMNS)
_KIND: Final[dict[str, str]] = dict(COLUMNS)

#: The columns a sweep run with ``in_memory=False`` returns (with ``index``): those of its
#: summary.
SUMMARY_COLUMNS: Final = ("method", "status", "converged", "start", "cost")

#: The sweep's table; ``index``, the problem and ``method``/``tol`` must agree between a table
#: and the sweep that resumes it.
_SWEEP: Final = Schema(
    "sweep", COLUMNS, ("index", *_PROBLEM_COLUMNS, "free_final", "method", "tol")
)


# -- the grid -----------------------------------------------------------------------------


def parse_vary(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse a ``--vary`` value.

    Parameters
    ----------
    text : str
        ``NAME=START:STOP:COUNT`` (``COUNT`` evenly spaced values, both ends included) or
        ``NAME=V1,V2,...``, with ``NAME`` one of :data:`PARAMETERS`.

    Returns
    -------
    tuple of (str, tuple of float)
        ``NAME`` and its values.

    Raises
    ------
    ValueError
        If the name is unknown or the values are malformed.
    """

    def error(why: str) -> ValueError:
        return ValueError(f"--vary {text!r}: {why}")

    name, equals, spec = text.partition("=")
    name = name.strip()
    if not equals or not name:
        raise error("use NAME=START:STOP:COUNT or NAME=V1,V2,...")
    if name not in PARAMETERS:
        raise error(f"unknown parameter {name!r}; one of {', '.join(PARAMETERS)}")
    if ":" not in spec:
        try:
            values = tuple(float(item) for item in spec.split(","))
        except ValueError:
            raise error("values must be numbers separated by commas") from None
        if not all(map(math.isfinite, values)):
            raise error("values must be finite")
        if len(set(values)) != len(values):
            raise error("values must not repeat")
        return name, values
    parts = spec.split(":")
    if len(parts) != 3:
        raise error("a range is START:STOP:COUNT")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise error("a range is START:STOP:COUNT with numbers and an integer COUNT") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise error("START and STOP must be finite")
    if count < 1:
        raise error(f"COUNT must be >= 1, got {count}")
    if count == 1 and start != stop:
        raise error("COUNT 1 needs START == STOP")
    return name, tuple(np.linspace(start, stop, count).tolist())


def _axes(vary: Mapping[str, Sequence[float]]) -> dict[str, tuple[float, ...]]:
    """The checked values of each varied parameter."""
    axes: dict[str, tuple[float, ...]] = {}
    for name, values in vary.items():
        if name not in PARAMETERS:
            raise ValueError(f"vary: unknown parameter {name!r}; one of {', '.join(PARAMETERS)}")
        axes[name] = tuple(float(v) for v in values)
        if not axes[name]:
            raise ValueError(f"vary: {name} needs at least one value")
        if not all(map(math.isfinite, axes[name])):
            raise ValueError(f"vary: the values of {name} must be finite")
    if not axes:
        raise ValueError("vary: give at least one parameter to vary")
    if "Q" in axes and any(f"Q_{i}" in axes for i in range(1, 5)):
        raise ValueError("vary: Q (all four weights) and Q_i cannot both vary")
    size = math.prod(map(len, axes.values()))
    if size > MAX_POINTS:
        raise ValueError(f"vary: the grid has {size} points, more than {MAX_POINTS}")
    return axes


class _Grid(Sequence[Problem]):
    """The problems of the grid, in C order (the last parameter fastest), each made when asked
    for: a grid of any size takes the memory of its axes."""

    def __init__(self, base: Problem, axes: Mapping[str, Sequence[float]]) -> None:
        self.base = base
        self.axes = {name: tuple(values) for name, values in axes.items()}
        self.shape = tuple(map(len, self.axes.values()))
        self.size = math.prod(self.shape)

    def __len__(self) -> int:
        return self.size

    @overload
    def __getitem__(self, index: int) -> Problem: ...

    @overload
    def __getitem__(self, index: slice) -> Sequence[Problem]: ...

    def __getitem__(self, index: int | slice) -> Problem | Sequence[Problem]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self.size))]
        if not -self.size <= index < self.size:
            raise IndexError(f"grid point {index} out of range")
        position = np.unravel_index(int(index) % self.size, self.shape)
        values = {name: axis[k] for (name, axis), k in zip(self.axes.items(), position)}
        return _point(self.base, values)


def _grid(base: Problem, axes: Mapping[str, Sequence[float]]) -> _Grid:
    """The problems of the grid, in C order (the last parameter fastest)."""
    return _Grid(base, axes)


def _point(base: Problem, values: dict[str, float]) -> Problem:
    """``base`` with the varied values in; a value the problem refuses names the parameter."""
    fields: dict[str, Any] = {}
    for name, value in values.items():
        stem, _, entry = name.partition("_")
        if name == "Q" or (stem in ("x0", "xf", "Q", "S") and entry.isdigit()):
            vector = fields.setdefault(stem, getattr(base, stem).copy())
            vector[int(entry) - 1 if entry else slice(None)] = value
        else:
            fields[name] = value
    try:
        return base.replace(**fields)
    except ValueError as error:
        shown = ", ".join(f"{name}={value!r}" for name, value in values.items())
        raise ValueError(f"vary: the point {shown} is not a valid problem: {error}") from None


# -- rows and tables ----------------------------------------------------------------------


def _problem_values(problem: Problem) -> dict[str, float]:
    """The problem's columns (NaN for an unset limit and a fixed T's time_weight; free_final
    as its components, e.g. "3,4", "" when every end is fixed)."""
    vectors = np.concatenate((problem.x0, problem.xf, problem.Q, problem.S)).tolist()
    values = dict(zip((*_ENTRIES, *_S_ENTRIES), vectors))
    values.update((name, getattr(problem, name)) for name in ("T", "alpha", "beta", "R"))
    values["time_weight"] = math.nan if problem.time_weight is None else problem.time_weight
    values["free_final"] = ",".join(map(str, problem.free_final))
    return {**values, **dict.fromkeys(LIMITS, math.nan), **problem.limits}


#: What a column holds for a method without that diagnostic (e.g. collocation's segments).
_ABSENT: Final = {"int": 0, "float": math.nan, "str": ""}


def _row(index: int, solution: Solution) -> Row:
    row: Row = {"index": index, **_problem_values(solution.problem)}
    row.update(zip(_Z0, solution.z0.tolist()), status=str(solution.status))
    row["start"] = solution.start or ""
    for name in _NAMES:
        if name not in row:  # the solution's attribute of the same name
            value = getattr(solution, name)
            if value is None:
                value = _ABSENT[_KIND[name]]
            row[name] = str(value) if _KIND[name] == "str" else value
    return row


# -- results ------------------------------------------------------------------------------


class SweepResult:
    """The table of a sweep: one row per grid point, in grid order.

    In Jupyter it shows its size, axes and statuses; :meth:`to_pandas` gives the table as
    a pandas DataFrame and :meth:`to_xarray` the grid as an xarray Dataset.

    Attributes
    ----------
    columns : dict of str to ndarray
        The table by column (see :data:`COLUMNS`); ``index`` is the point's position in the
        grid (C order: the last varied parameter fastest).
    axes : dict of str to ndarray
        The values of each varied parameter, in grid order (empty when unknown, for a CSV
        table read back with :func:`read_sweep`). Superseded by the coordinates of
        :meth:`to_xarray`, which are these arrays; kept for code without xarray (such as
        :func:`ballbeam_cpp.plot.plot_sweep`).
    """

    def __init__(
        self,
        columns: dict[str, npt.NDArray[Any]],
        axes: Mapping[str, Sequence[float] | npt.NDArray[np.float64]],
    ) -> None:
        self.columns = columns
        self.axes = {name: np.asarray(values, dtype=np.float64) for name, values in axes.items()}

    @property
    def varied(self) -> tuple[str, ...]:
        """The varied parameters, in grid order."""
        return tuple(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's shape, one entry per varied parameter."""
        return tuple(values.size for values in self.axes.values())

    def __len__(self) -> int:
        return int(self.columns["index"].size)

    def __getitem__(self, name: str) -> npt.NDArray[Any]:
        """A column by name; ``"Q"`` (all four weights varied at once) is the ``Q_1`` column."""
        return self.columns["Q_1" if name == "Q" else name]

    @property
    def failed(self) -> int:
        """Number of points that did not converge."""
        return int(np.count_nonzero(~self.columns["converged"]))

    def grid(self, name: str) -> npt.NDArray[Any]:
        """Column ``name`` arranged on the grid.

        Superseded by :meth:`to_xarray`, whose data variables are these arrays with their
        coordinates; kept for code without xarray (such as
        :func:`ballbeam_cpp.plot.plot_sweep`).

        Parameters
        ----------
        name : str
            A column of :data:`COLUMNS`, or ``"Q"`` (the ``Q_1`` column).

        Returns
        -------
        ndarray
            A view of the column, shape :attr:`shape`.

        Raises
        ------
        ValueError
            If the table is not that of a complete sweep with known :attr:`axes`.
        """
        self._check_grid("grid()")
        return self[name].reshape(self.shape)

    def _check_grid(self, what: str) -> None:
        """Refuse to arrange an incomplete table or one without axes on the grid."""
        complete = np.array_equal(self.columns["index"], np.arange(len(self)))
        if not self.axes or not complete or len(self) != math.prod(self.shape):
            raise ValueError(
                f"{what} needs the table of a complete sweep with known axes "
                "(a CSV table read back has none: write NPZ or Parquet to keep them)"
            )

    def to_pandas(self) -> Any:
        """Return the table as a pandas DataFrame, one row per point, in grid order.

        Returns
        -------
        pandas.DataFrame
            Index ``index`` (the point's position in the grid) and the other columns of
            :data:`COLUMNS`, with their types (``int64``, ``float64``, ``bool``, strings);
            copies of :attr:`columns`, equal to them bit for bit.

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install "ballbeam-cpp[pandas]"``).

        Examples
        --------
        >>> import tempfile
        >>> from pathlib import Path
        >>> import ballbeam_cpp
        >>> folder = tempfile.TemporaryDirectory()
        >>> vary = {"x0_1": [1.0, 2.0]}
        >>> path = Path(folder.name) / "sweep.csv"
        >>> table = ballbeam_cpp.run_sweep(ballbeam_cpp.Problem(), vary, path, progress=False)
        >>> frame = table.to_pandas()
        >>> frame.index.name, frame["x0_1"].tolist(), frame["status"].tolist()
        ('index', [1.0, 2.0], ['converged', 'converged'])
        >>> folder.cleanup()
        """
        return _SWEEP.frame(self.columns, "SweepResult.to_pandas")

    def to_xarray(self) -> Any:
        """Return the grid of the sweep as an xarray Dataset.

        Returns
        -------
        xarray.Dataset
            One dimension per varied parameter, in grid order, with :attr:`axes` as its
            coordinates; every other column of :data:`COLUMNS` as a data variable on the
            grid (the arrays of :meth:`grid`), with its type. A varied parameter's column is its
            coordinate; the columns ``Q_1`` to ``Q_4`` stay data variables when ``Q``
            varies. Copies, equal to the table bit for bit.

        Raises
        ------
        ImportError
            If xarray is not installed (``pip install "ballbeam-cpp[xarray]"``).
        ValueError
            If the table is not that of a complete sweep with known axes (as :meth:`grid`).

        Examples
        --------
        >>> import tempfile
        >>> from pathlib import Path
        >>> import ballbeam_cpp
        >>> folder = tempfile.TemporaryDirectory()
        >>> vary = {"x0_1": [1.0, 2.0], "T": [5.0, 6.0, 7.0]}
        >>> path = Path(folder.name) / "sweep.npz"
        >>> grid = ballbeam_cpp.run_sweep(ballbeam_cpp.Problem(), vary, path, progress=False)
        >>> dataset = grid.to_xarray()
        >>> dict(dataset.sizes)
        {'x0_1': 2, 'T': 3}
        >>> round(float(dataset["cost"].sel(x0_1=2.0, T=6.0)), 6)  # the paper's J*
        8.36495
        >>> folder.cleanup()
        """
        xarray = _display.require("xarray", "xarray", "SweepResult.to_xarray")
        self._check_grid("to_xarray()")
        shape, names = self.shape, [name for name in _NAMES if name not in self.axes]
        variables = {name: (self.varied, self[name].reshape(shape).copy()) for name in names}
        coordinates = {name: values.copy() for name, values in self.axes.items()}
        return xarray.Dataset(variables, coords=coordinates)

    def _summary(self) -> _display.Summary:
        """The size, method, J*'s range, the axes and the statuses."""
        number = _display.number
        costs = self.columns["cost"][self.columns["converged"]]
        cost_range = f"{number(costs.min(), 10)} to {number(costs.max(), 10)}"
        rows = (
            ("points", str(len(self))),
            ("grid", " x ".join(map(str, self.shape)) or "unknown (a CSV table)"),
            ("method", ", ".join(dict.fromkeys(self.columns["method"].tolist()))),
            ("J* of the converged", cost_range if costs.size else _display.MISSING),
        )
        axes = tuple(
            (name, str(values.size), number(values[0]), number(values[-1]))
            for name, values in self.axes.items()
        )
        names, counts = np.unique(self.columns["status"], return_counts=True)
        statuses = tuple((str(n), str(c)) for n, c in zip(names.tolist(), counts.tolist()))
        tables = (
            _display.Table(rows),
            *((_display.Table(axes, ("varied", "values", "first", "last")),) if axes else ()),
            _display.Table(statuses, ("status", "points")),
        )
        status = f"{len(self)} points, {self.failed} failed"
        return _display.Summary("SweepResult", status, self.failed == 0, tables)

    def _repr_html_(self) -> str:
        """Jupyter's view: the size, method, J*'s range, the axes and the statuses."""
        return self._summary().html()

    def _repr_pretty_(self, printer: Any, cycle: bool) -> None:
        """IPython's plain-text view: :meth:`__str__`."""
        printer.text(str(self))

    def __str__(self) -> str:
        """The summary as text: the size, method, J*'s range, the axes and the statuses."""
        return self._summary().text()

    def __repr__(self) -> str:
        shape = dict(zip(self.varied, self.shape))
        return f"SweepResult(points={len(self)}, varied={shape!r}, failed={self.failed})"


def read_sweep(path: str | os.PathLike[str]) -> SweepResult:
    """Read a sweep table written by :func:`run_sweep`.

    Parameters
    ----------
    path : str or path-like
        The table (``.csv``, ``.npz`` or ``.parquet``).

    Returns
    -------
    SweepResult
        The table in grid order, with the rows still only in the journal of an interrupted
        NPZ or Parquet sweep. Its axes (empty for CSV) are each varied column's values in
        order of first appearance.

    Raises
    ------
    FileNotFoundError
        If there is no table at ``path``.
    ValueError
        If ``path`` is not the name or the file of a sweep table.
    """
    columns, varied = _SWEEP.read(path)
    return SweepResult(columns, _axes_of(columns, varied))


def _axes_of(columns: Mapping[str, npt.NDArray[Any]], varied: Sequence[str]) -> dict[str, Any]:
    """Each varied column's values in order of first appearance (``Q``: the ``Q_1`` column)."""
    return {
        name: list(dict.fromkeys(columns["Q_1" if name == "Q" else name].tolist()))
        for name in varied
    }


def run_sweep(
    base: Problem,
    vary: Mapping[str, Sequence[float]],
    output: str | os.PathLike[str],
    method: str = "shooting",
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
) -> SweepResult:
    """Solve ``base`` over the grid of the ``vary`` values and write the table to ``output``.

    Parameters
    ----------
    base : Problem
        The fixed parameters.
    vary : mapping of str to sequence of float
        Values of each varied parameter (names in :data:`PARAMETERS`); the grid is their
        Cartesian product, in C order (the last parameter fastest).
    output : path
        The table, ``.csv``, ``.npz`` or ``.parquet`` (with the ``[parquet]`` extra), written
        as the chunks finish; it must not exist unless ``resume``.
    method, tol, workers, warm_start, chunk_size, client, **solve_options
        As in :func:`ballbeam_cpp.solve_many` (``workers`` are threads, or worker processes
        for collocation and the hybrid).
    resume : bool, default False
        Continue the table at ``output`` of the same sweep, solving only its missing points.
    progress : bool, default True
        Show a progress bar on stderr.
    in_memory : bool, default True
        Return the whole table (about 0.5 kB a point in memory). If False, the sweep holds
        only what a point's summary needs (:data:`SUMMARY_COLUMNS`, about 40 bytes a point)
        and returns that; the whole table is at ``output`` (:func:`read_sweep`).

    Returns
    -------
    SweepResult
        The table in grid order (a point that failed is a row with its status and message),
        only the columns :data:`SUMMARY_COLUMNS` and ``index`` unless ``in_memory``.

    Raises
    ------
    TypeError
        If ``base`` is not a Problem.
    ValueError
        If a varied value, an option or ``output`` is invalid, or ``output`` exists without
        ``resume`` (or holds another sweep's table).
    KeyboardInterrupt
        When interrupted; the rows finished so far are on disk.
    """
    if not isinstance(base, Problem):
        raise TypeError(f"base must be a Problem, got {type(base).__name__}")
    axes = _axes(vary)
    target = checked_path(output, bool(resume))
    batch = Batch(
        _grid(base, axes), method, tol, workers, client, warm_start, chunk_size, solve_options
    )
    if not isinstance(in_memory, (bool, np.bool_)):
        raise ValueError(f"in_memory must be True or False, got {in_memory!r}")
    keep = None if in_memory else SUMMARY_COLUMNS
    table = Table(_SWEEP, target, list(axes), len(batch.problems), keep)
    if resume:
        table.resume(functools.partial(_planned, batch))
    _solve_into(table, batch, _sweep_rows, 1, progress)
    return SweepResult(table.arrays(), axes)


def _planned(batch: Batch, index: int, recorded: Row) -> Row:
    """The identity of the sweep's row ``index``: its point's problem and the solver's (the
    hybrid's for a point ``recorded`` as a fallback)."""
    row: Row = {"index": index, **_problem_values(batch.problems[index])}
    return {**row, "method": batch.method_of(recorded["start"]), "tol": batch.tol}


def _sweep_rows(index: int, solution: Solution) -> list[Row]:
    """A sweep's row of a point (made by the worker that solved it)."""
    return [_row(index, solution)]


def _solve_into(table: Table, batch: Batch, finish: Finish, per_point: int, progress: bool) -> None:
    """Solve the chunks of ``batch`` that ``table`` lacks, add the rows ``finish`` makes of
    their solutions (``per_point`` a point, those of point ``p`` indexed ``p * per_point + k``,
    each with the optimum's ``converged``) and close ``table``."""
    points_done = np.asarray(table.done.reshape(-1, per_point).all(axis=1))
    todo = [chunk for chunk in batch.chunks if not points_done[chunk].all()]
    done = int(np.count_nonzero(points_done))
    del points_done
    failed = table.failures(per_point)
    label = table.schema.what
    with table, progress_bar(len(batch.problems), done, progress, label) as bar:
        if failed:
            bar.set_postfix(failed=failed)
        with contextlib.closing(_stream(batch, todo, finish)) as stream:
            for chunk, made in stream:
                # A chunk re-solved on resume reproduces its recorded rows: keep those.
                rows = [row for part in made for row in part if not table.done[row["index"]]]
                solved = sum(not table.done[point * per_point] for point in chunk)
                table.add(rows)
                failed += sum(not row["converged"] for row in rows if row["index"] % per_point == 0)
                if failed:
                    bar.set_postfix(failed=failed)
                bar.update(solved)


#: The chunks' results as they finish (a seam the interruption tests cut into).
_stream = Batch.stream
