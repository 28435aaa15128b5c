"""The default solve against COLNEW, the paper's solver, where the globalisation matters.

The bench cases (tools/bench.py) and far initial states of issue 24's map, where shooting's LQ
guess fails and the collocation seed (or its continuation in x0) takes over. COLNEW runs through
its benchmark peer (tools/colnew_runner.py, in its own venv); the tests skip with the peer's
message when it is not built (``bash ../shared/peers/colnew_build.sh``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import ballbeam_cpp as bb

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))

import colnew_runner

TOL = 1e-10
#: COLNEW's tolerance: at 1e-10 its z(0) is within ~1e-12 of the exact answer on these cases
#: (it is conservative; docs/bench/solve.md), so the difference is ours. At x0 = (6, 0, -0.75,
#: 0) COLNEW converges at 1e-8 (693 mesh points), not at 1e-10.
COLNEW_TOL = 1e-10
COLNEW_TOLS = {"far_continuation": 1e-8}
#: Our solve's promise (tol, relative to max(|z|, 1): test_tol_promise.py) plus COLNEW's own
#: error, with a factor 2 for COLNEW's share. Measured: at most 2.5e-12 (long_horizon).
BOUND = 2 * TOL

PAPER = {"alpha": 0.7143, "beta": 9.81, "T": 6.0, "x0": (2.0, 0.0, 0.0, 0.0)}
HEAVY = {"x0": (-3.0, 0.5, 0.3, -0.5), "Q": (10.0, 1.0, 10.0, 1.0), "R": 0.1}
CASES = {
    "long_horizon": {**PAPER, "T": 20.0},
    "large_x0_weights": {**PAPER, **HEAVY},
    "hard": {**PAPER, **HEAVY, "T": 20.0},
    # The map's saddle point (shooting's LQ guess converged to J = 138.1, not the minimum).
    "saddle_point": {**PAPER, "x0": (-3.0, 0.0, -1.0, 0.0)},
    # The LQ guess needs 211 iterations; the seed 48 + 391 intervals.
    "far_steep": {**PAPER, "x0": (-5.0, 0.0, 0.75, 0.0)},
    # The straight line fails on every coarse mesh; the seed's continuation in x0 reaches it.
    "far_continuation": {**PAPER, "x0": (6.0, 0.0, -0.75, 0.0)},
}


@pytest.fixture(scope="module")
def peer() -> None:
    located = colnew_runner.locate()
    if isinstance(located, str):
        pytest.skip(located)


@pytest.mark.parametrize("name", list(CASES))
def test_default_solve_agrees_with_colnew(peer: None, name: str) -> None:
    case = CASES[name]
    (theirs,) = colnew_runner.run("case", case, [COLNEW_TOLS.get(name, COLNEW_TOL)], repeat=1)
    assert theirs["converged"], theirs
    ours = bb.solve(bb.Problem(**case), tol=TOL)
    assert ours.converged, ours.message
    assert ours.minimum is True
    z0 = np.asarray(theirs["z0"])
    error = float(np.max(np.abs(ours.z0 - z0) / np.maximum(np.abs(z0), 1.0)))
    assert error <= BOUND, (name, error)
