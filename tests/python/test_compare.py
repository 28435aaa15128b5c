"""Tests of closed-loop simulation and the comparison of controllers with the optimum
(``_core.simulate``, ``ballbeam_cpp.controllers``, ``ballbeam_cpp.compare`` and
``ballbeam-cpp compare``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from paper import COST_RTOL, PAPER_COST

import ballbeam_cpp
from ballbeam_cpp import _core, compare, controllers
from ballbeam_cpp.cli import main
from ballbeam_cpp.compare import CSV_COLUMNS

# J_c of any controller is at least J* up to the accuracy of both numbers: J* to ~1e-11
# (shooting at tol 1e-10), J_c to the simulation's rtol 1e-10. 1e-9 covers both.
RATIO_SLACK = 1e-9

# The optimal control replayed open loop (cubic Hermite, 200 points/s: interpolation error
# ~h^4 |u''''| / 384 ~ 1e-12) reproduces J* to ~3e-10 (measured); the issue asks for 1e-6.
OPEN_LOOP_RTOL = 1e-6

# A gain that makes the closed loop unstable (wrong sign on r; measured: it leaves the
# box |x - xf| <= 1e3 at t = 2.06).
DESTABILISING = (1.0, 2.0, 3.0, 4.0)


class Boom(Exception):
    """A user's error, to be propagated unchanged."""


def _raises_after_one_second(t: float, x: np.ndarray) -> float:
    if t > 1.0:
        raise Boom("controller failed at t > 1")
    return 0.0


@pytest.fixture(scope="module")
def paper_report() -> ballbeam_cpp.ComparisonReport:
    problem = ballbeam_cpp.Problem()
    optimum = ballbeam_cpp.solve(problem)
    return compare(
        problem,
        {
            "lqr": controllers.lqr(problem),
            "tvlqr": controllers.tvlqr(problem),
            "optimal-open-loop": controllers.optimal_open_loop(optimum),
            "unstable": controllers.linear(DESTABILISING),
        },
        optimum=optimum,
    )


def test_optimum_is_the_solve_result(paper_report: ballbeam_cpp.ComparisonReport) -> None:
    assert paper_report.optimal_cost == ballbeam_cpp.solve(ballbeam_cpp.Problem()).cost
    assert paper_report.optimal_cost == pytest.approx(PAPER_COST, rel=COST_RTOL, abs=0)
    # The default optimum (no optimum given) is the same deterministic solve.
    report = compare(None, [controllers.lqr(ballbeam_cpp.Problem())])
    assert report.optimal_cost == paper_report.optimal_cost


def test_optimal_open_loop_ratio_is_one(paper_report: ballbeam_cpp.ComparisonReport) -> None:
    run = paper_report["optimal-open-loop"]
    assert run.status == "completed"
    assert abs(run.ratio - 1.0) <= OPEN_LOOP_RTOL


@pytest.mark.parametrize("name", ["lqr", "tvlqr"])
def test_lqr_ratios_are_at_least_one(
    paper_report: ballbeam_cpp.ComparisonReport, name: str
) -> None:
    run = paper_report[name]
    assert run.status == "completed"
    assert math.isfinite(run.ratio)
    assert run.ratio >= 1.0 - RATIO_SLACK
    assert run.t[0] == 0.0
    assert run.t[-1] == 6.0
    assert run.x.shape == (4, run.t.size)


def test_destabilising_gain_diverges(paper_report: ballbeam_cpp.ComparisonReport) -> None:
    run = paper_report["unstable"]
    assert run.diverged
    assert run.status == "diverged"
    assert run.diverged_at is not None
    assert 0.0 < run.diverged_at < 6.0
    assert run.ratio == math.inf
    # It left the box |x - xf| <= 1e3 (the default divergence bound) at that time.
    assert run.t[-1] == pytest.approx(run.diverged_at, rel=1e-12)
    assert np.max(np.abs(run.x[:, -1])) == pytest.approx(1e3, rel=1e-6)


def test_optimal_feedback_ratio() -> None:
    # Re-solving from states on the optimal trajectory gives back the same optimum
    # (Bellman), so receding horizon costs J* to the simulation's accuracy (measured 2e-10).
    report = compare(None, [controllers.optimal_feedback(period=2.0)])
    assert abs(report.runs[0].ratio - 1.0) <= OPEN_LOOP_RTOL


def test_python_exception_propagates_from_simulate_and_compare() -> None:
    problem = ballbeam_cpp.Problem()
    with pytest.raises(Boom, match="controller failed") as info:
        _core.simulate(problem.to_core(), _raises_after_one_second, _core.SimulationOptions())
    # The traceback reaches into the user's function.
    assert info.traceback[-1].name == "_raises_after_one_second"
    with pytest.raises(Boom, match="controller failed"):
        compare(problem, [_raises_after_one_second])


def test_python_callable_matches_builtin_feedback() -> None:
    # The same law, in Python and in C++: equal costs to the integration tolerance.
    problem = ballbeam_cpp.Problem()
    lqr = controllers.lqr(problem)

    def python_lqr(t: float, x: np.ndarray) -> float:
        return -float(lqr.K @ (x - problem.xf))

    report = compare(problem, {"python": python_lqr, "core": lqr})
    assert report["python"].cost == pytest.approx(report["core"].cost, rel=1e-8)


