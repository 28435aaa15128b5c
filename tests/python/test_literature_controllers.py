"""Tests of the controllers of the literature, ``controllers.hauser`` and
``controllers.cascade_pd``: they stabilise the paper's case without beating the optimum, respect
the saturation, refuse bad settings by name, and run from ``ballbeam-cpp compare``."""

from __future__ import annotations

import json
import math
import pickle
import re
from pathlib import Path

import numpy as np
import pytest

import ballbeam_cpp
from ballbeam_cpp import _core, compare, controllers
from ballbeam_cpp.cli import main

# J_c is at least J* up to the accuracy of both (J* to ~1e-11, the simulation's rtol 1e-10):
# the slack of test_compare.py.
RATIO_SLACK = 1e-9

FACTORIES = {"hauser": controllers.hauser, "cascade-pd": controllers.cascade_pd}


@pytest.fixture(scope="module")
def paper_report() -> ballbeam_cpp.ComparisonReport:
    problem = ballbeam_cpp.Problem()
    chosen = {name: make(problem) for name, make in FACTORIES.items()}
    return compare(problem, {"lqr": controllers.lqr(problem), **chosen})


@pytest.mark.parametrize("name", FACTORIES)
def test_paper_case_is_stabilised_without_beating_the_optimum(
    paper_report: ballbeam_cpp.ComparisonReport, name: str
) -> None:
    run = paper_report[name]
    assert run.status == "completed" and not run.diverged
    # Like lqr, neither aims at x(T) = xf: over T = 6 they get within 5% of |x0 - xf| = 2
    # (measured 0.021 and 0.077; lqr 0.021).
    assert run.terminal_error < 0.1
    assert run.ratio >= 1.0 - RATIO_SLACK
    assert run.ratio > 1.0
    assert math.isfinite(run.cost)
    # Both are smooth, moderate laws here: measured J/J* 1.00037 and 1.017.
    assert run.ratio < 1.05


def test_hauser_is_lqr_to_first_order(paper_report: ballbeam_cpp.ComparisonReport) -> None:
    # The default gains are the paper's LQR gain in the psi coordinates (to 4 digits): from
    # x0 = (2, 0, 0, 0), where the beam stays within 0.15 rad, the two runs' costs differ only
    # by the nonlinear terms and the rounding, measured 6e-5 relative.
    assert paper_report["hauser"].cost == pytest.approx(paper_report["lqr"].cost, rel=1e-3)


@pytest.mark.parametrize("name", FACTORIES)
def test_the_closed_loop_converges_to_the_target(name: str) -> None:
    # Over a longer horizon the error keeps decaying (slowest poles about -1 and -0.5; measured
    # 1e-8 and 7e-6 at T = 20): asymptotic stability, not a pass near xf at T = 6.
    problem = ballbeam_cpp.Problem(T=20.0)
    result = FACTORIES[name](problem).run(problem)
    assert result.completed
    assert result.terminal_error < 1e-4


@pytest.mark.parametrize("name", FACTORIES)
def test_saturation_at_umax_is_respected(name: str) -> None:
    problem = ballbeam_cpp.Problem(umax=0.5)
    result = FACTORIES[name](problem).run(problem)
    assert result.completed
    # Unsaturated, both ask for more than 0.5 at the start (peaks 2.0 and 1.7): the clamp is
    # active, and exact.
    assert result.peak_u == 0.5
    assert np.max(np.abs(result.u)) <= 0.5


def test_hauser_near_a_vertical_beam_diverges_but_stays_finite() -> None:
    # Starting at x3 = 1.5707963 (|cos x3| = 3e-8, inside the clip), the law is finite: the run
    # ends as diverged, never as a non-finite control.
    problem = ballbeam_cpp.Problem(x0=(0.0, 0.0, 1.5707963, 2.0))
    result = controllers.hauser(problem).run(problem)
    assert result.status == _core.SimulationStatus.diverged
    assert np.all(np.isfinite(result.u))


def test_laws_at_a_state_are_the_docstrings_formulas() -> None:
    problem = ballbeam_cpp.Problem(xf=(0.5, 0.0, 0.0, 0.0))
    c = problem.alpha * problem.beta
    x = np.array([1.2, -0.3, 0.2, 0.5])
    k = np.array(controllers.HAUSER_GAINS)
    psi = np.array([x[0] - 0.5, x[1], -c * np.sin(x[2]), -c * np.cos(x[2]) * x[3]])
    expected = (c * np.sin(x[2]) * x[3] ** 2 + k @ psi) / (c * np.cos(x[2]))
    law = controllers.hauser(problem).law(problem)
    # The same operations in another order: a few roundings of numbers of size ~10.
    assert law(0.0, x) == pytest.approx(expected, rel=1e-13)

    kp_r, kd_r, kp_t, kd_t = controllers.CASCADE_PD_GAINS
    theta_ref = (kp_r * (x[0] - 0.5) + kd_r * x[1]) / c  # 0.02, inside the clip
    expected = kp_t * (theta_ref - x[2]) - kd_t * x[3]
    law = controllers.cascade_pd(problem).law(problem)
    assert law(0.0, x) == pytest.approx(expected, rel=1e-13)


