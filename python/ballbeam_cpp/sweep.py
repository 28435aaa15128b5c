"""Parameter sweeps: :func:`run_sweep` and ``ballbeam-cpp sweep``.

A sweep solves the problem on the Cartesian grid of a few varied parameters (the others
fixed), with :func:`ballbeam_cpp.solve_many`'s warm starts and chunks, and writes one row per
point to a table (CSV, NPZ or Parquet) *as the chunks finish*:

* CSV: rows are appended to the file itself and flushed chunk by chunk;
* NPZ and Parquet cannot be appended to, so finished rows go to a journal next to the
  output (``<output>.journal.csv``, flushed chunk by chunk) and the output is rewritten
  atomically (a temporary file renamed over it) every few seconds and at the end, when
  the journal is removed.

So an interrupted or crashed sweep leaves a valid table with what was done (for NPZ and
Parquet: the last snapshot, with the rest in the journal), and ``resume=True`` reads both
back and solves only the chunks that are not complete. A chunk's results depend on nothing
but its own points (its first point is solved cold), so a resumed sweep writes exactly the
rows an uninterrupted one would have (all but the ``solve_time_s`` column).
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from .batch import Batch, checked_client, progress_bar, worker_count
from .io import check_file_name
from .problem import Problem
from .solution import Solution
from .solve import DEFAULT_TOL

__all__ = ["PARAMETERS", "SweepResult", "parse_vary", "read_sweep", "run_sweep"]

#: Entries of the vectors x0, xf and Q (``x0_1`` is r(0)) and the limits, as named here.
_ENTRIES: Final = tuple(f"{stem}_{i}" for stem in ("x0", "xf", "Q") for i in range(1, 5))
_LIMITS: Final = ("umax", "theta_max", "r_max")

#: Parameters a sweep can vary: the scalars, each entry of x0, xf and Q, ``Q`` (all four
#: weights at once) and the limits.
PARAMETERS: Final = ("T", "alpha", "beta", "R", *_ENTRIES[:8], "Q", *_ENTRIES[8:], *_LIMITS)

#: Output formats by file suffix.
SUFFIXES: Final[tuple[str, ...]] = (".csv", ".npz", ".parquet")

#: Largest grid a sweep accepts (its table is held in memory).
MAX_POINTS: Final[int] = 10_000_000

#: Fewest seconds between two snapshots of an NPZ or Parquet table; a snapshot is also
#: never taken sooner than 10 times the last one took, so rewriting stays a small share.
_SNAPSHOT_INTERVAL_S: Final[float] = 2.0

_PROBLEM_COLUMNS: Final = ("T", "alpha", "beta", *_ENTRIES, "R", *_LIMITS)

#: The table's columns and their types, in order.
COLUMNS: Final[tuple[tuple[str, str], ...]] = (
    ("index", "int"),
    *((name, "float") for name in _PROBLEM_COLUMNS),
    ("method", "str"),
    ("tol", "float"),
    ("status", "str"),
    ("converged", "bool"),
    ("start", "str"),
    ("cost", "float"),
    *((f"z0_{i}", "float") for i in range(1, 9)),
    ("iterations", "int"),
    ("segments", "int"),
    ("boundary_residual", "float"),
    ("hamiltonian_spread", "float"),
    ("solve_time_s", "float"),
    ("message", "str"),
)
_KINDS: Final[dict[str, str]] = dict(COLUMNS)
_NAMES: Final[tuple[str, ...]] = tuple(name for name, _ in COLUMNS)

#: Columns that must agree between a table and the sweep that resumes it.
_IDENTITY: Final[tuple[str, ...]] = ("index", *_PROBLEM_COLUMNS, "method", "tol")

Row = dict[str, Any]


# -- the grid -----------------------------------------------------------------------------


def _vary_error(text: str, why: str) -> ValueError:
    return ValueError(f"vary {text!r}: {why}")


def parse_vary(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse ``NAME=START:STOP:COUNT`` (``COUNT`` evenly spaced values, both ends included)
    or ``NAME=V1,V2,...`` (a list) into ``(NAME, values)``.

    Raises
    ------
    ValueError
        If the name is not one of :data:`PARAMETERS` or the values are malformed.
    """
    name, equals, spec = text.partition("=")
    name = name.strip()
    if not equals or not name:
        raise _vary_error(text, "use NAME=START:STOP:COUNT or NAME=V1,V2,...")
    if name not in PARAMETERS:
        raise _vary_error(text, f"unknown parameter {name!r}; one of {', '.join(PARAMETERS)}")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise _vary_error(text, "a range is START:STOP:COUNT")
        try:
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            why = "a range is START:STOP:COUNT with numbers and an integer COUNT"
            raise _vary_error(text, why) from None
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise _vary_error(text, "START and STOP must be finite")
        if count < 1:
            raise _vary_error(text, f"COUNT must be >= 1, got {count}")
        if count == 1 and start != stop:
            raise _vary_error(text, "COUNT 1 needs START == STOP")
        return name, tuple(float(v) for v in np.linspace(start, stop, count))
    try:
        values = tuple(float(item) for item in spec.split(","))
    except ValueError:
        raise _vary_error(text, "values must be numbers separated by commas") from None
    if not all(math.isfinite(v) for v in values):
        raise _vary_error(text, "values must be finite")
    if len(set(values)) != len(values):
        raise _vary_error(text, "values must not repeat")
    return name, values


