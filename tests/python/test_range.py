"""Convergence with default settings over the parameter ranges the product promises.

One factor at a time over the issue's ranges (T in [2, 60], |x0_1| <= 4, |x0_3| <= 0.5, the
other x0 entries within +-1, alpha in [0.3, 1], beta in [1, 20], Q_i in [0.1, 100], R in
[0.01, 10], equilibrium targets), the other parameters at the paper's values, plus combined
corners; and seeded random combinations inside a moderate box. Every solve must converge
with no user help and pass the optimality checks that do not depend on the solver's own
claim: the boundary residual of the final integration and the spread of the Hamiltonian.

Horizons below about 2 s are left out on purpose: from x0_1 = 2 gravity alone needs
2 sqrt(2 / (alpha beta)) = 1.07 s to bring the ball to rest at the pivot, and the
centrifugal term only pushes it outward, so such problems are at or past the edge of
reachability (the solver reports failure there, and says why; see test_unreachable_...).
"""

from __future__ import annotations

import numpy as np
import pytest

from ballbeam_cpp import Problem, solve

PAPER = {"alpha": 0.7143, "beta": 9.81, "T": 6.0, "x0": (2.0, 0.0, 0.0, 0.0)}

ONE_FACTOR = (
    [{"T": T} for T in (2.0, 3.0, 10.0, 20.0, 40.0, 60.0)]
    + [{"x0": (a, 0.0, 0.0, 0.0)} for a in (-4.0, -3.0, -1.0, 1.0, 3.0, 4.0)]
    + [{"x0": (2.0, 0.0, a, 0.0)} for a in (-0.5, 0.5)]
    + [
        {"x0": x0}
        for x0 in (
            (2.0, 1.0, 0.0, 0.0),
            (2.0, -1.0, 0.0, 0.0),
            (2.0, 0.0, 0.0, 1.0),
            (2.0, 0.0, 0.0, -1.0),
            (4.0, 1.0, 0.5, 1.0),
            (-4.0, -1.0, -0.5, -1.0),
            (4.0, -1.0, -0.5, -1.0),
        )
    ]
    + [{"alpha": a} for a in (0.3, 1.0)]
    + [{"beta": b} for b in (1.0, 20.0)]
    + [{"Q": tuple(q if j == i else 1.0 for j in range(4))} for q in (0.1, 100.0) for i in range(4)]
    + [{"Q": (q,) * 4} for q in (0.1, 100.0)]
    + [{"R": R} for R in (0.01, 0.1, 10.0)]
    + [{"xf": (xf, 0.0, 0.0, 0.0)} for xf in (-2.0, 1.0, 4.0)]
    + [
        {"T": 60.0, "x0": (4.0, 1.0, 0.5, 1.0)},
        {"T": 60.0, "R": 0.01},
        {"T": 0.5, "x0": (0.1, 0.0, 0.0, 0.0)},
        # Far initial state with heavy weights: the LQ guess spins the beam ever faster and
        # cannot be integrated for more than 0.22 s, so the mesh must be refined to match.
        {"x0": (-3.0, 0.5, 0.3, -0.5), "Q": (10.0, 1.0, 10.0, 1.0), "R": 0.1},
        {"T": 20.0, "x0": (-3.0, 0.5, 0.3, -0.5), "Q": (10.0, 1.0, 10.0, 1.0), "R": 0.1},
    ]
)


def _random_cases(n: int, seed: int) -> list[dict[str, object]]:
    """Combinations inside a moderate box where every parameter varies at once."""
    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(n):
        cases.append(
            {
                "T": float(rng.uniform(3.0, 20.0)),
                "x0": (
                    float(rng.uniform(-3, 3)),
                    float(rng.uniform(-0.5, 0.5)),
                    float(rng.uniform(-0.3, 0.3)),
                    float(rng.uniform(-0.5, 0.5)),
                ),
                "xf": (float(rng.uniform(-1, 1)), 0.0, 0.0, 0.0),
                "alpha": float(rng.uniform(0.5, 1.0)),
                "beta": float(rng.uniform(5.0, 15.0)),
                "Q": tuple(float(q) for q in np.exp(rng.uniform(np.log(0.3), np.log(10), 4))),
                "R": float(np.exp(rng.uniform(np.log(0.1), np.log(3)))),
            }
        )
    return cases


def _check(changes: dict[str, object]) -> None:
    params = dict(PAPER)
    params.update(changes)
    sol = solve(Problem(**params))  # type: ignore[arg-type]
    assert sol.converged, (changes, sol.message)
    # The answer is a minimum, not just an extremal (the Jacobi test, issue 24).
    assert sol.minimum is True and sol.method == "shooting", (changes, sol.message)
    size = max(1.0, float(np.abs(sol.costate).max()), float(np.abs(sol.x).max()))
    # The integration tolerance is 1e-12 relative to max(|z|, 1); the final integration's
    # defects and H's variation come out at 1e-11 .. 1e-9 relative on these cases
    # (measured); 1e-7 relative separates a solution from a wrong answer by a wide margin.
    assert sol.boundary_residual <= 1e-7 * size, changes
    assert sol.hamiltonian_spread <= 1e-7 * size * size, changes
    assert np.allclose(sol.x[:, -1], params.get("xf", (0.0,) * 4), rtol=0, atol=1e-7 * size)


@pytest.mark.parametrize("changes", ONE_FACTOR, ids=repr)
def test_converges_one_factor_at_a_time(changes: dict[str, object]) -> None:
    _check(changes)


@pytest.mark.parametrize("changes", _random_cases(12, seed=2026), ids=lambda c: f"T={c['T']:.2f}")
def test_converges_on_random_combinations(changes: dict[str, object]) -> None:
    _check(changes)


def test_unreachable_target_fails_honestly() -> None:
    # T = 0.8 s < 1.07 s, the least time gravity needs to bring the ball from x0_1 = 2 to rest
    # at the pivot: no solution exists, and the solver must say so, not report a trajectory.
    sol = solve(Problem(T=0.8))
    assert not sol.converged
    assert "least time" in sol.message
    assert np.isnan(sol.cost)
    assert np.all(np.isnan(sol.z0))