def test_defaults_and_overrides() -> None:
    problem = ballbeam_cpp.Problem()
    assert controllers.HAUSER_GAINS == (7.007, 14.37, 11.24, 4.845)
    assert controllers.CASCADE_PD_GAINS == (0.49, 0.98, 12.25, 4.9)
    hauser = controllers.hauser(problem, gains=np.array([1, 2, 3, 4]), cos_min=0.2)
    assert repr(hauser) == "Hauser(gains=(1.0, 2.0, 3.0, 4.0), cos_min=0.2)"
    assert hauser.name == "hauser"
    cascade = controllers.cascade_pd(problem)
    assert repr(cascade) == "CascadePD(gains=(0.49, 0.98, 12.25, 4.9), theta_ref_max=0.5)"
    assert cascade.name == "cascade-pd"
    # A tighter beam limit caps the reference; a looser one leaves the default.
    capped = controllers.cascade_pd(ballbeam_cpp.Problem(theta_max=0.2))
    assert capped.theta_ref_max == 0.2
    assert controllers.cascade_pd(ballbeam_cpp.Problem(theta_max=2.0)).theta_ref_max == 0.5
    assert controllers.cascade_pd(problem, theta_ref_max=0.1).theta_ref_max == 0.1
    # Plain numbers inside: controllers travel to sweep workers by pickle.
    assert repr(pickle.loads(pickle.dumps(hauser))) == repr(hauser)
    assert repr(pickle.loads(pickle.dumps(cascade))) == repr(cascade)


@pytest.mark.parametrize(
    ("name", "changes", "message"),
    [
        ("hauser", {"gains": (1, 2, 3)}, "hauser gains must be 4 finite numbers (k1, k2, k3, k4)"),
        ("hauser", {"gains": (1, 2, math.nan, 4)}, "hauser gain k3 must be a finite number"),
        ("hauser", {"gains": "1234"}, "hauser gains must be 4 finite numbers"),
        ("hauser", {"cos_min": 0.0}, "hauser cos_min must be a finite number in (0, 1]"),
        ("hauser", {"cos_min": 1.5}, "hauser cos_min must be a finite number in (0, 1]"),
        (
            "cascade-pd",
            {"gains": [[1, 2], [3, 4]]},
            "cascade-pd gains must be 4 finite numbers (kp_r, kd_r, kp_t, kd_t)",
        ),
        ("cascade-pd", {"gains": (1, 2, 3, math.inf)}, "cascade-pd gain kd_t must be a finite"),
        ("cascade-pd", {"gains": (1, True, 3, 4)}, "cascade-pd gains must be 4 finite numbers"),
        ("cascade-pd", {"theta_ref_max": -0.1}, "cascade-pd theta_ref_max must be a finite"),
        ("cascade-pd", {"theta_ref_max": math.nan}, "cascade-pd theta_ref_max must be a finite"),
    ],
)
def test_bad_settings_are_refused_naming_the_field(
    name: str, changes: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        FACTORIES[name](ballbeam_cpp.Problem(), **changes)


def test_cli_compare_runs_both(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["compare", "--controller", "hauser", "--controller", "cascade-pd"])
    out, err = capsys.readouterr()
    assert code == 0
    assert err == ""
    rows = {line.split()[0]: line.split() for line in out.splitlines()[2:]}
    assert set(rows) == {"hauser", "cascade-pd"}
    for row in rows.values():
        assert float(row[2]) > 1.0  # J/J*
        assert row[-1] == "no"  # not diverged


def test_cli_compare_saturates_both(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["compare", "--controller", "hauser", "--controller", "cascade-pd", "--umax", "0.5"]
    code = main([*argv, "--json"])
    out, _ = capsys.readouterr()
    assert code == 0
    runs = json.loads(out)["controllers"]
    assert [run["name"] for run in runs] == ["hauser", "cascade-pd"]
    for run in runs:
        assert run["peak_u"] == 0.5
        assert run["violations"] == []


def test_cli_animate_takes_them(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    pytest.importorskip("PIL.Image")
    path = tmp_path / "hauser.gif"
    code = main(["animate", "--controller", "hauser", "--output", str(path), "--fps", "5"])
    out, _ = capsys.readouterr()
    assert code == 0
    assert out.strip() == str(path)
    assert path.stat().st_size > 0
