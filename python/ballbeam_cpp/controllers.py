"""Controllers to rate against the optimum with :func:`ballbeam_cpp.compare`.

Every controller here is a :class:`Controller`: it knows how to run itself in a closed-loop
simulation of the nonlinear model (the C++ core's ``_core.simulate``, CVODES with the cost
as a quadrature) on a given :class:`~ballbeam_cpp.Problem`. :func:`ballbeam_cpp.compare`
also accepts any Python callable ``u = f(t, x)``.

* :func:`lqr`: infinite-horizon LQR on the model linearised at ``xf``.
* :func:`tvlqr`: finite-horizon, time-varying LQR (Riccati differential equation on [0, T]).
* :func:`linear`: ``u = -K (x - xf)`` for a given gain.
* :func:`optimal_open_loop`: a solution's optimal ``u(t)`` replayed open loop.
* :func:`optimal_feedback`: receding-horizon re-solving of the optimal problem.

The linearisation of paper eq. (1) at an equilibrium ``xf`` (``xf2 = xf4 = 0`` and
``sin xf3 = 0``; the ball at rest anywhere on a level beam) is ``x' = A (x - xf) + B u`` with
``A = [[0, 1, 0, 0], [0, 0, -alpha beta cos xf3, 0], [0, 0, 0, 1], [0, 0, 0, 0]]`` and
``B = e4`` (the C++ core's ``linearise_at_target``); ``Q = diag(problem.Q)`` and
``R = problem.R`` are the problem's weights.

SciPy is needed by :func:`lqr` and :func:`tvlqr` (imported when they are called).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from . import _core
from .problem import Problem
from .solution import Solution

__all__ = [
    "DEFAULT_TERMINAL_WEIGHT",
    "HOLD_WINDOW",
    "Controller",
    "Feedback",
    "OpenLoop",
    "RecedingHorizon",
    "TimeVaryingFeedback",
    "linear",
    "linearisation",
    "lqr",
    "optimal_feedback",
    "optimal_open_loop",
    "simulation_options",
    "tvlqr",
]

#: Terminal weight S = w I of :func:`tvlqr`, standing in for the fixed final state.
DEFAULT_TERMINAL_WEIGHT: Final[float] = 1.0e4

#: :func:`optimal_feedback` stops re-solving this close to T (seconds) and holds the last
#: solution: a fixed-final-state problem over a vanishing horizon needs controls that grow
#: like 1/T^2 and is ill-conditioned.
HOLD_WINDOW: Final[float] = 0.1

Array = npt.NDArray[np.float64]

#: Points per second of the tables of replayed controls (cubic Hermite, error O(h^4)).
_TABLE_DENSITY: Final[float] = 200.0


def simulation_options(problem: Problem, **changes: Any) -> _core.SimulationOptions:
    """Simulation options for ``problem``: the core's defaults, saturation at ``umax``."""
    options = _core.SimulationOptions()
    options.umax = problem.umax
    for name, value in changes.items():
        setattr(options, name, value)
    return options


class Controller:
    """A control law that can run in a closed-loop simulation of a problem.

    Subclasses implement :meth:`law` (the core controller or Python callable for a problem)
    or, for controllers that are not a single law, :meth:`run`.
    """

    #: Default name in a comparison.
    name: str = "controller"

    def law(self, problem: Problem) -> _core.Controller | Callable[[float, Array], float]:
        """Return the control law ``u = k(t, x)`` for ``problem``."""
        raise NotImplementedError

    def run(
        self, problem: Problem, options: _core.SimulationOptions | None = None
    ) -> _core.SimulationResult | _SampledResult:
        """Simulate the closed loop on ``problem`` (saturated at ``problem.umax``)."""
        if options is None:
            options = simulation_options(problem)
        return _core.simulate(problem.to_core(), self.law(problem), options)


class Feedback(Controller):
    """Constant-gain feedback ``u = -K (x - xf)``; ``P`` is the Riccati solution for LQR."""

    def __init__(self, K: npt.ArrayLike, P: Array | None = None, name: str = "linear") -> None:
        gain = np.asarray(K, dtype=np.float64)
        if gain.shape != (4,) or not np.all(np.isfinite(gain)):
            raise ValueError(f"gain K must have 4 finite entries, got {K!r}")
        self.K: Array = gain
        self.P: Array | None = P
        self.name = name

    def law(self, problem: Problem) -> _core.Controller:
        return _core.linear_feedback(self.K, problem.xf)

    def __repr__(self) -> str:
        return f"Feedback(K={self.K.tolist()!r}, name={self.name!r})"