def _axes(vary: Mapping[str, Sequence[float]]) -> list[tuple[str, tuple[float, ...]]]:
    axes: list[tuple[str, tuple[float, ...]]] = []
    for name, values in vary.items():
        if name not in PARAMETERS:
            raise ValueError(f"vary: unknown parameter {name!r}; one of {', '.join(PARAMETERS)}")
        numbers = tuple(float(v) for v in values)
        if not numbers:
            raise ValueError(f"vary: {name} needs at least one value")
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError(f"vary: the values of {name} must be finite")
        axes.append((name, numbers))
    if not axes:
        raise ValueError("vary: give at least one parameter to vary")
    if "Q" in vary and any(f"Q_{i}" in vary for i in range(1, 5)):
        raise ValueError("vary: Q (all four weights) and Q_i cannot both vary")
    return axes


def _point(base: Problem, values: dict[str, float]) -> Problem:
    """``base`` with the varied values in; a value the problem refuses names the parameter."""
    fields: dict[str, Any] = {}
    for name, value in values.items():
        stem, _, entry = name.partition("_")
        if name == "Q" or (stem in ("x0", "xf", "Q") and entry.isdigit()):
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
    values = {"T": problem.T, "alpha": problem.alpha, "beta": problem.beta, "R": problem.R}
    vectors = np.concatenate((problem.x0, problem.xf, problem.Q))
    values.update(zip(_ENTRIES, map(float, vectors)))
    for name in _LIMITS:
        limit = getattr(problem, name)
        values[name] = math.nan if limit is None else float(limit)
    return values


def _by_index(rows: Iterable[Row]) -> dict[int, Row]:
    return {int(row["index"]): row for row in rows}


def _ordered(rows: Iterable[Row]) -> list[Row]:
    """``rows`` in grid order."""
    return sorted(rows, key=lambda row: int(row["index"]))


def _csv_records(rows: Iterable[Row]) -> Iterator[list[str]]:
    # A float's repr is the shortest text that reads back as the same double.
    for row in rows:
        yield [repr(v) if isinstance(v, float) else str(v) for v in map(row.__getitem__, _NAMES)]


#: Columns holding the solution's attribute of the same name.
_SOLUTION_COLUMNS: Final = (
    *("method", "tol", "converged", "cost", "iterations", "segments", "boundary_residual"),
    *("hamiltonian_spread", "solve_time_s", "message"),
)


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else value


def _row(index: int, solution: Solution) -> Row:
    row: Row = {"index": index, **_problem_values(solution.problem)}
    row.update((name, getattr(solution, name)) for name in _SOLUTION_COLUMNS)
    # A method without segments or a boundary residual (collocation) has 0 and NaN there.
    row.update(segments=row["segments"] or 0, boundary_residual=_or_nan(row["boundary_residual"]))
    row.update(status=str(solution.status), start=solution.start or "")
    row.update((f"z0_{i}", float(value)) for i, value in enumerate(solution.z0, start=1))
    return row


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return bool(a == b)


_PARSERS: Final[dict[str, Callable[[str], Any]]] = {
    "float": float,
    "int": int,
    "bool": "True".__eq__,
    "str": str,
}


def _from_text(name: str, text: str) -> Any:
    kind = _KINDS[name]
    if kind == "bool" and text not in ("True", "False"):
        raise ValueError(f"column {name}: {text!r} is not True or False")
    return _PARSERS[kind](text)


