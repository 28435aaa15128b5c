"""The tables of sweeps and rating maps: rows by index, appended to a CSV journal as they come
and written once, in index order, as CSV, NPZ or Parquet when the run is complete, so that an
interrupted run keeps its rows and can resume, and memory does not grow with the table
(docs/design-sweep.md). A :class:`Schema` says which columns a kind of table has.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import itertools
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
import numpy.typing as npt

from . import _display
from .io import check_file_name

#: Output formats by file suffix.
SUFFIXES: Final[tuple[str, ...]] = (".csv", ".npz", ".parquet")

#: Rows parsed, converted or copied at a time when a table is written or read: the memory of
#: writing a table is this many rows, whatever its length (docs/design-sweep.md).
BLOCK_ROWS: Final[int] = 512
#: Blocks in one row group of a Parquet table.
ROW_GROUP_BLOCKS: Final[int] = 4

#: Each column kind's numpy type and the parser of its CSV text.
_TYPES: Final[dict[str, tuple[type, Callable[[str], Any]]]] = {
    "int": (np.int64, int),
    "float": (np.float64, float),
    "bool": (np.bool_, "True".__eq__),
    "str": (np.str_, str),
}

_VARIED_KEY: Final = "ballbeam_cpp.varied"

Row = dict[str, Any]


def _one_line(text: str) -> str:
    """``text`` on one line: a row is one line of its journal (docs/design-sweep.md)."""
    return text.replace("\r", " ").replace("\n", " ")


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
    kinds: dict[str, str] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(name for name, _ in self.columns))
        object.__setattr__(self, "kinds", dict(self.columns))

    def csv_text(self, rows: Iterable[Row], header: bool = False) -> str:
        """The CSV lines of ``rows``, one line each (a float as its shortest exact text, a
        line break in a text as a space), after a header if asked."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        if header:
            writer.writerow(self.names)
        texts = [k for k, (_, kind) in enumerate(self.columns) if kind == "str"]
        for row in rows:
            values = [row[name] for name in self.names]
            for k in texts:
                values[k] = _one_line(values[k])
            writer.writerow(values)
        return buffer.getvalue()

    def _fields(self, path: Path, repair: bool) -> Iterator[list[str]]:
        """The fields of each row of the CSV table at ``path``, but a last line cut short by
        a crash (removed from the file if ``repair``)."""
        with path.open("rb") as file:
            size = file.seek(0, os.SEEK_END)
            if size and (file.seek(size - 1), file.read(1))[1] != b"\n":
                file.seek(max(0, size - 65536))
                tail = file.read()
                cut = size - len(tail) + tail.rfind(b"\n") + 1
                if repair:
                    with path.open("r+b") as writable:
                        writable.truncate(cut)
            file.seek(0)
            lines = (line.decode("utf-8") for line in file if line.endswith(b"\n"))
            reader = csv.reader(lines)
            header = next(reader, None)
            if header is not None and tuple(header) != self.names:
                raise ValueError(
                    f"{path} is not a ballbeam-cpp {self.what} table (unexpected columns)"
                )
            for fields in reader:
                if len(fields) != len(self.names):
                    raise ValueError(
                        f"{path}, line {reader.line_num}: expected {len(self.names)} fields"
                    )
                yield fields

    def _parsed(self, fields: Sequence[str]) -> Row:
        row = {}
        for (name, kind), text in zip(self.columns, fields):
            if kind == "bool" and text not in ("True", "False"):
                raise ValueError(f"column {name}: {text!r} is not True or False")
            row[name] = _TYPES[kind][1](text)
        return row

    def _block_arrays(self, block: Sequence[Sequence[str]]) -> dict[str, npt.NDArray[Any]]:
        """The typed columns of a block of rows' CSV fields."""
        columns: dict[str, npt.NDArray[Any]] = {}
        for k, (name, kind) in enumerate(self.columns):
            texts = [fields[k] for fields in block]
            if kind == "bool" and any(text not in ("True", "False") for text in texts):
                raise ValueError(f"column {name}: a value is not True or False")
            dtype, parse = _TYPES[kind]
            values = texts if kind == "str" else list(map(parse, texts))
            columns[name] = np.array(values, dtype=dtype)
        return columns

    def _blocks(self, path: Path) -> Iterator[dict[str, npt.NDArray[Any]]]:
        """The CSV table at ``path`` as typed columns, :data:`BLOCK_ROWS` rows at a time."""
        block: list[list[str]] = []
        for fields in self._fields(path, repair=False):
            block.append(fields)
            if len(block) == BLOCK_ROWS:
                yield self._block_arrays(block)
                block = []
        yield self._block_arrays(block)

    def _main_columns(self, path: Path) -> tuple[dict[str, npt.NDArray[Any]], tuple[str, ...]]:
        """The columns and the varied parameters of a complete NPZ or Parquet table."""
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as data:
                columns = dict(data)
            varied = tuple(columns.pop("varied", np.array([])).tolist())
        else:
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            text = (table.schema.metadata or {}).get(_VARIED_KEY.encode(), b"").decode()
            varied = tuple(filter(None, text.split(",")))
            columns = {name: _numpy(table.column(name)) for name in table.column_names}
        missing = [name for name in self.names if name not in columns]
        if missing:
            raise ValueError(f"not a ballbeam-cpp {self.what} table (missing {', '.join(missing)})")
        typed = {name: columns[name].astype(_TYPES[kind][0]) for name, kind in self.columns}
        return typed, varied

    def _varied(self, path: Path) -> tuple[str, ...]:
        """The varied parameters a complete NPZ or Parquet table records (none for CSV)."""
        if not path.exists() or path.suffix.lower() == ".csv":
            return ()
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as data:
                return tuple(data["varied"].tolist()) if "varied" in data else ()
        import pyarrow.parquet as pq

        metadata = pq.read_schema(path).metadata or {}
        return tuple(filter(None, metadata.get(_VARIED_KEY.encode(), b"").decode().split(",")))

    def read(
        self, path: str | os.PathLike[str]
    ) -> tuple[dict[str, npt.NDArray[Any]], tuple[str, ...]]:
        """The table at ``path`` (its journal, which has every row, if there is one) by
        column, in index order, and the varied parameters; FileNotFoundError if there is
        none."""
        target = checked_path(path)
        source = journal(target)
        if not source.exists():
            if not target.exists():
                raise FileNotFoundError(f"no {self.what} table at {target}")
            return self._main_columns(target)
        blocks = list(self._blocks(source))
        columns = {name: np.concatenate([block[name] for block in blocks]) for name in self.names}
        # One row per index, the last recorded, in index order.
        backwards = columns["index"][::-1]
        _, first = np.unique(backwards, return_index=True)
        keep = backwards.size - 1 - first
        return {name: values[keep] for name, values in columns.items()}, self._varied(target)

    def recorded_rows(self, path: Path) -> Iterator[Row]:
        """The rows recorded at ``path``, one at a time: those of its journal (repaired) if it
        has one, else those of a complete table."""
        source = journal(path)
        if source.exists():
            yield from map(self._parsed, self._fields(source, repair=True))
        elif path.exists():
            columns = self._main_columns(path)[0]
            for start in range(0, columns["index"].size, BLOCK_ROWS):
                lists = [columns[name][start : start + BLOCK_ROWS].tolist() for name in self.names]
                yield from (dict(zip(self.names, values)) for values in zip(*lists))

    def frame(self, columns: Mapping[str, npt.NDArray[Any]], what: str) -> Any:
        """The table as a pandas DataFrame indexed by ``index``, copies of ``columns``."""
        pandas = _display.require("pandas", "pandas", what)
        index = pandas.Index(columns["index"], name="index", copy=True)
        data = {name: columns[name] for name in self.names if name != "index"}
        return pandas.DataFrame(data, index=index, copy=True)


