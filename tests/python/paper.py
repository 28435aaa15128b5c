"""Reference values shared by the Python tests: the paper's answer and the tolerances
with which the tests compare against it (each justified where it is defined)."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: z(0) = [x(0), lambda(0)] returned by COLNEW in the paper (Section 4).
PAPER_Z0 = np.array(
    [2.0, 0.0, 0.0, 0.0, 8.525772371443, 6.960732795714, -22.53455679375, -4.002366083995]
)
#: Optimal cost J* of the paper's problem (project reference value, 12 significant digits).
PAPER_COST = 8.36495000092

# The paper prints z(0) to 13 significant digits (rounding <= 5e-12 for |lambda3| = 22.5)
# and says its trajectories need z(0) "accurate to about nine digits" (Section 4); the
# shooting solve at tol = 1e-10 is measured to agree to ~1e-11. 1e-9 absolute asks for
# those nine-plus digits with a margin for both solvers' own errors.
Z0_ATOL = 1e-9
# J* is given to 12 significant digits (rounding <= 5e-12, relative 6e-13); the solve's
# cost differs from it by ~1e-11 across segment counts (measured). Relative 1e-9 leaves
# ample margin while checking nine digits.
COST_RTOL = 1e-9
# The solve's tolerance is 1e-10 on the boundary and matching defects; the residual and
# the Hamiltonian's variation on the grid come out at a few 1e-11 (measured). 1e-8 is
# the bound asked of any converged reference solve.
DIAGNOSTIC_BOUND = 1e-8

#: Keys the JSON document of a solve must have: the documented ones and the solve's settings.
SUMMARY_KEYS = {
    "method",
    "converged",
    "status",
    "message",
    "problem",
    "z0",
    "costate0",
    "cost",
    "boundary_residual",
    "hamiltonian_spread",
    "iterations",
    "segments",
    "solve_time_s",
    "stats",
    "tol",
}


def default_sigint() -> None:
    """``preexec_fn`` for a subprocess that must react to SIGINT: restore the default
    disposition, which the test run may have inherited as ignored (see conftest.py), so
    that the child's Python installs its KeyboardInterrupt handler."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt_after(monkeypatch: Any, chunks: int) -> None:
    """Make the next sweep or rating map raise KeyboardInterrupt (as Ctrl-C would) once
    ``chunks`` chunks are in its table (through the seam ``sweep._stream``)."""
    from ballbeam_cpp import sweep

    original = sweep._stream

    def interrupted(*args: Any) -> Iterator[Any]:
        for count, item in enumerate(original(*args)):
            if count == chunks:
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(sweep, "_stream", interrupted)


def same_columns(a: Any, b: Any, names: Sequence[str]) -> None:
    """Two tables (a sweep's, a rating map's) have the same rows and, bit for bit, the same
    ``names`` columns (NaN equal to NaN)."""
    assert len(a) == len(b)
    for name in names:
        if a[name].dtype.kind == "f":
            assert np.array_equal(a[name], b[name], equal_nan=True), name
        else:
            assert np.array_equal(a[name], b[name]), name


def wait_for_rows(
    path: Path, rows: int, process: subprocess.Popen[bytes], timeout_s: float
) -> None:
    """Wait until the table (or journal) at ``path``, written by ``process``, has more than
    ``rows`` lines; fail after ``timeout_s`` or if the process ends first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and process.poll() is None:
        if path.exists() and path.read_bytes().count(b"\n") > rows:
            return
        time.sleep(0.01)
    raise AssertionError(f"{path} did not reach {rows} rows (exit {process.poll()})")