class TimeVaryingFeedback(Controller):
    """Feedback ``u = -K(t) (x - xf)`` with ``K`` linearly interpolated in a table."""

    def __init__(self, t: Array, K: Array, P: Array | None = None, name: str = "tvlqr") -> None:
        self.t: Array = np.asarray(t, dtype=np.float64)
        self.K: Array = np.asarray(K, dtype=np.float64)
        self.P: Array | None = P
        self.name = name

    def law(self, problem: Problem) -> _core.Controller:
        return _core.time_varying_feedback(self.t, self.K, problem.xf)


class OpenLoop(Controller):
    """Open-loop control ``u(t)`` from a table, cubic Hermite when ``dudt`` is given."""

    def __init__(
        self, t: Array, u: Array, dudt: Array | None = None, name: str = "optimal-open-loop"
    ) -> None:
        self.t: Array = np.asarray(t, dtype=np.float64)
        self.u: Array = np.asarray(u, dtype=np.float64)
        self.dudt: Array | None = None if dudt is None else np.asarray(dudt, dtype=np.float64)
        self.name = name

    def law(self, problem: Problem) -> _core.Controller:
        if self.dudt is None:
            return _core.open_loop(self.t, self.u)
        return _core.open_loop_cubic(self.t, self.u, self.dudt)


def linearisation(problem: Problem) -> tuple[Array, Array]:
    """Return ``(A, B)`` of the model linearised at ``problem.xf``.

    Raises
    ------
    ValueError
        If ``xf`` is not an equilibrium (``xf2 = xf4 = 0``, ``sin xf3 = 0``).
    """
    xf = problem.xf
    if abs(xf[1]) > 1e-12 or abs(xf[3]) > 1e-12 or abs(math.sin(xf[2])) > 1e-12:
        raise ValueError(
            "LQR needs xf to be an equilibrium (xf2 = xf4 = 0 and sin(xf3) = 0), "
            f"got xf = {xf.tolist()!r}"
        )
    model = _core.linearise_at_target(problem.to_core())
    return np.array(model.A, dtype=np.float64), np.array(model.B, dtype=np.float64).reshape(4, 1)


def lqr(problem: Problem) -> Feedback:
    """Infinite-horizon LQR on the model linearised at ``xf``, with the problem's Q and R.

    Returns
    -------
    Feedback
        ``u = -K (x - xf)`` with ``K = R^-1 B' P``; ``.K`` (4,) and ``.P`` (4, 4), the
        stabilising solution of ``A'P + PA - P B R^-1 B' P + Q = 0``
        (:func:`scipy.linalg.solve_continuous_are`). On the linear model the cost from
        ``x0`` over an infinite horizon is ``(x0 - xf)' P (x0 - xf)``.
    """
    from scipy.linalg import solve_continuous_are

    A, B = linearisation(problem)
    P = solve_continuous_are(A, B, np.diag(problem.Q), np.array([[problem.R]]))
    K = (B.T @ P)[0] / problem.R
    return Feedback(K, P=P, name="lqr")