def _numpy(column: Any) -> npt.NDArray[Any]:
    """A pyarrow column as a numpy array (text as ``str``)."""
    import pyarrow as pa

    if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
        return np.array(column.to_pylist(), dtype=np.str_)
    return np.asarray(column.to_numpy())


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
    """A table of ``count`` rows (by index) being made: rows are appended to the
    :func:`journal` batch by batch as they come and written out in index order once complete.
    In memory it holds which rows are done and the columns ``keep`` names (all of them when
    ``keep`` is None; ``converged`` always), by index: a few bytes a row, not the rows."""

    def __init__(
        self,
        schema: Schema,
        path: Path | None,
        varied: Sequence[str],
        count: int,
        keep: Sequence[str] | None = None,
    ) -> None:
        self.schema = schema
        self.path = path
        self.varied = tuple(varied)
        self.done = np.zeros(count, dtype=np.bool_)
        names = schema.names if keep is None else ("converged", *keep)
        self.kept: dict[str, npt.NDArray[Any]] = {
            name: np.zeros(count, dtype=object if kind == "str" else _TYPES[kind][0])
            for name, kind in schema.columns
            if name in names and name != "index"
        }
        self.texts: dict[str, str] = {}  # one object per distinct text of the kept columns
        self.journal: IO[str] | None = None
        self.migrate = False  # whether the journal is to be made from a complete table

    def resume(self, planned: Callable[[int, Row], Row]) -> None:
        """Take the rows recorded at the table's path (repaired), checked to have indices
        below ``count`` and the ``identity`` values of ``planned(index, row)``, those the run
        resuming them would write for ``row``."""
        assert self.path is not None
        schema, count = self.schema, self.done.size
        self.migrate = not journal(self.path).exists() and self.path.exists()
        migrated = []
        for row in schema.recorded_rows(self.path):
            index = row["index"]
            if not 0 <= index < count:
                raise ValueError(
                    f"{self.path} has {schema.unit} {index}, beyond this {schema.what}'s {count}"
                )
            wanted = planned(index, row)
            for name in schema.identity:
                recorded, planned_value = row[name], wanted[name]
                # NaN (an unset limit) is the one value not equal to itself.
                nan = recorded != recorded and planned_value != planned_value
                if recorded != planned_value and not nan:
                    raise ValueError(
                        f"{self.path} was written by another {schema.what}: {schema.unit} "
                        f"{index} has {name}={recorded!r}, this {schema.what} "
                        f"{planned_value!r} (same {schema.flags} are needed to resume)"
                    )
            self._record(row)
            if self.migrate:  # a complete table's rows go to a new journal, in blocks
                migrated.append(row)
                if len(migrated) == BLOCK_ROWS:
                    self.add(migrated, record=False)
                    migrated = []
        if self.migrate:
            self.add(migrated, record=False)

    def _record(self, row: Row) -> None:
        index = row["index"]
        self.done[index] = True
        for name, column in self.kept.items():
            value = row[name]
            column[index] = self.texts.setdefault(value, value) if column.dtype == object else value

    def _open(self) -> IO[str]:
        if self.journal is None:
            assert self.path is not None
            self.journal = journal(self.path).open("a", newline="", encoding="utf-8")
            if self.journal.tell() == 0:  # a new journal (flushed with its first rows)
                self.journal.write(self.schema.csv_text((), header=True))
        return self.journal

    def add(self, rows: Sequence[Row], record: bool = True) -> None:
        """Append ``rows`` to the journal in one write, flushed, and note them done."""
        if self.path is not None:
            file = self._open()
            file.write(self.schema.csv_text(rows))
            file.flush()
        if record:
            for row in rows:
                self._record(row)

    def arrays(self) -> dict[str, npt.NDArray[Any]]:
        """The kept columns of the rows done, in index order, with ``index``."""
        done = np.flatnonzero(self.done)
        columns: dict[str, npt.NDArray[Any]] = {"index": done.astype(np.int64)}
        for name, kind in self.schema.columns:
            if name in self.kept:
                columns[name] = self.kept[name][done].astype(_TYPES[kind][0])
        return columns

    def failures(self, per_point: int) -> int:
        """How many of the points done did not converge (each counted by its first row)."""
        first = self.done[::per_point]
        return int(np.count_nonzero(first & ~self.kept["converged"][::per_point]))

    def __enter__(self) -> Table:
        return self

    def __exit__(self, *error: object) -> None:
        """Close the journal; once complete, write the table in index order and remove an
        NPZ or Parquet table's journal."""
        if self.path is None:
            return
        self._open().close()  # a table resumed complete still has its journal
        if error[0] is None:
            self.write()
            if journal(self.path) != self.path:
                journal(self.path).unlink()

    def write(self) -> None:
        """Write the journal's rows in index order to the table, atomically (a temporary file
        renamed over it), :data:`BLOCK_ROWS` rows at a time."""
        assert self.path is not None
        source = journal(self.path)
        offsets = np.full(self.done.size, -1, dtype=np.int64)  # of each index's last line
        with source.open("rb") as file:
            position = len(file.readline())
            for line in file:
                if line.endswith(b"\n"):
                    offsets[int(line[: line.index(b",")])] = position
                position += len(line)
        starts = offsets[offsets >= 0]  # in index order
        temporary = self.path.with_name(f".{self.path.name}.tmp")
        suffix = self.path.suffix.lower()
        with source.open("rb") as file:
            blocks = (
                _lines(file, starts[k : k + BLOCK_ROWS]) for k in range(0, starts.size, BLOCK_ROWS)
            )
            if suffix == ".csv":
                with temporary.open("wb") as out:
                    out.write(self.schema.csv_text((), header=True).encode())
                    for lines in blocks:
                        out.write(b"".join(lines))
            else:
                parsed = (self.schema._block_arrays(_split(lines)) for lines in blocks)
                writer = _write_npz if suffix == ".npz" else _write_parquet
                writer(temporary, self.schema, self.varied, int(starts.size), parsed)
        os.replace(temporary, self.path)