def test_lqr_cost_matches_riccati() -> None:
    # Near xf the model is its linearisation up to cubic terms (x1 x4^2, sin x3 - x3), so
    # the closed-loop cost differs from x0' P x0 by a relative O(|x0|^2) = 1e-6 at most; the
    # tail beyond T = 40 is ~exp(-2 * 0.98 * 40) (slowest closed-loop mode), negligible. An
    # absolute tolerance of 1e-14 keeps the integration error far below the 2e-6 cost
    # (measured agreement 4.5e-9).
    problem = ballbeam_cpp.Problem(T=40.0, x0=(1e-3, 0.0, 0.0, 0.0))
    lqr = controllers.lqr(problem)
    assert lqr.P is not None
    expected = float(problem.x0 @ lqr.P @ problem.x0)
    result = lqr.run(problem, controllers.simulation_options(problem, atol=1e-14))
    assert result.completed
    assert result.cost == pytest.approx(expected, rel=1e-6, abs=0)


def test_saturation_applies_to_every_controller() -> None:
    problem = ballbeam_cpp.Problem(umax=1.0)
    result = controllers.lqr(problem).run(problem)
    assert result.peak_u <= 1.0


def test_simulation_status_names() -> None:
    assert list(_core.SimulationStatus.__members__) == [
        "completed",
        "diverged",
        "non_finite_control",
        "integration_failure",
    ]


def test_completed_is_the_status() -> None:
    problem = ballbeam_cpp.Problem()
    reached = controllers.lqr(problem).run(problem)
    assert reached.completed and reached.status == _core.SimulationStatus.completed
    # x0 = (2, 0, 0, 0) is already beyond a divergence bound of 1 from xf = 0: the first
    # sampling interval ends at t = 0, and the stitched result says so through its status.
    early = controllers.optimal_feedback(period=2.0).run(
        problem, controllers.simulation_options(problem, divergence_bound=1.0)
    )
    assert not early.completed
    assert early.status == _core.SimulationStatus.diverged
    assert early.diverged_at == 0.0


def test_lqr_refuses_a_non_equilibrium_target() -> None:
    with pytest.raises(ValueError, match="equilibrium"):
        controllers.lqr(ballbeam_cpp.Problem(xf=(0.0, 1.0, 0.0, 0.0)))


# -- CLI ----------------------------------------------------------------------------------


def test_cli_table_and_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["compare", "--controller", "lqr", "--controller", "linear", "--gain", "1,2,3,4"])
    out, err = capsys.readouterr()
    assert code == 0
    assert err == ""
    lines = out.splitlines()
    head = lines[0].split()
    assert head[:2] == ["J*", "="]
    assert float(head[2]) == pytest.approx(PAPER_COST, rel=COST_RTOL)
    assert lines[1].split()[:3] == ["controller", "J", "J/J*"]
    assert lines[2].startswith("lqr ")
    assert lines[3].startswith("linear ")
    assert "at t=" in lines[3]


def test_cli_json_keys(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    csv_file = tmp_path / "report.csv"
    code = main(["compare", "--controller", "lqr", "--json", "--output", str(csv_file)])
    out, _ = capsys.readouterr()
    assert code == 0
    document = json.loads(out)
    assert set(document) == {"problem", "optimal_cost", "method", "note", "controllers"}
    (run,) = document["controllers"]
    assert set(run) == {
        "name",
        "status",
        "message",
        "cost",
        "ratio",
        "terminal_error",
        "peak_u",
        "peak_theta",
        "peak_r",
        "violations",
        "diverged",
        "diverged_at",
    }
    rows = csv_file.read_text(encoding="utf-8").splitlines()
    assert rows[0] == ",".join(CSV_COLUMNS)
    assert rows[1].startswith("lqr,completed,")


@pytest.mark.parametrize(
    "argv",
    [
        ["--controller", "linear", "--gain", "1,2,3"],
        ["--controller", "linear", "--gain", "1,2,x,4"],
        ["--controller", "linear"],
        ["--controller", "nonsense"],
        ["--controller", "no_such_module_xyz:f"],
    ],
)
def test_cli_usage_errors_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code = main(["compare", *argv])
    _, err = capsys.readouterr()
    assert code == 2
    assert "error:" in err
    assert "Traceback" not in err


def test_cli_user_controller_raises_exit_1(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    module = tmp_path / "user_controller.py"
    module.write_text(
        "def law(t, x):\n    if t > 1.0:\n        raise ZeroDivisionError('user law broke')\n"
        "    return 0.0\n",
        encoding="utf-8",
    )
    code = main(["compare", "--controller", f"{module}:law"])
    _, err = capsys.readouterr()
    assert code == 1
    assert "Traceback (most recent call last)" in err
    assert "ZeroDivisionError: user law broke" in err
    assert "user_controller.py" in err


def test_at_the_target_the_ratio_is_one(capsys: pytest.CaptureFixture[str]) -> None:
    # x0 = xf: J* = 0 and a controller that does nothing costs 0 too (it used to divide by 0).
    report = compare(
        ballbeam_cpp.Problem(x0=(0.0, 0.0, 0.0, 0.0)), [controllers.lqr(ballbeam_cpp.Problem())]
    )
    assert (report.optimal_cost, report.runs[0].cost, report.runs[0].ratio) == (0.0, 0.0, 1.0)
    assert main(["compare", "--x0", "0,0,0,0", "--controller", "lqr", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["controllers"][0]["ratio"] == 1.0
