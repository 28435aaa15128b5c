"""Sweeps and rating maps on a Dask cluster: a LocalCluster on loopback gives the local results
exactly, also when one of its workers is killed in the middle of a run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from paper import same_columns

from ballbeam_cpp import (
    Problem,
    controllers,
    rate_controllers,
    read_rating_map,
    read_sweep,
    run_sweep,
    solve_many,
)
from ballbeam_cpp import sweep as sweep_module
from ballbeam_cpp.cli import main
from ballbeam_cpp.rating import MAP_COLUMNS
from ballbeam_cpp.sweep import COLUMNS

distributed = pytest.importorskip("dask.distributed")

#: 6 x 4 points over (x0_1, x0_3), chunks of 4: 6 chunks over 2 workers.
VARY = {"x0_1": tuple(np.linspace(1.0, 3.0, 6)), "x0_3": tuple(np.linspace(-0.2, 0.2, 4))}
REPRODUCIBLE = [name for name, _ in COLUMNS if name != "solve_time_s"]
MAP_REPRODUCIBLE = [name for name, _ in MAP_COLUMNS if name not in ("solve_time_s", "run_time_s")]
#: LQR, and a gain that destabilises the loop (test_compare.py): rows completed and diverged.
DESIGNS: dict[str, Any] = {
    "lqr": controllers.lqr,
    "unstable": controllers.linear((1.0, 2.0, 3.0, 4.0)),
}


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",  # a free port: 8787 may be taken
    )
    with distributed.Client(cluster) as dask_client:
        yield dask_client
    cluster.close()


def _problems() -> list[Problem]:
    return [Problem(x0=(r, 0.0, theta, 0.0)) for r in VARY["x0_1"] for theta in VARY["x0_3"]]


def _same_tables(a: Any, b: Any, names: list[str] = REPRODUCIBLE) -> None:
    same_columns(a, b, names)


def test_solve_many_on_dask_equals_local(client: Any) -> None:
    problems = _problems()
    local = solve_many(problems, workers=1, chunk_size=4, progress=False)
    remote = solve_many(problems, client=client, chunk_size=4, progress=False)
    assert len(remote) == len(local)
    for a, b in zip(remote, local):
        assert a.problem == b.problem
        assert np.array_equal(a.z0, b.z0)
        assert a.cost == b.cost
        assert (a.start, a.iterations, a.status) == (b.start, b.iterations, b.status)
        # The solution came back whole: its dense output works on this side.
        assert np.array_equal(a(np.array([0.5, 3.0])), b(np.array([0.5, 3.0])))
    assert {s.start for s in remote} == {"warm", "cold"}


def test_sweep_on_dask_equals_local(client: Any, tmp_path: Path) -> None:
    local = run_sweep(Problem(), VARY, tmp_path / "local.csv", chunk_size=4, progress=False)
    remote = run_sweep(
        Problem(), VARY, tmp_path / "dask.parquet", chunk_size=4, client=client, progress=False
    )
    _same_tables(remote, local)
    _same_tables(read_sweep(tmp_path / "dask.parquet"), local)


def test_cli_dask_option(client: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    output = tmp_path / "cli.npz"
    code = main(
        [
            "sweep",
            "--vary",
            "x0_1=1:3:6",
            "--vary",
            "x0_3=-0.2:0.2:4",
            "--chunk-size",
            "4",
            "--dask",
            client.scheduler.address,
            "--output",
            str(output),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "24/24" in captured.err  # the same progress bar
    local = run_sweep(Problem(), VARY, tmp_path / "local.npz", chunk_size=4, progress=False)
    _same_tables(read_sweep(output), local)


def test_not_a_client_is_refused() -> None:
    with pytest.raises(ValueError, match=r"client must be None or a dask\.distributed\.Client"):
        solve_many([Problem()], client="tcp://127.0.0.1:8786")


def test_dask_is_not_imported_without_it(tmp_path: Path) -> None:
    script = (
        "import sys\n"
        "import ballbeam_cpp\n"
        "from ballbeam_cpp.cli import main\n"
        "ballbeam_cpp.solve_many([ballbeam_cpp.Problem()], progress=False)\n"
        f"code = main(['sweep', '--vary', 'x0_1=1,2', '--no-progress', '--output', "
        f"{str(tmp_path / 's.csv')!r}])\n"
        "assert code == 0, code\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"


# -- rating maps --------------------------------------------------------------------------


def _local_map(**options: Any) -> Any:
    return rate_controllers(None, DESIGNS, VARY, chunk_size=4, workers=1, progress=False, **options)


def test_rating_map_on_dask_equals_local(client: Any, tmp_path: Path) -> None:
    path = tmp_path / "dask.npz"
    remote = rate_controllers(
        None, DESIGNS, VARY, path, chunk_size=4, client=client, progress=False
    )
    local = _local_map()
    _same_tables(remote, local, MAP_REPRODUCIBLE)
    _same_tables(read_rating_map(path), local, MAP_REPRODUCIBLE)
    assert set(remote["run_status"]) == {"completed", "diverged"}


def test_cli_compare_vary_on_dask(
    client: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    output = tmp_path / "map.csv"
    grid = ["--vary", "x0_1=1:3:6", "--vary", "x0_3=-0.2:0.2:4", "--chunk-size", "4"]
    chosen = ["--controller", "lqr", "--controller", "linear", "--gain", "1,2,3,4"]
    code = main(
        ["compare", *grid, *chosen, "--dask", client.scheduler.address, "--output", str(output)]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "24/24" in captured.err
    local = rate_controllers(
        None,
        {"lqr": controllers.lqr, "linear": DESIGNS["unstable"]},
        VARY,
        chunk_size=4,
        workers=1,
        progress=False,
    )
    _same_tables(read_rating_map(output), local, MAP_REPRODUCIBLE)


class _Locked(controllers.Controller):
    """A controller holding a lock: it cannot be pickled."""

    def __init__(self) -> None:
        self.lock = threading.Lock()

    def law(self, problem: Problem) -> Any:
        return controllers.lqr(problem).law(problem)


def test_a_controller_that_does_not_pickle_is_refused(client: Any) -> None:
    with pytest.raises(ValueError, match="controller 'locked' cannot be sent to the Dask workers"):
        rate_controllers(None, {"locked": _Locked()}, VARY, client=client, progress=False)
    # Threads on this machine need no pickling.
    table = rate_controllers(None, {"locked": _Locked()}, {"x0_1": (1.0,)}, progress=False)
    assert table["run_status"][0] == "completed"


# -- a worker killed in the middle of a run ----------------------------------------------


@dataclass
class _Kill:
    """What :func:`_kill_a_busy_worker` did: the worker it killed, when, of how many chunks."""

    address: str | None = None
    pid: int | None = None
    chunks_done: int = 0
    chunks: int = 0


def _kill_a_busy_worker(monkeypatch: pytest.MonkeyPatch, client: Any) -> _Kill:
    """Make the next sweep or map SIGKILL a Dask worker with chunks to run, as soon as one
    has once the first chunk's rows are in the table (the chunks come back one by one through
    ``sweep._stream``; the kill comes between two of them)."""
    kill = _Kill()
    original = sweep_module._stream

    def killing(batch: Any, chunks: Any, *rest: Any) -> Iterator[Any]:
        kill.chunks = len(chunks)
        for count, item in enumerate(original(batch, chunks, *rest)):
            busy = [address for address, keys in client.processing().items() if keys]
            if kill.pid is None and count >= 1 and busy:
                kill.address, kill.chunks_done = busy[0], count
                kill.pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
                os.kill(kill.pid, signal.SIGKILL)
            yield item

    monkeypatch.setattr(sweep_module, "_stream", killing)
    return kill


def _check_killed(kill: _Kill, client: Any) -> None:
    """The kill happened in the middle of the run, and the cluster lost that worker."""
    assert kill.pid is not None, "no worker was busy: nothing was killed"
    assert 1 <= kill.chunks_done < kill.chunks  # chunks were still to come back
    deadline = time.monotonic() + 30.0  # a guard: the scheduler has removed it long before
    while kill.address in client.scheduler_info()["workers"] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert kill.address not in client.scheduler_info()["workers"]
    assert kill.pid not in client.run(os.getpid).values()


@pytest.fixture
def whole_cluster(client: Any) -> Any:
    """The cluster with both its workers (the nanny restarts a killed one)."""
    client.wait_for_workers(2, timeout=60)
    return client


def test_a_sweep_survives_a_killed_worker(
    whole_cluster: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    kill = _kill_a_busy_worker(monkeypatch, whole_cluster)
    path = tmp_path / "killed.parquet"
    killed = run_sweep(Problem(), VARY, path, chunk_size=2, client=whole_cluster, progress=False)
    monkeypatch.undo()
    _check_killed(kill, whole_cluster)
    local = run_sweep(Problem(), VARY, tmp_path / "local.csv", chunk_size=2, progress=False)
    _same_tables(killed, local)
    _same_tables(read_sweep(path), local)


def test_a_rating_map_survives_a_killed_worker(
    whole_cluster: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    kill = _kill_a_busy_worker(monkeypatch, whole_cluster)
    path = tmp_path / "killed.csv"
    killed = rate_controllers(
        None, DESIGNS, VARY, path, chunk_size=2, client=whole_cluster, progress=False
    )
    monkeypatch.undo()
    _check_killed(kill, whole_cluster)
    local = rate_controllers(None, DESIGNS, VARY, chunk_size=2, workers=1, progress=False)
    _same_tables(killed, local, MAP_REPRODUCIBLE)
    _same_tables(read_rating_map(path), local, MAP_REPRODUCIBLE)