def _read_csv(path: Path, repair: bool) -> list[Row]:
    """Rows of a CSV table; a last line cut short by a crash is dropped (and removed from
    the file when ``repair``)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
        if repair:
            with path.open("r+b") as file:
                file.truncate(len(data))
    reader = csv.reader(io.StringIO(data.decode("utf-8"), newline=""))
    header = next(reader, None)
    if header is None:
        return []
    if tuple(header) != _NAMES:
        raise ValueError(f"{path} is not a ballbeam-cpp sweep table (unexpected columns)")
    rows = []
    for fields in reader:
        if len(fields) != len(_NAMES):
            raise ValueError(f"{path}, line {reader.line_num}: expected {len(_NAMES)} fields")
        rows.append({name: _from_text(name, text) for name, text in zip(_NAMES, fields)})
    return rows


def _columns(rows: Sequence[Row]) -> dict[str, npt.NDArray[Any]]:
    dtypes = {"int": np.int64, "float": np.float64, "bool": np.bool_, "str": np.str_}
    return {
        name: np.array([row[name] for row in rows], dtype=dtypes[kind]) for name, kind in COLUMNS
    }


def _rows_of(columns: Mapping[str, npt.NDArray[Any]]) -> list[Row]:
    missing = [name for name in _NAMES if name not in columns]
    if missing:
        raise ValueError(f"not a ballbeam-cpp sweep table (missing {', '.join(missing)})")
    size = len(columns["index"])
    lists = {name: np.asarray(columns[name]).tolist() for name in _NAMES}
    return [{name: lists[name][i] for name in _NAMES} for i in range(size)]


def _write_snapshot(path: Path, rows: Iterable[Row], varied: Sequence[str]) -> None:
    """Write the whole table to ``path`` in grid order, atomically (a temporary file renamed
    over it)."""
    ordered = _ordered(rows)
    temporary = path.with_name(f".{path.name}.tmp")
    if path.suffix.lower() == ".csv":
        with temporary.open("w", newline="", encoding="utf-8") as file:
            writer = csv.writer(file, lineterminator="\n")
            writer.writerow(_NAMES)
            writer.writerows(_csv_records(ordered))
        os.replace(temporary, path)
        return
    columns = _columns(ordered)
    if path.suffix.lower() == ".npz":
        with temporary.open("wb") as file:
            arrays: dict[str, Any] = {"varied": np.array(list(varied), dtype=np.str_), **columns}
            np.savez(file, **arrays)
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table(columns, metadata={"ballbeam_cpp.varied": ",".join(varied)})
        pq.write_table(table, temporary)
    os.replace(temporary, path)


def _read_table(path: Path, repair: bool) -> tuple[list[Row], tuple[str, ...]]:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _read_csv(path, repair), ()
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            columns = {name: data[name] for name in data.files}
        varied = tuple(str(v) for v in columns.pop("varied", np.array([], dtype=np.str_)))
        return _rows_of(columns), varied
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    metadata = table.schema.metadata or {}
    text = metadata.get(b"ballbeam_cpp.varied", b"").decode()
    columns = {name: table.column(name).to_numpy() for name in table.column_names}
    return _rows_of(columns), tuple(name for name in text.split(",") if name)


def _journal(path: Path) -> Path:
    return path.with_name(f"{path.name}.journal.csv")


def _check_suffix(path: Path) -> None:
    if check_file_name("output", path, SUFFIXES, folder=False) == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ValueError(
                'Parquet output needs pyarrow: pip install "ballbeam-cpp[parquet]"'
            ) from None


class _Table:
    """The sweep's output: rows recorded so far, on disk as they come (appended to the CSV
    table, or to the journal of an NPZ or Parquet table, and flushed batch by batch)."""

    def __init__(self, path: Path, varied: Sequence[str], rows: Sequence[Row]) -> None:
        self.path = path
        self.varied = tuple(varied)
        self.rows = _by_index(rows)
        self.snapshot = path.suffix.lower() != ".csv"
        appended = _journal(path) if self.snapshot else path
        fresh = not appended.exists() or appended.stat().st_size == 0
        self.journal = appended.open("a", newline="", encoding="utf-8")
        if fresh:
            csv.writer(self.journal, lineterminator="\n").writerow(_NAMES)
            self.journal.flush()
        self.dirty = False
        self.last_snapshot = time.monotonic()
        self.snapshot_cost = 0.0

    def add(self, rows: Sequence[Row]) -> None:
        # One write call per batch of rows, so a crash can cut at most the last line short
        # (which reading drops).
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows(_csv_records(rows))
        self.journal.write(buffer.getvalue())
        self.journal.flush()
        for row in rows:
            self.rows[int(row["index"])] = row
        self.dirty = True
        if self.snapshot:
            elapsed = time.monotonic() - self.last_snapshot
            if elapsed >= max(_SNAPSHOT_INTERVAL_S, 10.0 * self.snapshot_cost):
                self.write_snapshot()

    def write_snapshot(self) -> None:
        started = time.monotonic()
        _write_snapshot(self.path, self.rows.values(), self.varied)
        self.last_snapshot = time.monotonic()
        self.snapshot_cost = self.last_snapshot - started
        self.dirty = False

    def close(self, complete: bool) -> None:
        self.journal.close()
        if self.snapshot:
            if self.dirty or not self.path.exists():
                self.write_snapshot()
            if complete:
                _journal(self.path).unlink(missing_ok=True)
        elif complete:
            # The rows were appended as chunks finished; a complete table is put in grid
            # order (atomically, so that it is never half rewritten).
            _write_snapshot(self.path, self.rows.values(), ())


# -- results ------------------------------------------------------------------------------


class SweepResult:
    """The table of a sweep: one row per grid point, in grid order.

    Attributes
    ----------
    columns : dict of str to ndarray
        The table by column (see :data:`COLUMNS`); ``index`` is the point's position in the
        grid (C order: the last varied parameter fastest).
    axes : dict of str to ndarray
        The values of each varied parameter, in grid order (empty when unknown, for a CSV
        table read back with :func:`read_sweep`).
    """

    def __init__(
        self, columns: dict[str, npt.NDArray[Any]], axes: Mapping[str, Sequence[float]]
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
        return _column(self.columns, name)

    @property
    def failed(self) -> int:
        """Number of points that did not converge."""
        return int(np.count_nonzero(~self.columns["converged"]))

    def grid(self, name: str) -> npt.NDArray[Any]:
        """Column ``name`` arranged on the grid, shape :attr:`shape` (a complete sweep)."""
        complete = np.array_equal(self.columns["index"], np.arange(len(self)))
        if not self.axes or not complete or len(self) != math.prod(self.shape):
            raise ValueError("grid() needs the table of a complete sweep with known axes")
        return _column(self.columns, name).reshape(self.shape)


def _column(columns: Mapping[str, npt.NDArray[Any]], name: str) -> npt.NDArray[Any]:
    """A column by name; ``"Q"`` (all four weights varied at once) is the ``Q_1`` column."""
    return columns["Q_1" if name == "Q" else name]


def _axes_of(columns: Mapping[str, npt.NDArray[Any]], varied: Sequence[str]) -> dict[str, Any]:
    """The axes of a complete grid table: each varied column's values in order of first
    appearance (the table is sorted by index, C order)."""
    axes = {}
    for name in varied:
        column = np.asarray(_column(columns, name))
        _, first = np.unique(column, return_index=True)
        axes[name] = column[np.sort(first)]
    return axes


def read_sweep(path: str | os.PathLike[str]) -> SweepResult:
    """Read a sweep table written by :func:`run_sweep` (CSV, NPZ or Parquet).

    For NPZ and Parquet, rows still only in the journal of an interrupted sweep are
    included, and the varied parameters are known (stored with the table); for CSV,
    :attr:`SweepResult.axes` is empty.
    """
    target = Path(path)
    _check_suffix(target)
    rows, varied = _recorded(target, repair=False)
    if not target.exists() and not rows:
        raise FileNotFoundError(f"no sweep table at {target}")
    columns = _columns(_ordered(rows))
    return SweepResult(columns, _axes_of(columns, varied))


def _check_resumable(rows: Sequence[Row], planned: Sequence[Row], path: Path) -> None:
    for row in rows:
        index = int(row["index"])
        if not 0 <= index < len(planned):
            raise ValueError(f"{path} has point {index}, beyond this sweep's {len(planned)}")
        for name in _IDENTITY:
            if not _same_value(row[name], planned[index][name]):
                raise ValueError(
                    f"{path} was written by another sweep: point {index} has {name}="
                    f"{row[name]!r}, this sweep {planned[index][name]!r} (same --vary, "
                    "problem and solver flags are needed to resume)"
                )


def _recorded(path: Path, repair: bool) -> tuple[list[Row], tuple[str, ...]]:
    """The rows of the table at ``path`` and, for NPZ and Parquet, of its journal (which has
    the last word on a point), and the varied parameters stored with the table; a CSV's last
    line cut short by a crash is dropped (and removed from the file when ``repair``)."""
    rows, varied = _read_table(path, repair) if path.exists() else ([], ())
    journal = _journal(path)
    if path.suffix.lower() != ".csv" and journal.exists():
        known = _by_index(rows)
        known.update(_by_index(_read_csv(journal, repair)))
        rows = list(known.values())
    return rows, varied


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
        The table, ``.csv``, ``.npz`` or ``.parquet`` (the last needs the ``[parquet]``
        extra); written as the chunks finish (see the module notes). It must not exist
        unless ``resume``.
    method, tol, workers, warm_start, chunk_size, client, **solve_options
        As in :func:`ballbeam_cpp.solve_many`.
    resume : bool, default False
        Continue the table at ``output``: its rows are kept and only the chunks with
        missing points are solved. The table must come from the same grid, problem and
        ``method``/``tol``.
    progress : bool, default True
        Show a progress bar on stderr.

    Returns
    -------
    SweepResult
        The whole table, in grid order. Points that failed are rows with their status and
        message (``converged`` false, NaN numbers), never an exception.

    Raises
    ------
    ValueError
        If a varied value, an option or ``output`` is invalid, or ``output`` exists without
        ``resume`` (or holds another sweep's table).
    KeyboardInterrupt
        When interrupted; the rows finished so far are on disk.
    """
    if not isinstance(base, Problem):
        raise TypeError(f"base must be a Problem, got {type(base).__name__}")
    axes = _axes(vary)
    target = _new_output(output, math.prod(len(values) for _, values in axes), resume)
    threads = worker_count(workers)
    dask_client = checked_client(client)
    names = [name for name, _ in axes]
    problems = [
        _point(base, dict(zip(names, values)))
        for values in itertools.product(*(values for _, values in axes))
    ]
    batch = Batch(problems, method, tol, warm_start, chunk_size, dict(solve_options))
    planned = [
        {"index": i, **_problem_values(p), "method": method, "tol": batch.tol}
        for i, p in enumerate(problems)
    ]
    recorded = list(_by_index(_recorded(target, repair=True)[0]).values()) if resume else []
    _check_resumable(recorded, planned, target)
    table = _Table(target, names, recorded)
    complete = False
    try:
        _solve_into(table, batch, threads, dask_client, progress)
        complete = True
    finally:
        table.close(complete)
    return SweepResult(_columns(_ordered(table.rows.values())), dict(axes))


