"""A sweep's memory does not grow with its grid (issue 14, item 1).

The peak resident set of ``ballbeam-cpp sweep`` is measured (``os.wait4``'s ``ru_maxrss`` of
the child) for two grid sizes, and its growth per point is bounded; so is that of writing a
table of each format from its journal, for two table lengths. Counted bounds, not timings.
Measured on a 2-core machine (docs/design-sweep.md):

- sweep, 861 then 7 381 points: 318 bytes a point for CSV, 326 for NPZ (before issue 14:
  about 65 kB), 740 for the client of a Dask run (CSV; its scheduler and workers in processes
  of their own, as on a cluster; 240 bytes a point from 7 381 to 20 301 points);
- writing a table, 4 096 then 32 768 rows: 17 (CSV), 11 (NPZ) and 42 (Parquet) bytes a row.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

#: Largest growth of the peak resident set per grid point allowed for a sweep: the issue's
#: "about 1 kB a point". What is held per point (which points are done, the summary columns,
#: the solve order, each row's offset in the journal) is about 200 bytes; the rest of the
#: 318 measured is the heap's growth over a longer run.
SWEEP_BYTES_PER_POINT = 1024

#: Largest growth per row of the peak resident set of writing a table from its journal. The
#: writer holds blocks of rows and each row's offset in the journal (8 bytes); measured 11 to
#: 42 bytes a row. 200 is nearly five times the most, and holding the rows (over 400 bytes
#: each as columns, kilobytes as Python objects) would show as more.
WRITE_BYTES_PER_ROW = 200

_SMALL, _LARGE = (41, 21), (121, 61)

pytestmark = [
    pytest.mark.skipif(sys.platform != "linux", reason="ru_maxrss in kB is Linux's"),
    pytest.mark.skipif(
        "libasan" in os.environ.get("LD_PRELOAD", ""),
        reason="AddressSanitizer keeps freed memory in quarantine",
    ),
]


def _peak_bytes(command: list[str]) -> int:
    """The peak resident set of ``command``, run to completion (which must succeed)."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    assert process.stderr is not None
    stderr = process.stderr.read().decode()
    process.stderr.close()
    process.returncode = os.waitstatus_to_exitcode(status)
    assert process.returncode == 0, stderr
    return int(usage.ru_maxrss) * 1024


def _sweep_peak(tmp_path: Path, grid: tuple[int, int], suffix: str) -> int:
    output = tmp_path / f"sweep_{grid[0]}x{grid[1]}{suffix}"
    vary = ["--vary", f"x0_1=-3:3:{grid[0]}", "--vary", f"x0_3=-0.3:0.3:{grid[1]}"]
    sweep = [sys.executable, "-m", "ballbeam_cpp", "sweep", *vary, "--no-progress"]
    return _peak_bytes([*sweep, "--workers", "2", "--output", str(output)])


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_a_sweeps_peak_memory_grows_by_under_1_kb_a_point(tmp_path: Path, suffix: str) -> None:
    small, large = (_sweep_peak(tmp_path, grid, suffix) for grid in (_SMALL, _LARGE))
    points = _LARGE[0] * _LARGE[1] - _SMALL[0] * _SMALL[1]
    per_point = (large - small) / points
    assert per_point < SWEEP_BYTES_PER_POINT, f"{per_point:.0f} bytes a point"


_DASK_CLIENT = textwrap.dedent(
    """
    import resource, sys
    import numpy as np
    import ballbeam_cpp as bb
    from dask.distributed import Client
    from distributed.deploy.subprocess import SubprocessCluster

    n1, n2, output = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    vary = {"x0_1": np.linspace(-3, 3, n1), "x0_3": np.linspace(-0.3, 0.3, n2)}
    cluster = SubprocessCluster(
        host="127.0.0.1", n_workers=2, threads_per_worker=1, dashboard_address=":0"
    )
    with cluster, Client(cluster) as client:
        client.wait_for_workers(2)
        bb.run_sweep(bb.Problem(), vary, output, client=client, progress=False, in_memory=False)
        print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # this process's, in kB
    """
)


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="needs [dask]")
def test_the_dask_clients_peak_memory_grows_by_under_1_kb_a_point(tmp_path: Path) -> None:
    peaks = []
    for grid in (_SMALL, _LARGE):
        output = tmp_path / f"sweep_{grid[0]}x{grid[1]}.csv"
        command = [sys.executable, "-c", _DASK_CLIENT, *map(str, (*grid, output))]
        done = subprocess.run(command, check=True, capture_output=True, text=True, timeout=600)
        peaks.append(int(done.stdout.split()[-1]) * 1024)
    per_point = (peaks[1] - peaks[0]) / (_LARGE[0] * _LARGE[1] - _SMALL[0] * _SMALL[1])
    assert per_point < SWEEP_BYTES_PER_POINT, f"{per_point:.0f} bytes a point"


_WRITER = textwrap.dedent(
    """
    import resource, sys
    from pathlib import Path
    from ballbeam_cpp import _table, sweep

    rows, output = int(sys.argv[1]), Path(sys.argv[2])
    source = Path(sys.argv[3]).read_text(encoding="utf-8").splitlines(keepends=True)
    body = source[1:]
    with _table.journal(output).open("w", encoding="utf-8") as journal:
        journal.write(source[0])
        for index in range(rows):  # the source's rows again, under new indices
            line = body[index % len(body)]
            journal.write(f"{index}{line[line.index(','):]}")
    if output.suffix == ".parquet":
        import pyarrow.parquet  # its import is not the writer's memory
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    _table.Table(sweep._SWEEP, output, ("x0_1",), rows, keep=()).write()
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)
    """
)


@pytest.fixture(scope="module")
def rows_source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small sweep's CSV table, whose rows the writer test repeats."""
    path = tmp_path_factory.mktemp("source") / "source.csv"
    vary = ["--vary", "x0_1=1:3:17", "--vary", "T=5,6"]
    command = [sys.executable, "-m", "ballbeam_cpp", "sweep", *vary, "--output", str(path)]
    subprocess.run([*command, "--no-progress"], check=True, capture_output=True)
    return path


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".parquet"])
def test_writing_a_table_holds_blocks_not_rows(
    tmp_path: Path, rows_source: Path, suffix: str
) -> None:
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    growth = []
    for rows in (4096, 32768):
        output = tmp_path / f"table_{rows}{suffix}"
        command = [sys.executable, "-c", _WRITER, str(rows), str(output), str(rows_source)]
        done = subprocess.run(command, check=True, capture_output=True, text=True)
        growth.append(int(done.stdout) * 1024)
        assert output.stat().st_size > 0
    per_row = (growth[1] - growth[0]) / (32768 - 4096)
    assert per_row < WRITE_BYTES_PER_ROW, f"{per_row:.0f} bytes a row"