def tvlqr(
    problem: Problem,
    n: int | None = None,
    terminal_weight: float = DEFAULT_TERMINAL_WEIGHT,
    rtol: float = 1e-10,
) -> TimeVaryingFeedback:
    """Finite-horizon, time-varying LQR on the model linearised at ``xf``.

    The Riccati differential equation ``-P' = A'P + PA - P B R^-1 B' P + Q`` is integrated
    backwards from ``P(T) = S`` (:func:`scipy.integrate.solve_ivp`, Radau), and the gains
    are ``K(t) = R^-1 B' P(t)``.

    The optimal problem fixes the final state, ``x(T) = xf``; LQR cannot impose it exactly,
    so it is approximated by a large terminal penalty ``(x(T) - xf)' S (x(T) - xf)`` with
    ``S = terminal_weight * I`` (default 1e4: the terminal error then comes out small next
    to ``|x0 - xf|`` while the gains near ``T``, of order ``sqrt(S/R)``, stay moderate).
    The penalty is not part of the reported cost ``J_c``, which is the running cost only,
    as for every controller.

    Parameters
    ----------
    n : int, optional
        Points of the uniform gain grid, >= 2; default that of an automatic output grid,
        ``ceil(50 T) + 1`` in [201, 20001] (``_core.automatic_output_points``). The
        integrator's own step times are added to it, so the fast variation of ``P`` near
        ``T`` is resolved.
    terminal_weight : float
        ``w`` in ``S = w I``, > 0.
    rtol : float
        Relative tolerance of the Riccati integration (absolute: ``rtol * max(1, w)``).
    """
    from scipy.integrate import solve_ivp

    if not (math.isfinite(terminal_weight) and terminal_weight > 0.0):
        raise ValueError(f"terminal_weight must be a finite number > 0, got {terminal_weight!r}")
    points = _core.automatic_output_points(problem.T) if n is None else int(n)
    if points < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    A, B = linearisation(problem)
    Q = np.diag(problem.Q)
    R = problem.R
    horizon = problem.T

    def backwards(_tau: float, p: Array) -> Array:
        # tau = T - t:  dP/dtau = A'P + PA - P B R^-1 B' P + Q.
        P = p.reshape(4, 4)
        PB = P @ B
        rate: Array = (A.T @ P + P @ A - (PB @ PB.T) / R + Q).ravel()
        return rate

    solution = solve_ivp(
        backwards,
        (0.0, horizon),
        (terminal_weight * np.eye(4)).ravel(),
        method="Radau",
        rtol=rtol,
        atol=rtol * max(1.0, terminal_weight),
        dense_output=True,
    )
    if not solution.success:
        raise RuntimeError(f"Riccati integration failed: {solution.message}")
    tau = np.union1d(_core.uniform_grid(horizon, points), solution.t)
    P = solution.sol(tau).T.reshape(-1, 4, 4)
    P = 0.5 * (P + np.transpose(P, (0, 2, 1)))
    t = horizon - tau[::-1]
    P = P[::-1]
    K = P[:, 3, :] / R  # R^-1 B' P with B = e4
    return TimeVaryingFeedback(t, K, P=P, name="tvlqr")


def linear(K: npt.ArrayLike) -> Feedback:
    """Constant-gain feedback ``u = -K (x - xf)`` for a user's gain (4 finite numbers)."""
    return Feedback(K, name="linear")


def _replay_table(solution: Solution, start: float, stop: float) -> tuple[Array, Array, Array]:
    """``(tau, u, du/dt)`` of ``solution``'s control on ``[start, stop]``, tau = t - start.

    For shooting and hybrid solutions ``u = -lambda4 / (2R)`` and
    ``du/dt = -lambda4' / (2R)``, ``lambda4'`` from the Hamiltonian system
    (``_core.hamiltonian_rhs``) on the dense output: a C^1 cubic Hermite replay.
    """
    problem = solution.problem
    count = max(3, math.ceil(_TABLE_DENSITY * (stop - start)) + 1)
    t = np.linspace(start, stop, count)
    z = solution(t)
    u = -z[7] / (2.0 * problem.R)
    dudt = -np.asarray(_core.hamiltonian_rhs(problem.to_core(), z.T), dtype=np.float64)[:, 7]
    return t - start, u, dudt / (2.0 * problem.R)


def optimal_open_loop(solution: Solution) -> OpenLoop:
    """The optimal control of ``solution`` replayed open loop.

    Shooting and hybrid solutions are replayed by cubic Hermite interpolation of
    ``u = -lambda4 / (2R)`` and its derivative (see ``_replay_table``); a collocation
    solution (which may be saturated, so ``u`` need not be ``-lambda4 / (2R)``) by linear
    interpolation of its control on the mesh.
    """
    if solution.method == "collocation":
        return OpenLoop(np.array(solution.t), np.array(solution.u))
    t, u, dudt = _replay_table(solution, 0.0, solution.problem.T)
    return OpenLoop(t, u, dudt)


