"""The tables of sweeps and rating maps: rows by index, appended to a CSV journal as they come
and snapshot to CSV, NPZ or Parquet, so that an interrupted run keeps its rows and can resume
(docs/design-sweep.md). A :class:`Schema` says which columns a kind of table has.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from . import _display
from .io import check_file_name

#: Output formats by file suffix.
SUFFIXES: Final[tuple[str, ...]] = (".csv", ".npz", ".parquet")

#: Fewest seconds between two snapshots of an NPZ or Parquet table (docs/design-sweep.md).
SNAPSHOT_INTERVAL_S: Final[float] = 2.0

#: Each column kind's numpy type and the parser of its CSV text.
_TYPES: Final[dict[str, tuple[type, Callable[[str], Any]]]] = {
    "int": (np.int64, int),
    "float": (np.float64, float),
    "bool": (np.bool_, "True".__eq__),
    "str": (np.str_, str),
}

_VARIED_KEY: Final = "ballbeam_cpp.varied"

Row = dict[str, Any]


@dataclass(frozen=True)
class Schema:
    """The columns of one kind of table (``what``: "sweep", "rating map") and their types,
    in order, ``index`` first; ``identity`` are those a resumed table must agree on, set by
    the ``flags`` named in messages; a row is one ``unit`` (a point, a point's controller)."""

    what: str
    columns: tuple[tuple[str, str], ...]
    identity: tuple[str, ...]
    unit: str = "point"
    flags: str = "--vary, problem and solver flags"
    names: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(name for name, _ in self.columns))

    def csv_text(self, rows: Iterable[Row], header: bool = False) -> str:
        """The CSV lines of ``rows`` (a float as its shortest exact text), after a header if
        asked."""
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, self.names, lineterminator="\n")
        if header:
            writer.writeheader()
        writer.writerows(rows)
        return buffer.getvalue()

    def read_csv(self, path: Path, repair: bool) -> list[Row]:
        """Rows of a CSV table but a last line cut short by a crash (removed if ``repair``)."""
        data = path.read_bytes()
        if data and not data.endswith(b"\n"):
            data = data[: data.rfind(b"\n") + 1]
            if repair:
                with path.open("r+b") as file:
                    file.truncate(len(data))
        reader = csv.reader(io.StringIO(data.decode("utf-8"), newline=""))
        header = next(reader, None)
        if header is not None and tuple(header) != self.names:
            raise ValueError(f"{path} is not a ballbeam-cpp {self.what} table (unexpected columns)")
        rows = []
        for fields in reader:
            if len(fields) != len(self.names):
                raise ValueError(
                    f"{path}, line {reader.line_num}: expected {len(self.names)} fields"
                )
            row = {}
            for (name, kind), text in zip(self.columns, fields):
                if kind == "bool" and text not in ("True", "False"):
                    raise ValueError(f"column {name}: {text!r} is not True or False")
                row[name] = _TYPES[kind][1](text)
            rows.append(row)
        return rows

    def arrays(self, rows: Mapping[int, Row]) -> dict[str, npt.NDArray[Any]]:
        """The table of ``rows`` (by index) by column, in index order."""
        ordered = [rows[index] for index in sorted(rows)]
        return {
            name: np.array([row[name] for row in ordered], dtype=_TYPES[kind][0])
            for name, kind in self.columns
        }

    def rows_of(self, columns: Mapping[str, Any]) -> list[Row]:
        missing = [name for name in self.names if name not in columns]
        if missing:
            raise ValueError(f"not a ballbeam-cpp {self.what} table (missing {', '.join(missing)})")
        lists = (np.asarray(columns[name]).tolist() for name in self.names)
        return [dict(zip(self.names, values)) for values in zip(*lists)]

    def recorded(self, path: Path, repair: bool) -> tuple[dict[int, Row], tuple[str, ...]]:
        """The rows by index at ``path`` and its journal (which has the last word), and the
        varied parameters."""
        rows: list[Row] = []
        varied: Iterable[str] = ()
        suffix = path.suffix.lower()
        if path.exists() and suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                columns = dict(data)
            rows, varied = self.rows_of(columns), columns.get("varied", np.array([])).tolist()
        elif path.exists() and suffix == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            text = (table.schema.metadata or {}).get(_VARIED_KEY.encode(), b"").decode()
            rows, varied = self.rows_of(table.to_pydict()), filter(None, text.split(","))
        if journal(path).exists():
            rows += self.read_csv(journal(path), repair)
        return {int(row["index"]): row for row in rows}, tuple(varied)

    def read(
        self, path: str | os.PathLike[str]
    ) -> tuple[dict[str, npt.NDArray[Any]], tuple[str, ...]]:
        """The table at ``path`` (with its journal) by column, in index order, and the varied
        parameters; FileNotFoundError if there is none."""
        target = checked_path(path)
        rows, varied = self.recorded(target, repair=False)
        if not target.exists() and not rows:
            raise FileNotFoundError(f"no {self.what} table at {target}")
        return self.arrays(rows), varied

    def resumed(self, path: Path, count: int, planned: Callable[[int, Row], Row]) -> dict[int, Row]:
        """The rows recorded at ``path`` (repaired), checked to have indices below ``count``
        and the ``identity`` values of ``planned(index, row)``, those the run resuming them
        would write for ``row``."""
        rows = self.recorded(path, repair=True)[0]
        for index, row in rows.items():
            if not 0 <= index < count:
                raise ValueError(
                    f"{path} has {self.unit} {index}, beyond this {self.what}'s {count}"
                )
            wanted = planned(index, row)
            for name in self.identity:
                recorded, planned_value = row[name], wanted[name]
                # NaN (an unset limit) is the one value not equal to itself.
                nan = recorded != recorded and planned_value != planned_value
                if recorded != planned_value and not nan:
                    raise ValueError(
                        f"{path} was written by another {self.what}: {self.unit} {index} has "
                        f"{name}={recorded!r}, this {self.what} {planned_value!r} (same "
                        f"{self.flags} are needed to resume)"
                    )
        return rows

    def frame(self, columns: Mapping[str, npt.NDArray[Any]], what: str) -> Any:
        """The table as a pandas DataFrame indexed by ``index``, copies of ``columns``."""
        pandas = _display.require("pandas", "pandas", what)
        index = pandas.Index(columns["index"], name="index", copy=True)
        data = {name: columns[name] for name in self.names if name != "index"}
        return pandas.DataFrame(data, index=index, copy=True)


