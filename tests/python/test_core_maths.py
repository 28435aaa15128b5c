"""The model's functions as the C++ core binds them, for one state or many at once.

The Python face computes no model maths itself (collocation's Hamiltonian and dense output,
LQR's linearisation and the replayed controls call these), so the batch forms must give
exactly, bit for bit, what the one-state forms give, and refuse what is neither.
"""

from __future__ import annotations

import numpy as np
import pytest

import ballbeam_cpp as bb
from ballbeam_cpp import _core

#: A problem off the paper's special case: unequal weights, a non-zero target, R != 1.
CORE = bb.Problem(
    T=3.0, x0=(1.0, 0.5, -0.2, 0.1), xf=(0.5, 0.0, 0.0, 0.0), Q=(2.0, 0.5, 3.0, 1.5), R=0.7
).to_core()


def _states(n: int) -> np.ndarray:
    return np.random.default_rng(7).uniform(-2.0, 2.0, size=(n, 8))


def test_batches_give_the_one_state_values_exactly() -> None:
    z = _states(5)
    u = np.linspace(-1.0, 1.0, 5)
    rhs = _core.hamiltonian_rhs(CORE, z)
    f = _core.dynamics(CORE, z[:, :4], u)
    assert rhs.shape == (5, 8) and f.shape == (5, 4)
    for k in range(5):
        assert np.array_equal(rhs[k], _core.hamiltonian_rhs(CORE, z[k]))
        assert np.array_equal(f[k], _core.dynamics(CORE, z[k, :4], u[k]))
        assert _core.hamiltonian(CORE, z)[k] == _core.hamiltonian(CORE, z[k])
        assert _core.hamiltonian(CORE, z, u)[k] == _core.hamiltonian(CORE, z[k], u[k])
        assert _core.running_cost(CORE, z, u)[k] == _core.running_cost(CORE, z[k], u[k])
    assert isinstance(_core.hamiltonian(CORE, z[0]), float)
    assert _core.hamiltonian(CORE, np.empty((0, 8))).shape == (0,)


def test_the_default_control_is_the_optimal_one() -> None:
    z = _states(4)
    optimal = -z[:, 7] / (2.0 * CORE.R)
    assert np.array_equal(_core.hamiltonian(CORE, z), _core.hamiltonian(CORE, z, optimal))
    assert np.array_equal(_core.running_cost(CORE, z), _core.running_cost(CORE, z, optimal))
    # f4 = u, and F4 = -lambda4 / (2R) is f4 at the optimal control.
    assert np.array_equal(_core.dynamics(CORE, z[:, :4], optimal)[:, 3], optimal)
    assert np.array_equal(_core.hamiltonian_rhs(CORE, z)[:, 3], optimal)


@pytest.mark.parametrize("z", [np.zeros(7), np.zeros((2, 4)), np.zeros((3, 9))])
def test_states_of_the_wrong_shape_are_refused(z: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"z must have shape \(8,\) or \(n, 8\)"):
        _core.hamiltonian_rhs(CORE, z)


@pytest.mark.parametrize("u", [[1.0, 2.0], np.zeros((3, 1)), 1.0])
def test_controls_that_do_not_match_the_states_are_refused(u: object) -> None:
    with pytest.raises(ValueError, match="u must be a number for one state"):
        _core.hamiltonian(CORE, _states(3), u)


def test_linearisation_is_the_models() -> None:
    model = _core.linearise_at_target(CORE)
    assert np.array_equal(model.M[:4, :4], model.A)
    assert np.array_equal(model.B, [0.0, 0.0, 0.0, 1.0])
    assert np.array_equal(model.c, np.zeros(8))  # xf = (0.5, 0, 0, 0) is an equilibrium
    assert model.A[1, 2] == -CORE.alpha * CORE.beta  # cos(xf3) = 1


def test_uniform_grid_and_automatic_output_points() -> None:
    t = _core.uniform_grid(6.0, _core.automatic_output_points(6.0))
    assert t.size == 301 and t[0] == 0.0 and t[-1] == 6.0
    assert np.array_equal(t, 6.0 * np.arange(301) / 300)
    with pytest.raises(ValueError, match="at least 2 points"):
        _core.uniform_grid(1.0, 1)