class RecedingHorizon(Controller):
    """Receding-horizon optimal feedback; see :func:`optimal_feedback`."""

    name = "optimal-feedback"

    def __init__(self, period: float, solver: Callable[[Problem], Solution] | None = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be a finite number > 0, got {period!r}")
        self.period = float(period)
        self._solver = solver
        #: Re-solves made by the last run, and how many of them did not converge.
        self.solves = 0
        self.failed_solves = 0

    def _solve(self, problem: Problem) -> Solution:
        if self._solver is not None:
            return self._solver(problem)
        from .solve import solve

        return solve(problem, method="collocation" if problem.limits else "shooting")

    def run(
        self, problem: Problem, options: _core.SimulationOptions | None = None
    ) -> _core.SimulationResult | _SampledResult:
        """Simulate sample by sample: each sampling interval is a simulation of its own,
        from the state reached, under the open-loop replay of the current solution."""
        horizon = problem.T
        samples = [k * self.period for k in range(math.floor(horizon / self.period) + 1)]
        if horizon - samples[-1] > 1e-12 * horizon:
            samples.append(horizon)
        else:
            samples[-1] = horizon
        self.solves = self.failed_solves = 0
        held: Solution | None = None
        held_at = 0.0
        result = _SampledResult()
        x = np.array(problem.x0)
        for start, stop in zip(samples[:-1], samples[1:]):
            if held is None or horizon - start > HOLD_WINDOW:
                candidate = self._solve(problem.replace(x0=x, T=horizon - start))
                self.solves += 1
                if candidate.converged:
                    held, held_at = candidate, start
                else:
                    self.failed_solves += 1
                    if held is None:
                        raise RuntimeError(
                            f"optimal-feedback: the first solve failed: {candidate.message}"
                        )
            assert held is not None
            piece = problem.replace(x0=x, T=stop - start)
            if held.method == "collocation":
                local = held.t - (start - held_at)
                law = _core.open_loop(local, np.array(held.u))
            else:
                tau, u, dudt = _replay_table(held, start - held_at, stop - held_at)
                law = _core.open_loop_cubic(tau, u, dudt)
            if options is None:
                piece_options = simulation_options(problem)
            else:
                piece_options = options
            part = _core.simulate(piece.to_core(), law, piece_options)
            result.append(start, part)
            if not part.completed:
                break
            x = np.array(part.x[-1])
        result.finish(problem)
        return result


class _SampledResult:
    """Pieces of simulations stitched into one result with the fields of SimulationResult."""

    def __init__(self) -> None:
        self.status = _core.SimulationStatus.completed
        self.diverged_at = math.nan
        self.message = "reached T"
        self.cost = 0.0
        self.terminal_error = math.nan
        self.peak_u = self.peak_theta = self.peak_r = 0.0
        self.steps = 0
        self._t: list[Array] = []
        self._x: list[Array] = []
        self._u: list[Array] = []

    def append(self, start: float, part: _core.SimulationResult) -> None:
        skip = 1 if self._t else 0  # the first point repeats the last of the previous piece
        self._t.append(start + np.asarray(part.t)[skip:])
        self._x.append(np.asarray(part.x)[skip:])
        self._u.append(np.asarray(part.u)[skip:])
        self.cost += part.cost
        self.steps += part.steps
        if not part.completed:
            self.status = part.status
            self.diverged_at = start + part.diverged_at
            self.message = part.message

    @property
    def completed(self) -> bool:
        """Whether every piece reached its end: status == SimulationStatus.completed."""
        return self.status == _core.SimulationStatus.completed

    def finish(self, problem: Problem) -> None:
        self.t = np.concatenate(self._t)
        self.x = np.concatenate(self._x)
        self.u = np.concatenate(self._u)
        finite_u = self.u[np.isfinite(self.u)]
        self.peak_u = float(np.max(np.abs(finite_u))) if finite_u.size else 0.0
        self.peak_theta = float(np.max(np.abs(self.x[:, 2])))
        self.peak_r = float(np.max(np.abs(self.x[:, 0])))
        self.terminal_error = float(np.max(np.abs(self.x[-1] - problem.xf)))


def optimal_feedback(
    period: float = 0.5, solver: Callable[[Problem], Solution] | None = None
) -> RecedingHorizon:
    """Receding-horizon (shrinking to T) optimal feedback.

    At each sampling instant ``t_k = k * period`` the optimal problem is re-solved from the
    state reached, over the remaining horizon ``[t_k, T]`` (same ``xf``, weights and
    limits), and its optimal control is applied open loop until ``t_{k+1}``. Within the last
    ``HOLD_WINDOW`` = 0.1 s before ``T`` (and after a re-solve that does not converge) the
    last solution is held instead of re-solving.

    The run is exact sample-and-hold: each interval is its own CVODES simulation from the
    state reached, so the switch of control at ``t_k`` is never smoothed over.

    Parameters
    ----------
    period : float
        Sampling period in seconds, > 0.
    solver : callable, optional
        ``Solution = solver(problem)``; default :func:`ballbeam_cpp.solve` (shooting, or
        collocation when the problem has limits).
    """
    return RecedingHorizon(period, solver)