def journal(path: Path) -> Path:
    """Where rows are appended: a CSV table itself, an NPZ or Parquet table's journal."""
    return path if path.suffix.lower() == ".csv" else path.with_name(f"{path.name}.journal.csv")


def checked_path(output: str | os.PathLike[str], resume: bool | None = None) -> Path:
    """``output`` as a path, checked for reading a table or (``resume`` given) writing one."""
    path = Path(output)
    suffix = check_file_name("output", path, SUFFIXES, folder=resume is not None)
    if suffix == ".parquet" and importlib.util.find_spec("pyarrow") is None:
        raise ValueError('Parquet output needs pyarrow: pip install "ballbeam-cpp[parquet]"')
    if resume is False and (path.exists() or journal(path).exists()):
        raise ValueError(
            f"output {str(path)!r} exists: resume it (resume=True, --resume) or remove it"
        )
    return path


class Table:
    """A table's rows so far, appended to :func:`journal` batch by batch as they come (held in
    memory only when ``path`` is None)."""

    def __init__(
        self, schema: Schema, path: Path | None, varied: Sequence[str], rows: dict[int, Row]
    ) -> None:
        self.schema = schema
        self.path = path
        self.varied = tuple(varied)
        self.rows = rows
        self.journal: Any = None
        self.snapshot = path is not None and journal(path) != path
        if path is not None:
            self.journal = journal(path).open("a", newline="", encoding="utf-8")
            if self.journal.tell() == 0:  # a new journal (flushed with its first rows)
                self.journal.write(schema.csv_text((), header=True))
        self.next_snapshot = time.monotonic() + SNAPSHOT_INTERVAL_S

    def add(self, rows: Sequence[Row]) -> None:
        if self.journal is not None:
            self.journal.write(self.schema.csv_text(rows))
            self.journal.flush()
        self.rows.update((row["index"], row) for row in rows)
        if self.snapshot and time.monotonic() >= self.next_snapshot:
            self.write_snapshot()

    def write_snapshot(self) -> None:
        """Write the whole table in index order, atomically (a temporary file renamed over
        it)."""
        assert self.path is not None
        started = time.monotonic()
        temporary = self.path.with_name(f".{self.path.name}.tmp")
        suffix = self.path.suffix.lower()
        if suffix == ".csv":
            rows = map(self.rows.__getitem__, sorted(self.rows))
            temporary.write_bytes(self.schema.csv_text(rows, header=True).encode())
        elif suffix == ".npz":
            with temporary.open("wb") as file:
                arrays: dict[str, Any] = self.schema.arrays(self.rows)
                np.savez(file, varied=np.array(self.varied, dtype=np.str_), **arrays)
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            metadata = {_VARIED_KEY: ",".join(self.varied)}
            pq.write_table(pa.table(self.schema.arrays(self.rows), metadata=metadata), temporary)
        os.replace(temporary, self.path)
        finished = time.monotonic()
        self.next_snapshot = finished + max(SNAPSHOT_INTERVAL_S, 10.0 * (finished - started))

    def __enter__(self) -> Table:
        return self

    def __exit__(self, *error: object) -> None:
        """Close the journal, write the table (a CSV one once complete, in index order)."""
        if self.path is None:
            return
        complete = error[0] is None
        self.journal.close()
        if complete or self.snapshot:
            self.write_snapshot()
        if complete and self.snapshot:
            journal(self.path).unlink(missing_ok=True)