def _lines(file: IO[bytes], starts: npt.NDArray[np.int64]) -> list[bytes]:
    lines = []
    for start in starts.tolist():
        file.seek(start)
        lines.append(file.readline())
    return lines


def _split(lines: Sequence[bytes]) -> list[list[str]]:
    return list(csv.reader(line.decode("utf-8") for line in lines))


def _write_parquet(
    path: Path,
    schema: Schema,
    varied: Sequence[str],
    count: int,
    blocks: Iterable[dict[str, npt.NDArray[Any]]],
) -> None:
    """A Parquet table of ``blocks`` of columns, :data:`ROW_GROUP_BLOCKS` to a row group."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    types = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}
    arrow = pa.schema([(name, types[kind]) for name, kind in schema.columns])
    arrow = arrow.with_metadata({_VARIED_KEY: ",".join(varied)})
    with pq.ParquetWriter(path, arrow) as writer:
        group: list[Any] = []
        for block in itertools.chain(blocks, (None,)):
            if block is not None and block["index"].size:
                group.append(pa.record_batch(block, schema=arrow))
            if group and (block is None or len(group) == ROW_GROUP_BLOCKS):
                writer.write_table(pa.Table.from_batches(group, schema=arrow))
                group = []


def _write_npz(
    path: Path,
    schema: Schema,
    varied: Sequence[str],
    count: int,
    blocks: Iterable[dict[str, npt.NDArray[Any]]],
) -> None:
    """An NPZ table (as ``numpy.savez`` writes it) of ``blocks`` of ``count`` rows in all:
    each column is spooled to a file of its own, then copied into the archive."""
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as folder:
        spools = {name: open(Path(folder, name), "w+b") for name in schema.names}
        widths = dict.fromkeys(schema.names, 1)  # of the text columns, in characters
        try:
            for block in blocks:
                for name, kind in schema.columns:
                    values = block[name]
                    if kind == "str":
                        widths[name] = max(widths[name], values.dtype.itemsize // 4)
                        text = "".join(f"{value}\n" for value in values.tolist())
                        spools[name].write(text.encode("utf-8"))
                    else:
                        spools[name].write(values.tobytes())
            with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
                with archive.open("varied.npy", "w", force_zip64=True) as out:
                    np.lib.format.write_array(out, np.array(varied, dtype=np.str_))
                for name, kind in schema.columns:
                    dtype = np.dtype(f"<U{widths[name]}" if kind == "str" else _TYPES[kind][0])
                    descr = np.lib.format.dtype_to_descr(dtype)
                    header = {"descr": descr, "fortran_order": False, "shape": (count,)}
                    spool = spools[name]
                    spool.seek(0)
                    with archive.open(f"{name}.npy", "w", force_zip64=True) as out:
                        np.lib.format.write_array_header_1_0(out, header)
                        if kind != "str":
                            shutil.copyfileobj(spool, out)
                            continue
                        texts: list[str] = []
                        for line in spool:
                            texts.append(line[:-1].decode("utf-8"))
                            if len(texts) == BLOCK_ROWS:
                                out.write(np.array(texts, dtype=dtype).tobytes())
                                texts = []
                        out.write(np.array(texts, dtype=dtype).tobytes())
        finally:
            for spool in spools.values():
                spool.close()
