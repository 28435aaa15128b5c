"""Sweeps: the grid, the table formats, interruption and resume, failures, the CLI."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from paper import default_sigint, interrupt_after, same_columns, wait_for_rows

import ballbeam_cpp
from ballbeam_cpp import Problem, read_sweep, run_sweep, solve_many
from ballbeam_cpp.cli import main
from ballbeam_cpp.sweep import COLUMNS, SUMMARY_COLUMNS, parse_vary

#: A 7 x 5 grid over (x0_1, x0_3) around the paper's x0: 35 points, 9 chunks of 4.
VARY = {"x0_1": tuple(np.linspace(1.0, 3.0, 7)), "x0_3": tuple(np.linspace(-0.2, 0.2, 5))}
CHUNK = 4
#: Parquet tables need the optional pyarrow (the [parquet] extra, installed by tools/setup.sh).
NEEDS_PYARROW = pytest.mark.skipif(
    importlib.util.find_spec("pyarrow") is None, reason='needs pip install ".[parquet]"'
)
PARQUET = pytest.param(".parquet", marks=NEEDS_PYARROW)

#: Every column but the wall-clock time is reproducible bit for bit.
REPRODUCIBLE = [name for name, _ in COLUMNS if name != "solve_time_s"]


def _sweep(path: Path, **options: Any) -> ballbeam_cpp.SweepResult:
    options.setdefault("chunk_size", CHUNK)
    options.setdefault("workers", 2)
    options.setdefault("progress", False)
    return run_sweep(Problem(), VARY, path, **options)


def _equal_tables(a: ballbeam_cpp.SweepResult, b: ballbeam_cpp.SweepResult) -> None:
    same_columns(a, b, REPRODUCIBLE)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> ballbeam_cpp.SweepResult:
    return _sweep(tmp_path_factory.mktemp("reference") / "sweep.csv")


# -- the grid -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "name", "values"),
    [
        ("x0_1=-4:4:5", "x0_1", (-4.0, -2.0, 0.0, 2.0, 4.0)),
        ("T=2,4.5,6", "T", (2.0, 4.5, 6.0)),
        ("R=0.5", "R", (0.5,)),
        ("Q=1:1:1", "Q", (1.0,)),
        ("umax= 1,2", "umax", (1.0, 2.0)),
    ],
)
def test_parse_vary(text: str, name: str, values: tuple[float, ...]) -> None:
    assert parse_vary(text) == (name, values)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x0_1", "use NAME=START:STOP:COUNT or NAME=V1,V2"),
        ("x5=1:2:3", "unknown parameter 'x5'; one of T, alpha"),
        ("T=1:2", "a range is START:STOP:COUNT"),
        ("T=1:2:x", "integer COUNT"),
        ("T=1:2:0", "COUNT must be >= 1, got 0"),
        ("T=1:2:1", "COUNT 1 needs START == STOP"),
        ("T=1:inf:3", "START and STOP must be finite"),
        ("T=1,a", "values must be numbers separated by commas"),
        ("T=1,nan", "values must be finite"),
        ("T=1,1", "values must not repeat"),
        ("T=", "values must be numbers"),
    ],
)
def test_parse_vary_refuses(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_vary(text)


def test_grid_order_and_columns(reference: ballbeam_cpp.SweepResult) -> None:
    assert reference.varied == ("x0_1", "x0_3")
    assert reference.shape == (7, 5)
    assert np.array_equal(reference["index"], np.arange(35))
    # C order: the last varied parameter fastest.
    assert np.array_equal(reference.grid("x0_1")[:, 0], VARY["x0_1"])
    assert np.array_equal(reference.grid("x0_3")[0], VARY["x0_3"])
    assert np.all(reference["x0_2"] == 0.0) and np.all(reference["T"] == 6.0)
    assert np.all(np.isnan(reference["umax"]))
    assert reference.failed == 0
    assert set(reference["start"]) == {"warm", "cold"}
    assert np.array_equal(reference["z0_1"], reference["x0_1"])


def test_rows_are_the_solutions_of_solve_many(reference: ballbeam_cpp.SweepResult) -> None:
    problems = [Problem(x0=(r, 0.0, theta, 0.0)) for r in VARY["x0_1"] for theta in VARY["x0_3"]]
    solutions = solve_many(problems, chunk_size=CHUNK, workers=1, progress=False)
    assert np.array_equal(reference["cost"], [s.cost for s in solutions])
    assert np.array_equal(
        np.stack([reference[f"z0_{i}"] for i in range(1, 9)], axis=1), [s.z0 for s in solutions]
    )
    assert list(reference["start"]) == [s.start for s in solutions]
    assert list(reference["iterations"]) == [s.iterations for s in solutions]


@pytest.mark.parametrize("suffix", [".csv", ".npz", PARQUET])
def test_formats_hold_the_same_table(
    tmp_path: Path, suffix: str, reference: ballbeam_cpp.SweepResult
) -> None:
    path = tmp_path / f"sweep{suffix}"
    result = _sweep(path, workers=1)
    _equal_tables(result, reference)
    back = read_sweep(path)
    _equal_tables(back, reference)
    assert np.array_equal(back["solve_time_s"], result["solve_time_s"])
    if suffix != ".csv":
        assert back.varied == ("x0_1", "x0_3") and back.shape == (7, 5)
    assert not (tmp_path / f"sweep{suffix}.journal.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary files


# -- interruption and resume --------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".csv", ".npz", PARQUET])
def test_interrupt_then_resume_gives_the_uninterrupted_table(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    suffix: str,
    reference: ballbeam_cpp.SweepResult,
) -> None:
    path = tmp_path / f"sweep{suffix}"
    interrupt_after(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):
        _sweep(path)
    partial = read_sweep(path)  # a valid table with the three finished chunks
    assert len(partial) == 3 * CHUNK
    assert partial.failed == 0
    by_index = {int(i): k for k, i in enumerate(reference["index"])}
    for name in ("cost", "z0_5", "start"):
        expected = [reference[name][by_index[int(i)]] for i in partial["index"]]
        assert list(partial[name]) == expected
    monkeypatch.undo()
    with pytest.raises(ValueError, match="exists: resume it"):
        _sweep(path)
    resumed = _sweep(path, resume=True)
    _equal_tables(resumed, reference)
    _equal_tables(read_sweep(path), reference)
    # The first three chunks were not solved again: their times are those recorded first.
    kept = np.isin(resumed["index"], partial["index"])
    assert np.array_equal(np.sort(resumed["solve_time_s"][kept]), np.sort(partial["solve_time_s"]))


@pytest.mark.parametrize("suffix", [".csv", ".npz", PARQUET])
def test_a_sweep_not_in_memory_writes_the_same_table(
    tmp_path: Path, suffix: str, reference: ballbeam_cpp.SweepResult
) -> None:
    path = tmp_path / f"sweep{suffix}"
    summary = _sweep(path, in_memory=False)
    assert set(summary.columns) == {"index", *SUMMARY_COLUMNS}
    for name in summary.columns:
        assert np.array_equal(summary[name], reference[name]), name
    assert summary.shape == (7, 5) and summary.failed == 0
    assert "J* of the converged" in str(summary)
    _equal_tables(read_sweep(path), reference)
    with pytest.raises(ValueError, match="in_memory must be True or False"):
        _sweep(tmp_path / "other.csv", in_memory="no")


def test_a_resumed_complete_table_is_rewritten_the_same(tmp_path: Path) -> None:
    # A complete NPZ table has no journal: resuming copies its rows into one, solves nothing
    # and writes the same table again.
    path = tmp_path / "sweep.npz"
    first = _sweep(path)
    before = path.read_bytes()
    again = _sweep(path, resume=True, in_memory=False)
    assert len(again) == len(first)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_a_line_break_in_a_text_stays_on_one_line(tmp_path: Path) -> None:
    from ballbeam_cpp._table import Table
    from ballbeam_cpp.sweep import _SWEEP

    path = tmp_path / "sweep.csv"
    row = dict(read_sweep(_write_reference(tmp_path)).to_pandas().reset_index().iloc[0])
    row["message"] = "first line\nsecond line\r"
    with Table(_SWEEP, path, (), 1) as table:
        table.add([row])
    assert read_sweep(path)["message"].tolist() == ["first line second line "]


def _write_reference(tmp_path: Path) -> Path:
    path = tmp_path / "one.csv"
    run_sweep(Problem(), {"x0_1": [2.0]}, path, progress=False)
    return path


def test_resume_of_a_complete_table_solves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "sweep.npz"
    first = _sweep(path)
    again = _sweep(path, resume=True)
    assert np.array_equal(first["solve_time_s"], again["solve_time_s"])


def test_resume_refuses_another_sweeps_table(tmp_path: Path) -> None:
    path = tmp_path / "sweep.csv"
    _sweep(path)
    with pytest.raises(ValueError, match=r"written by another sweep: point 0 has tol=1e-10"):
        _sweep(path, resume=True, tol=1e-9)
    with pytest.raises(ValueError, match=r"written by another sweep: point 0 has T=6\.0"):
        run_sweep(Problem(T=5.0), VARY, path, resume=True, progress=False)


def test_csv_line_cut_short_by_a_crash_is_dropped(tmp_path: Path) -> None:
    path = tmp_path / "sweep.csv"
    full = _sweep(path)
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    path.write_text("".join(lines[:11]) + lines[11][:40], encoding="utf-8")
    assert len(read_sweep(path)) == 10
    _equal_tables(_sweep(path, resume=True), full)


_CLI_GRID = ["--vary", "x0_1=1:3:13", "--vary", "x0_3=-0.2:0.2:9", "--chunk-size", "4"]


@pytest.mark.parametrize(("sig", "suffix"), [(signal.SIGINT, ".csv"), (signal.SIGKILL, ".parquet")])
def test_cli_ctrl_c_or_a_crash_keeps_the_rows_done(
    tmp_path: Path, sig: signal.Signals, suffix: str
) -> None:
    # 117 points (about 2 s of solving); the signal comes once 8 rows are on disk.
    path = tmp_path / f"sweep{suffix}"
    watched = path if suffix == ".csv" else tmp_path / f"sweep{suffix}.journal.csv"
    command = [sys.executable, "-m", "ballbeam_cpp", "sweep", *_CLI_GRID]
    process = subprocess.Popen(
        [*command, "--workers", "1", "--output", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=default_sigint,
    )
    wait_for_rows(watched, 8, process, 120.0)
    process.send_signal(sig)
    _, stderr = process.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert process.returncode == 130
        assert b"interrupted; the points done are saved" in stderr
        assert b"Traceback" not in stderr
    else:
        assert process.returncode == -signal.SIGKILL
    partial = read_sweep(path)
    assert 8 <= len(partial) < 117
    resumed = subprocess.run(
        [*command, "--resume", "--no-progress", "--output", str(path)],
        capture_output=True,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr
    uninterrupted = tmp_path / f"whole{suffix}"
    whole = subprocess.run(
        [*command, "--no-progress", "--output", str(uninterrupted)],
        capture_output=True,
        check=False,
    )
    assert whole.returncode == 0, whole.stderr
    _equal_tables(read_sweep(path), read_sweep(uninterrupted))


# -- failures -----------------------------------------------------------------------------


def test_failed_points_are_rows_not_errors(tmp_path: Path) -> None:
    # r_max = 1.5 is below the ball's start at r = 2: infeasible (Ipopt says so quickly).
    path = tmp_path / "limits.csv"
    result = run_sweep(
        Problem(),
        {"r_max": (1.5, 3.0)},
        path,
        method="collocation",
        tol=1e-8,
        progress=False,
    )
    assert list(result["status"]) == ["infeasible", "converged"]
    assert list(result["converged"]) == [False, True]
    assert np.isfinite(result["cost"][1])
    assert result["message"][0]
    assert result.failed == 1


# -- CLI ----------------------------------------------------------------------------------


def test_cli_sweep_with_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    output, plot = tmp_path / "sweep.npz", tmp_path / "sweep.png"
    code = main(
        [
            "sweep",
            "--vary",
            "x0_1=1:3:5",
            "--vary",
            "x0_3=-0.1,0,0.1",
            "--output",
            str(output),
            "--plot",
            str(plot),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "points      15 (5 x 3)" in captured.out
    assert "failed      0" in captured.out
    assert "15/15" in captured.err  # the progress bar
    assert plot.read_bytes().startswith(b"\x89PNG")
    assert len(read_sweep(output)) == 15


def test_cli_line_plot_over_one_parameter(tmp_path: Path) -> None:
    plot = tmp_path / "line.png"
    code = main(
        [
            "sweep",
            "--vary",
            "T=4,6,8",
            "--vary",
            "x0_1=2",
            "--output",
            str(tmp_path / "t.csv"),
            "--plot",
            str(plot),
            "--no-progress",
        ]
    )
    assert code == 0
    assert plot.read_bytes().startswith(b"\x89PNG")


def test_cli_failed_points_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    output = tmp_path / "limits.csv"
    code = main(
        [
            *("sweep", "--vary", "r_max=1.5,3", "--method", "collocation", "--tol", "1e-8"),
            *("--output", str(output), "--no-progress"),
        ]
    )
    assert code == 1
    assert "failed      1" in capsys.readouterr().out
    assert len(read_sweep(output)) == 2


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--vary", "x9=1:2:3"], "unknown parameter 'x9'"),
        (["--vary", "T=1:2"], "a range is START:STOP:COUNT"),
        (["--vary", "T=1,2", "--vary", "T=3,4"], "--vary T given twice"),
        (["--vary", "T=-1,2"], "the point T=-1.0 is not a valid problem: T must be"),
        (["--vary", "Q=1,2", "--vary", "Q_1=1,2"], "Q (all four weights) and Q_i"),
        (["--vary", "umax=1,2"], "does not saturate the control (umax is set)"),
        (["--vary", "T=1,2", "--workers", "0"], "workers must be None or an integer >= 1"),
        (["--vary", "T=1,2", "--chunk-size", "x"], "chunk_size must be an integer >= 1"),
        (["--vary", "T=1,2", "--tol", "1"], "tol must be a finite number in"),
        (["--vary", "T=1,2", "--mesh-tol", "1e-6"], "mesh_tol applies to method 'collocation'"),
        (
            ["--vary", "T=1,2", "--vary", "R=1,2", "--vary", "beta=9,10", "--plot", "p.png"],
            "--plot draws J* over one or two varied parameters",
        ),
    ],
)
def test_cli_usage_errors_exit_2(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    arguments: list[str],
    message: str,
) -> None:
    os.chdir(tmp_path)
    code = main(["sweep", *arguments, "--output", str(tmp_path / "s.csv"), "--no-progress"])
    captured = capsys.readouterr()
    assert code == 2
    assert message in captured.err
    assert "Traceback" not in captured.err
    assert not (tmp_path / "s.csv").exists()


def test_cli_output_checks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    grid = ["sweep", "--vary", "x0_1=1,2", "--no-progress", "--output"]
    assert main([*grid, str(tmp_path / "s.txt")]) == 2
    assert "output must be a file name ending in .csv, .npz, .parquet" in capsys.readouterr().err
    assert main([*grid, str(tmp_path / "missing" / "s.csv")]) == 2
    assert "output folder" in capsys.readouterr().err
    assert main([*grid, str(tmp_path / "s.csv")]) == 0
    assert main([*grid, str(tmp_path / "s.csv")]) == 2
    assert "exists: resume it" in capsys.readouterr().err
    assert main(["sweep", "--output", str(tmp_path / "s.csv")]) == 2  # --vary is required


def test_exported() -> None:
    assert ballbeam_cpp.run_sweep is run_sweep
    assert ballbeam_cpp.read_sweep is read_sweep


@pytest.mark.parametrize("suffix", [".npz", PARQUET])
def test_a_table_varying_all_weights_reads_back_with_its_axis(tmp_path: Path, suffix: str) -> None:
    # "Q" varies the four weights at once; the table stores Q_1..Q_4. Reading it back failed
    # with KeyError: 'Q' (the axis was looked up as a column).
    path = tmp_path / f"weights{suffix}"
    written = run_sweep(Problem(), {"Q": [1.0, 2.0]}, path, workers=1, progress=False)
    back = read_sweep(path)
    assert back.varied == ("Q",) and list(back.axes["Q"]) == [1.0, 2.0]
    assert np.array_equal(back.grid("cost"), written.grid("cost"))
    assert np.array_equal(back["Q"], back["Q_4"])


def test_resume_keeps_the_points_the_fallback_solved(tmp_path: Path) -> None:
    # Cold shooting from the LQ guess on a mesh of 1024 segments, held to 8 Newton iterations
    # and without continuation, fails on this far, long, heavily weighted problem (a user's
    # mesh takes no collocation seed), and the hybrid solves it (6 iterations from its
    # collocation): the row's method is hybrid, in a shooting sweep.
    hard = Problem(T=20.0, x0=(-3.0, 0.5, 0.3, -0.5), Q=(10.0, 1.0, 10.0, 1.0), R=0.01)
    path, vary = tmp_path / "fallback.csv", {"R": (0.01,)}
    options = {"max_iter": 8, "segments": 1024, "continuation": False}
    first = run_sweep(hard, vary, path, progress=False, **options)
    assert (first["start"][0], first["method"][0], first["status"][0]) == (
        "fallback",
        "hybrid",
        "converged",
    )
    _equal_tables(run_sweep(hard, vary, path, resume=True, progress=False, **options), first)
    with pytest.raises(ValueError, match="point 0 has method='hybrid', this sweep 'collocation'"):
        run_sweep(hard, vary, path, "collocation", max_iter=8, resume=True, progress=False)