def _new_output(output: str | os.PathLike[str], size: int, resume: bool) -> Path:
    """The checked path of the table of a sweep of ``size`` points."""
    if size > MAX_POINTS:
        raise ValueError(f"vary: the grid has {size} points, more than {MAX_POINTS}")
    target = Path(output)
    _check_suffix(target)
    if not target.parent.is_dir():
        raise ValueError(f"output folder {str(target.parent)!r} does not exist")
    has_journal = target.suffix.lower() != ".csv" and _journal(target).exists()
    if not resume and (target.exists() or has_journal):
        raise ValueError(
            f"output {str(target)!r} exists: resume it (resume=True, --resume) or remove it"
        )
    return target


def _solve_into(table: _Table, batch: Batch, workers: int, client: Any, progress: bool) -> None:
    """Solve the chunks of ``batch`` with points missing from ``table`` and add their rows."""
    done = set(table.rows)
    todo = [chunk for chunk in batch.chunks if not all(i in done for i in chunk)]
    failed = sum(1 for row in table.rows.values() if not row["converged"])
    with progress_bar(len(batch.problems), len(done), progress, "sweep") as bar:
        if failed:
            bar.set_postfix(failed=failed)
        for chunk, solutions in _stream(batch, todo, workers, client):
            # A chunk re-solved on resume reproduces its recorded rows: keep those.
            rows = [_row(i, s) for i, s in zip(chunk, solutions) if i not in done]
            table.add(rows)
            done.update(chunk)
            new_failures = sum(1 for row in rows if not row["converged"])
            if new_failures:
                failed += new_failures
                bar.set_postfix(failed=failed)
            bar.update(len(rows))


def _stream(
    batch: Batch, chunks: Sequence[list[int]], workers: int, client: Any
) -> Iterator[tuple[list[int], list[Solution]]]:
    """The chunks' results as they finish (a seam the interruption tests cut into)."""
    stream = batch.stream(chunks, workers, client)
    try:
        yield from stream
    finally:
        stream.close()
