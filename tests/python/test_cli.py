"""Tests of the command line, ``ballbeam-cpp solve``: output, exit codes and errors.

Exit codes: 0 converged, 1 not converged (the result still printed), 2 invalid input or usage
(a message on stderr naming the field and its allowed range, never a traceback).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from paper import COST_RTOL, PAPER_COST, PAPER_Z0, SUMMARY_KEYS, Z0_ATOL

import ballbeam_cpp
from ballbeam_cpp import _core, cli
from ballbeam_cpp.cli import main

# The child processes get the package from wherever this interpreter imports it.
_PACKAGE_ROOT = str(Path(ballbeam_cpp.__file__).parent.parent)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def run_process(*argv: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [_PACKAGE_ROOT, env.get("PYTHONPATH")]))
    return subprocess.run(
        list(argv), capture_output=True, text=True, env=env, timeout=120, check=False
    )


def summary_field(text: str, label: str) -> str:
    match = re.search(rf"^{re.escape(label)}\s+(.+)$", text, flags=re.MULTILINE)
    assert match is not None, f"no {label!r} line"
    return match.group(1)


# -- exit 0: the paper's problem ----------------------------------------------------------


def test_summary_of_the_papers_problem(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "solve")
    assert code == 0
    assert err == ""
    assert summary_field(out, "status") == "converged"
    printed = summary_field(out, "z(0)").strip("[]").split(", ")
    np.testing.assert_allclose([float(v) for v in printed], PAPER_Z0, rtol=0, atol=Z0_ATOL)
    cost = summary_field(out, "J")
    assert float(cost) == pytest.approx(PAPER_COST, rel=COST_RTOL, abs=0)
    # 13 significant digits, as in the paper: the numbers of the same (deterministic) solve,
    # in full precision from --json, printed with %.13g.
    _, document, _ = run(capsys, "solve", "--json")
    exact = json.loads(document)
    assert printed == [f"{v:.13g}" for v in exact["z0"]]
    assert cost == f"{exact['cost']:.13g}"
    assert float(summary_field(out, "boundary residual")) < 1e-8
    assert float(summary_field(out, "Hamiltonian spread")) < 1e-8
    assert int(summary_field(out, "iterations")) >= 1
    assert int(summary_field(out, "segments")) >= 1
    assert summary_field(out, "solve time").endswith(" s")


def test_summary_shows_the_papers_digits(capsys: pytest.CaptureFixture[str]) -> None:
    # At tol = 1e-12 the solve reproduces the paper's lambda1(0) = 8.525772371443 to all 13
    # printed digits: measured 8.52577237144310 +- 1.5e-13 over segment counts, 3e-13
    # inside the rounding interval [8.5257723714425, 8.5257723714435).
    code, out, _ = run(capsys, "solve", "--tol", "1e-12")
    assert code == 0
    assert "8.525772371443" in summary_field(out, "z(0)")


def test_json_document(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "solve", "--json")
    assert code == 0
    assert err == ""
    document = json.loads(out)  # stdout is the JSON document and nothing else
    assert SUMMARY_KEYS <= set(document)
    assert document["converged"] is True
    assert document["status"] == "converged"
    assert document["method"] == "shooting"
    assert document["tol"] == 1e-10
    assert document["problem"] == ballbeam_cpp.Problem().as_dict()
    np.testing.assert_allclose(document["z0"], PAPER_Z0, rtol=0, atol=Z0_ATOL)
    assert document["costate0"] == document["z0"][4:]
    assert document["cost"] == pytest.approx(PAPER_COST, rel=COST_RTOL, abs=0)


def test_problem_and_solver_flags_reach_the_solve(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys,
        "solve",
        "--alpha",
        "0.7",
        "--beta",
        "9.8",
        "--T",
        "4",
        "--xf",
        "0.5,0,0,0",
        "--Q",
        "1,2,3,4",
        "--R",
        "0.5",
        "--tol",
        "1e-9",
        "--max-iter",
        "50",
        "--segments",
        "6",
        "--json",
    )
    assert code == 0
    document = json.loads(out)
    assert document["problem"] == {
        "alpha": 0.7,
        "beta": 9.8,
        "T": 4.0,
        "x0": [2.0, 0.0, 0.0, 0.0],
        "xf": [0.5, 0.0, 0.0, 0.0],
        "Q": [1.0, 2.0, 3.0, 4.0],
        "R": 0.5,
    }
    assert document["tol"] == 1e-9
    assert document["segments"] == 6


def test_q_accepts_a_single_number(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solve", "--Q", "2", "--json")
    assert code == 0
    assert json.loads(out)["problem"]["Q"] == [2.0, 2.0, 2.0, 2.0]


@pytest.mark.parametrize(
    "argv",
    [
        ["--x0", "-1.5,0.4,0.1,-0.2"],
        ["--x0=-1.5,0.4,0.1,-0.2"],
        ["--x0", "-1.5, 0.4, 0.1, -0.2"],
    ],
)
def test_negative_vectors(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code, out, err = run(capsys, "solve", *argv, "--json")
    assert (code, err) == (0, "")
    assert json.loads(out)["problem"]["x0"] == [-1.5, 0.4, 0.1, -0.2]


def test_negative_values_everywhere(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solve", "--xf", "-0.1,0,0,0", "--x0", "-.5,0,0,0", "--json")
    assert code == 0
    problem = json.loads(out)["problem"]
    assert (problem["x0"], problem["xf"]) == ([-0.5, 0.0, 0.0, 0.0], [-0.1, 0.0, 0.0, 0.0])


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--version")
    assert code == 0
    assert out.strip() == f"ballbeam-cpp {ballbeam_cpp.__version__}"


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solve", "--help")
    assert code == 0
    for flag in ("--alpha", "--x0", "--Q", "--tol", "--max-iter", "--json", "--output"):
        assert flag in out


# -- exit 1: not converged ----------------------------------------------------------------


def test_non_convergence_exits_1_and_prints_the_result(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # One Newton iteration per mesh and no continuation: the paper's case needs about 14.
    # (With continuation, 17 short steps of 1 iteration each reach it.)
    code, out, _ = run(capsys, "solve", "--max-iter", "1", "--no-continuation", "--segments", "4")
    assert code == 1
    status = summary_field(out, "status")
    assert status != "converged"
    assert status in {member.value for member in ballbeam_cpp.Status}


def test_non_convergence_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys, "solve", "--max-iter", "1", "--no-continuation", "--segments", "4", "--json"
    )
    assert code == 1
    document = json.loads(out)
    assert SUMMARY_KEYS <= set(document)
    assert document["converged"] is False
    assert document["status"] == "max_iterations"


# -- exit 2: invalid input ----------------------------------------------------------------

MAX_ITER_RULE = "max_iter must be None (the method's default) or an integer in [1, 100000], got"
MAX_TIME_RULE = "max_time must be None (no limit) or a finite number of seconds > 0, got"

BAD_INPUT = [
    # (arguments after "solve", text that must appear on stderr: the field and its range)
    (["--T", "abc"], "T must be a finite number in (0, 10000], got 'abc'"),
    (["--T", "-1"], "T must be a finite number in (0, 10000], got -1.0"),
    (["--T", "0"], "T must be a finite number in (0, 10000]"),
    (["--T", "1e5"], "T must be a finite number in (0, 10000], got 100000.0"),
    (["--T", "nan"], "T must be a finite number in (0, 10000], got nan"),
    (["--alpha", "nan"], "alpha must be a finite number > 0, got nan"),
    (["--alpha", "-1e3"], "alpha must be a finite number > 0, got -1000.0"),
    (["--beta", "inf"], "beta must be a finite number > 0, got inf"),
    (["--R", "0"], "R must be a finite number > 0, got 0.0"),
    (["--R", ""], "R must be a finite number > 0"),
    (["--x0", "1,2,3"], "x0 must have 4 finite entries, got 3 entries"),
    (["--x0", "1,2,3,4,5"], "x0 must have 4 finite entries, got 5 entries"),
    (["--x0", "1,a,3,4"], "x0 must have 4 finite entries"),
    (["--x0", "1,,3,4"], "x0 must have 4 finite entries"),
    (["--x0", "1,nan,0,0"], "x0 must have 4 finite entries, got nan at index 1"),
    (["--xf", "0,0,0,-inf"], "xf must have 4 finite entries, got -inf at index 3"),
    (["--Q", "1,0,1,1"], "Q must be a finite number > 0 or have 4 finite entries > 0"),
    (["--Q", "-2"], "Q must be a finite number > 0 or have 4 finite entries > 0"),
    (["--Q", "x"], "Q must be a finite number > 0 or have 4 finite entries > 0"),
    (["--tol", "1"], "tol must be a finite number in (0, 0.01], got 1.0"),
    (["--tol", "0"], "tol must be a finite number in (0, 0.01], got 0.0"),
    (["--tol", "tight"], "tol must be a finite number in (0, 0.01], got 'tight'"),
    (["--method", "foo"], "method must be one of 'shooting', 'collocation', 'hybrid', got 'foo'"),
    (["--max-iter", "0"], MAX_ITER_RULE),
    (["--max-iter", "ten"], MAX_ITER_RULE),
    (["--max-iter", "2.5"], MAX_ITER_RULE),
    (["--max-iter", "100001"], MAX_ITER_RULE),
    (["--max-time", "0"], MAX_TIME_RULE),
    (["--max-time", "-1"], MAX_TIME_RULE),
    (["--max-time", "inf"], MAX_TIME_RULE),
    (["--max-time", "soon"], MAX_TIME_RULE),
    (["--segments", "-3"], "segments must be None (automatic) or an integer in [1, "),
    (["--output-points", "1"], "output_points must be None (automatic) or an integer in [2, "),
    (["--output", "result.txt"], "output must be a file name ending in .json, .csv, .npz"),
    (["--output", "no/such/folder/result.json"], "output folder 'no/such/folder' does not exist"),
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["--T"], "argument --T: expected one argument"),
    (["--x0", "--json"], "argument --x0: expected one argument"),
    (["--tole", "1e-9"], "unrecognized arguments: --tole"),  # no abbreviations
    (["extra"], "unrecognized arguments: extra"),
]


@pytest.mark.parametrize(("argv", "message"), BAD_INPUT)
def test_bad_input_exits_2(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    argv: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)  # relative --output paths resolve in a scratch folder
    code, out, err = run(capsys, "solve", *argv)
    assert code == 2
    assert out == ""
    assert message in err
    assert "Traceback" not in err
    assert err.startswith(("usage: ballbeam-cpp", "ballbeam-cpp solve: error: "))
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("argv", [[], ["frobnicate"], ["--T", "6"]])
def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.startswith("usage: ballbeam-cpp")
    assert "Traceback" not in err


def test_json_mode_errors_go_to_stderr_only(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "solve", "--json", "--R", "-1")
    assert (code, out) == (2, "")
    assert "R must be a finite number > 0, got -1.0" in err


def test_unwritable_output_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "taken.json"
    target.mkdir()  # a folder where the file should go
    code, out, err = run(capsys, "solve", "--output", str(target))
    assert (code, out) == (2, "")
    assert "output could not be written" in err
    assert "Traceback" not in err


def test_internal_solver_error_exits_1(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def failing_solve(*_args: object, **_kwargs: object) -> None:
        raise _core.BallBeamError("CVodeInit failed: CV_MEM_FAIL")

    monkeypatch.setattr(cli, "solve", failing_solve)
    code, out, err = run(capsys, "solve")
    assert (code, out) == (1, "")
    assert "solver error: CVodeInit failed: CV_MEM_FAIL" in err
    assert "Traceback" not in err


# -- --output -----------------------------------------------------------------------------


def test_output_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "paper.json"
    code, out, _ = run(capsys, "solve", "--output", str(target), "--json")
    assert code == 0
    summary = json.loads(out)
    document = json.loads(target.read_text(encoding="utf-8"))
    assert SUMMARY_KEYS | {"t", "x", "costate", "u"} <= set(document)
    n = len(document["t"])
    assert n >= 2
    assert np.shape(document["x"]) == np.shape(document["costate"]) == (4, n)
    assert len(document["u"]) == n
    # The file holds the printed summary plus the trajectory (same run: identical numbers).
    assert {key: document[key] for key in summary} == summary


def test_output_csv(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "paper.csv"
    code, out, _ = run(capsys, "solve", "--output", str(target))
    assert code == 0
    assert summary_field(out, "output") == str(target)
    lines = target.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "t,x1,x2,x3,x4,lambda1,lambda2,lambda3,lambda4,u"
    table = np.loadtxt(target, delimiter=",", skiprows=1)
    assert table.shape == (len(lines) - 1, 10)
    assert table[0, 0] == 0.0
    assert table[-1, 0] == 6.0
    np.testing.assert_allclose(table[0, 1:9], PAPER_Z0, rtol=0, atol=Z0_ATOL)
    # u = -lambda4 / (2 R) with R = 1, written at full precision: equal up to one rounding.
    np.testing.assert_allclose(table[:, 9], -table[:, 8] / 2.0, rtol=1e-15)


def test_output_npz(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "paper.npz"
    code, _, _ = run(capsys, "solve", "--output", str(target), "--json")
    assert code == 0
    with np.load(target) as archive:
        n = archive["t"].size
        assert archive["x"].shape == archive["costate"].shape == (4, n)
        assert archive["u"].shape == (n,)
        np.testing.assert_allclose(archive["z0"], PAPER_Z0, rtol=0, atol=Z0_ATOL)
        assert float(archive["cost"]) == pytest.approx(PAPER_COST, rel=COST_RTOL, abs=0)
        assert bool(archive["converged"]) is True
        assert str(archive["status"]) == "converged"
        assert str(archive["method"]) == "shooting"


def test_output_written_when_not_converged(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    target = tmp_path / "failed.json"
    code, _, _ = run(
        capsys,
        "solve",
        "--max-iter",
        "1",
        "--no-continuation",
        "--segments",
        "4",
        "--output",
        str(target),
    )
    assert code == 1
    assert json.loads(target.read_text(encoding="utf-8"))["converged"] is False


# -- as a program -------------------------------------------------------------------------


def test_module_entry_point() -> None:
    done = run_process(sys.executable, "-m", "ballbeam_cpp", "solve", "--json")
    assert done.returncode == 0
    assert done.stderr == ""
    document = json.loads(done.stdout)
    np.testing.assert_allclose(document["z0"], PAPER_Z0, rtol=0, atol=Z0_ATOL)


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["solve", "--x0", "-1.5,0.4,0.1,-0.2", "--T", "-1"], 2, "T must be a finite number"),
        (["solve", "--max-iter", "1", "--no-continuation", "--segments", "4"], 1, ""),
        (["solve", "--what"], 2, "unrecognized arguments"),
    ],
)
def test_module_exit_codes(argv: list[str], code: int, message: str) -> None:
    done = run_process(sys.executable, "-m", "ballbeam_cpp", *argv)
    assert done.returncode == code
    assert message in done.stderr
    assert "Traceback" not in done.stderr


def test_installed_console_script() -> None:
    # The script pip installs beside the interpreter (or on PATH); absent in a source tree
    # that was not installed.
    script = shutil.which("ballbeam-cpp", path=str(Path(sys.executable).parent))
    script = script or shutil.which("ballbeam-cpp")
    if script is None:
        pytest.skip("the ballbeam-cpp console script is not installed")
    done = run_process(script, "solve", "--json")
    assert done.returncode == 0
    assert json.loads(done.stdout)["converged"] is True
