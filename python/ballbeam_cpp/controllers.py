"""Controllers to rate against the optimum with :func:`ballbeam_cpp.compare`.

Each is a :class:`Controller`, run in a closed-loop simulation of the nonlinear model (the
core's ``_core.simulate``) on a :class:`~ballbeam_cpp.Problem`; ``compare`` also accepts any
callable ``u = f(t, x)``. ``Q = diag(problem.Q)`` and ``R = problem.R`` are the problem's
weights. :func:`lqr` and :func:`tvlqr` need SciPy. Two come from the literature, their laws
run in the core: :func:`hauser` (approximate input-output linearisation) and
:func:`cascade_pd` (a teaching lab's cascade). Design notes: docs/design-compare.md.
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
from .solve import default_method, solve

__all__ = [
    "CASCADE_PD_GAINS",
    "CASCADE_PD_THETA_REF_MAX",
    "DEFAULT_TERMINAL_WEIGHT",
    "HAUSER_COS_MIN",
    "HAUSER_GAINS",
    "HOLD_WINDOW",
    "CascadePD",
    "Controller",
    "Feedback",
    "Hauser",
    "OpenLoop",
    "RecedingHorizon",
    "TimeVaryingFeedback",
    "cascade_pd",
    "hauser",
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

#: :func:`optimal_feedback` holds its last solution, not re-solving, this close to T (seconds).
HOLD_WINDOW: Final[float] = 0.1

#: Default gains ``(k1, k2, k3, k4)`` of :func:`hauser`: the LQR gain of the paper's problem
#: mapped into the approximate coordinates, to 4 significant figures (the core's
#: ``kHauserGains``).
HAUSER_GAINS: Final[tuple[float, float, float, float]] = _core.HauserSettings().gains

#: Default smallest ``|cos x3|`` :func:`hauser` divides by (``|x3|`` up to about 84 degrees).
HAUSER_COS_MIN: Final[float] = _core.HauserSettings().cos_min

#: Default gains ``(kp_r, kd_r, kp_t, kd_t)`` of :func:`cascade_pd`: both loops damped at 0.7,
#: the outer at 0.7 rad/s, the inner 5 times as fast (the core's ``kCascadePdGains``).
CASCADE_PD_GAINS: Final[tuple[float, float, float, float]] = _core.CascadePdSettings().gains

#: Default largest ``|theta_ref|`` of :func:`cascade_pd`, rad (about 29 degrees).
CASCADE_PD_THETA_REF_MAX: Final[float] = _core.CascadePdSettings().theta_ref_max

Array = npt.NDArray[np.float64]

#: Points per second of the tables of replayed controls.
_TABLE_DENSITY: Final[float] = 200.0


def simulation_options(problem: Problem, **changes: Any) -> _core.SimulationOptions:
    """Simulation options for ``problem``: the core's defaults, saturation at ``umax``."""
    options = _core.SimulationOptions()
    for name, value in {"umax": problem.umax, **changes}.items():
        setattr(options, name, value)
    return options


class Controller:
    """A control law to run in closed loop: subclasses implement :meth:`law` (or :meth:`run`)."""

    #: Default name in a comparison.
    name: str = "controller"

    def law(self, problem: Problem) -> _core.Controller | Callable[[float, Array], float]:
        """Return the control law ``u = k(t, x)`` for ``problem``."""
        raise NotImplementedError

    def run(
        self, problem: Problem, options: _core.SimulationOptions | None = None
    ) -> _core.SimulationResult:
        """Simulate the closed loop on ``problem`` (saturated at ``problem.umax``)."""
        if options is None:
            options = simulation_options(problem)
        return _core.simulate(problem.to_core(), self.law(problem), options)


class Feedback(Controller):
    """Constant-gain feedback ``u = -K (x - xf)``; ``P`` is the Riccati solution for LQR."""

    def __init__(self, K: npt.ArrayLike, P: Array | None = None, name: str = "linear") -> None:
        self.K: Array = np.asarray(K, dtype=np.float64)
        if self.K.shape != (4,) or not np.all(np.isfinite(self.K)):
            raise ValueError(f"gain K must have 4 finite entries, got {K!r}")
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
    """Return ``(A, B)`` of the model linearised at ``problem.xf``: ``x' = A (x - xf) + B u``.

    ``A = [[0, 1, 0, 0], [0, 0, -alpha beta cos xf3, 0], [0, 0, 0, 1], [0, 0, 0, 0]]`` and
    ``B = e4``, shape (4, 1) (the core's ``linearise_at_target``).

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
    """Infinite-horizon LQR on the model linearised at ``xf``: ``u = -K (x - xf)``.

    Returns
    -------
    Feedback
        ``K = R^-1 B' P`` (4,) and ``P`` (4, 4), the stabilising solution of
        ``A'P + PA - P B R^-1 B' P + Q = 0`` (:func:`scipy.linalg.solve_continuous_are`).

    Raises
    ------
    ValueError
        If ``xf`` is not an equilibrium.
    """
    from scipy.linalg import solve_continuous_are

    A, B = linearisation(problem)
    P = solve_continuous_are(A, B, np.diag(problem.Q), np.array([[problem.R]]))
    return Feedback((B.T @ P)[0] / problem.R, P=P, name="lqr")


def tvlqr(
    problem: Problem,
    n: int | None = None,
    terminal_weight: float = DEFAULT_TERMINAL_WEIGHT,
    rtol: float = 1e-10,
) -> TimeVaryingFeedback:
    """Finite-horizon, time-varying LQR on the model linearised at ``xf``.

    ``u = -K(t) (x - xf)`` with ``K(t) = R^-1 B' P(t)`` and ``-P' = A'P + PA - P B R^-1 B' P + Q``
    integrated backwards from ``P(T) = S = terminal_weight * I`` (a penalty standing in for
    ``x(T) = xf``; not part of the reported cost) by :func:`scipy.integrate.solve_ivp`, Radau.

    Parameters
    ----------
    n : int, optional
        Points of the uniform gain grid, >= 2, to which the integrator's steps are added;
        default ``_core.automatic_output_points(T)``.
    terminal_weight : float
        ``w`` in ``S = w I``, > 0.
    rtol : float
        Relative tolerance of the Riccati integration (absolute: ``rtol * max(1, w)``).

    Raises
    ------
    ValueError
        If an argument is out of range or ``xf`` is not an equilibrium.
    RuntimeError
        If the Riccati integration fails.
    """
    from scipy.integrate import solve_ivp

    if not (math.isfinite(terminal_weight) and terminal_weight > 0.0):
        raise ValueError(f"terminal_weight must be a finite number > 0, got {terminal_weight!r}")
    points = _core.automatic_output_points(problem.T) if n is None else int(n)
    if points < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    A, B = linearisation(problem)
    Q, R, horizon = np.diag(problem.Q), problem.R, problem.T

    def backwards(_tau: float, p: Array) -> Array:
        """``dP/dtau`` in ``tau = T - t``."""
        P = p.reshape(4, 4)
        PB = P @ B
        return (A.T @ P + P @ A - (PB @ PB.T) / R + Q).ravel()

    S = (terminal_weight * np.eye(4)).ravel()
    atol = rtol * max(1.0, terminal_weight)
    riccati = solve_ivp(
        backwards, (0.0, horizon), S, "Radau", rtol=rtol, atol=atol, dense_output=True
    )
    if not riccati.success:
        raise RuntimeError(f"Riccati integration failed: {riccati.message}")
    tau = np.union1d(_core.uniform_grid(horizon, points), riccati.t)
    P = riccati.sol(tau).T.reshape(-1, 4, 4)[::-1]
    P = 0.5 * (P + np.transpose(P, (0, 2, 1)))
    K = P[:, 3, :] / R  # R^-1 B' P with B = e4
    return TimeVaryingFeedback(horizon - tau[::-1], K, P=P, name="tvlqr")


def linear(K: npt.ArrayLike) -> Feedback:
    """Constant-gain feedback ``u = -K (x - xf)`` for a user's gain (4 finite numbers)."""
    return Feedback(K)


class Hauser(Controller):
    """Hauser, Sastry & Kokotovic's approximate input-output linearisation; see :func:`hauser`.

    The core checks the gains and ``cos_min`` when it is made (ValueError naming the field).
    """

    name = "hauser"

    def __init__(self, gains: npt.ArrayLike | None = None, cos_min: float = HAUSER_COS_MIN) -> None:
        settings = _core.HauserSettings(gains, cos_min)
        #: ``(k1, k2, k3, k4)`` of the outer loop ``v = -k . (psi(x) - psi(xf))``.
        self.gains = settings.gains
        #: Smallest ``|cos x3|`` the law divides by.
        self.cos_min = settings.cos_min

    def law(self, problem: Problem) -> _core.Controller:
        return _core.hauser(problem.to_core(), _core.HauserSettings(self.gains, self.cos_min))

    def __repr__(self) -> str:
        return f"Hauser(gains={self.gains!r}, cos_min={self.cos_min!r})"


class CascadePD(Controller):
    """A teaching lab's cascade PD; see :func:`cascade_pd`.

    The core checks the gains and ``theta_ref_max`` when it is made (ValueError naming the
    field).
    """

    name = "cascade-pd"

    def __init__(
        self, gains: npt.ArrayLike | None = None, theta_ref_max: float = CASCADE_PD_THETA_REF_MAX
    ) -> None:
        settings = _core.CascadePdSettings(gains, theta_ref_max)
        #: ``(kp_r, kd_r, kp_t, kd_t)``.
        self.gains = settings.gains
        #: Largest ``|theta_ref|``, rad.
        self.theta_ref_max = settings.theta_ref_max

    def law(self, problem: Problem) -> _core.Controller:
        settings = _core.CascadePdSettings(self.gains, self.theta_ref_max)
        return _core.cascade_pd(problem.to_core(), settings)

    def __repr__(self) -> str:
        return f"CascadePD(gains={self.gains!r}, theta_ref_max={self.theta_ref_max!r})"


def hauser(
    problem: Problem, gains: npt.ArrayLike | None = None, cos_min: float = HAUSER_COS_MIN
) -> Hauser:
    """Approximate input-output linearisation of Hauser, Sastry & Kokotovic (1992).

    With ``c = alpha beta``, neglecting the centrifugal term ``alpha x1 x4^2`` gives the output
    ``y = x1`` relative degree 4 (where ``cos x3 != 0``), with the approximate coordinates
    ``psi = (x1, x2, -c sin x3, -c cos x3 x4)`` and ``psi4' = c sin x3 x4^2 - c cos x3 u``. The
    law makes ``psi4' = v`` for the linear outer loop ``v = -k . (psi(x) - psi(xf))``::

        u = (c sin x3 x4^2 - v) / (c cos_c x3)

    where ``cos_c x3`` is ``cos x3`` moved away from 0 to ``|cos_c x3| >= cos_min``, its sign
    kept, so that ``u`` is finite at every finite state. The approximate system's error then
    obeys ``e'''' + k4 e''' + k3 e'' + k2 e' + k1 e = 0``. The simulation saturates ``u`` at
    ``problem.umax``, as for every controller.

    Parameters
    ----------
    problem : Problem
        The problem to control, for the factories' common signature: the law reads ``alpha``,
        ``beta`` and ``xf`` of the problem it is run on.
    gains : array_like, optional
        ``(k1, k2, k3, k4)``, 4 finite numbers; default :data:`HAUSER_GAINS` =
        ``(7.007, 14.37, 11.24, 4.845)``, the paper's LQR gain ``K`` (Q = I, R = 1) mapped
        into ``psi``: ``k1 = -c K1``, ``k2 = -c K2``, ``k3 = K3``, ``k4 = K4`` with
        ``c = 0.7143 * 9.81``. Near ``xf = 0`` the law's linearisation is then that LQR law,
        so what sets the two apart is the nonlinear part. Poles about ``-0.977 +- 1.653i``,
        ``-1.011`` and ``-1.880``.
    cos_min : float
        Smallest ``|cos x3|`` divided by, in (0, 1]; default :data:`HAUSER_COS_MIN` = 0.1.

    Returns
    -------
    Hauser
        The controller; its law runs in the core (``_core.hauser``).

    Raises
    ------
    ValueError
        If there are not 4 gains, one is not finite, or ``cos_min`` is out of range.

    References
    ----------
    J. Hauser, S. Sastry and P. Kokotovic, "Nonlinear control via approximate input-output
    linearization: the ball and beam example", IEEE Trans. Automatic Control 37(3), 1992.
    """
    return Hauser(gains, cos_min)


def cascade_pd(
    problem: Problem, gains: npt.ArrayLike | None = None, theta_ref_max: float | None = None
) -> CascadePD:
    """The cascade PD of teaching labs: an outer ball-position loop, an inner beam-angle loop.

    In the deviations ``e = x - xf``, with ``c = alpha beta`` (near rest ``r'' ~ -c theta``)::

        theta_ref = clip((kp_r e1 + kd_r e2) / c, -theta_ref_max, theta_ref_max)
        u = kp_t (theta_ref - e3) - kd_t e4

    Unclipped and linearised, the closed loop's characteristic polynomial is
    ``s^4 + kd_t s^3 + kp_t s^2 + kp_t kd_r s + kp_t kp_r``; the outer loop's sign assumes a
    level target beam (``cos xf3 > 0``). The simulation saturates ``u`` at ``problem.umax``,
    as for every controller.

    Parameters
    ----------
    problem : Problem
        The problem to control; its ``theta_max``, if set, caps the default ``theta_ref_max``.
        The law reads ``alpha``, ``beta`` and ``xf`` of the problem it is run on.
    gains : array_like, optional
        ``(kp_r, kd_r, kp_t, kd_t)``, 4 finite numbers; default :data:`CASCADE_PD_GAINS` =
        ``(0.49, 0.98, 12.25, 4.9)``: each loop ``s^2 + 2 zeta omega s + omega^2`` with
        ``zeta = 0.7``, ``omega_r = 0.7`` rad/s outside and ``omega_t = 5 omega_r`` inside
        (the rule of thumb that lets the outer loop treat the inner one as instantaneous).
    theta_ref_max : float, optional
        Largest ``|theta_ref|``, rad, finite and > 0; default the smaller of
        :data:`CASCADE_PD_THETA_REF_MAX` = 0.5 and ``problem.theta_max``.

    Returns
    -------
    CascadePD
        The controller; its law runs in the core (``_core.cascade_pd``).

    Raises
    ------
    ValueError
        If there are not 4 gains, one is not finite, or ``theta_ref_max`` is out of range.
    """
    if theta_ref_max is None:
        limit = problem.theta_max
        theta_ref_max = min(CASCADE_PD_THETA_REF_MAX, math.inf if limit is None else limit)
    return CascadePD(gains, theta_ref_max)


def _replay(solution: Solution, start: float, stop: float) -> OpenLoop:
    """``solution``'s control on [start, stop], open loop in tau = t - start (see docs)."""
    if solution.method == "collocation":
        return OpenLoop(solution.t - start, np.array(solution.u))
    problem = solution.problem
    t = np.linspace(start, stop, max(3, math.ceil(_TABLE_DENSITY * (stop - start)) + 1))
    z = solution(t)
    dudt = -np.asarray(_core.hamiltonian_rhs(problem.to_core(), z.T), dtype=np.float64)[:, 7]
    return OpenLoop(t - start, -z[7] / (2.0 * problem.R), dudt / (2.0 * problem.R))


def optimal_open_loop(solution: Solution) -> OpenLoop:
    """The optimal control ``u(t)`` of ``solution`` replayed open loop.

    Shooting and hybrid solutions by cubic Hermite interpolation of ``u = -lambda4 / (2R)``
    and its derivative; a collocation solution by linear interpolation of its control.
    """
    return _replay(solution, 0.0, solution.problem.T)


def _default_solve(problem: Problem) -> Solution:
    return solve(problem, method=default_method(problem))


class RecedingHorizon(Controller):
    """Receding-horizon optimal feedback; see :func:`optimal_feedback`."""

    name = "optimal-feedback"

    def __init__(self, period: float, solver: Callable[[Problem], Solution] | None = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be a finite number > 0, got {period!r}")
        self.period = float(period)
        self._solver = _default_solve if solver is None else solver
        #: Re-solves made by the last run, and how many of them did not converge.
        self.solves = self.failed_solves = 0

    def run(
        self, problem: Problem, options: _core.SimulationOptions | None = None
    ) -> _core.SimulationResult:
        """Simulate each sampling interval on its own, under the replay of the held solution."""
        if options is None:
            options = simulation_options(problem)
        horizon = problem.T
        ticks = range(math.floor(horizon / self.period) + 1)
        samples = [k * self.period for k in ticks if horizon - k * self.period > 1e-12 * horizon]
        samples.append(horizon)
        self.solves = self.failed_solves = 0
        held: Solution | None = None
        held_at = 0.0
        parts: list[_core.SimulationResult] = []
        x = np.array(problem.x0)
        for start, stop in zip(samples[:-1], samples[1:]):
            if held is None or horizon - start > HOLD_WINDOW:
                candidate = self._solver(problem.replace(x0=x, T=horizon - start))
                self.solves += 1
                self.failed_solves += not candidate.converged
                if candidate.converged:
                    held, held_at = candidate, start
                elif held is None:
                    raise RuntimeError(
                        f"optimal-feedback: the first solve failed: {candidate.message}"
                    )
            law = _replay(held, start - held_at, stop - held_at).law(problem)
            parts.append(
                _core.simulate(problem.replace(x0=x, T=stop - start).to_core(), law, options)
            )
            if not parts[-1].completed:
                break
            x = np.array(parts[-1].x[-1])
        return _core.join_simulations(parts, samples[: len(parts)])


def optimal_feedback(
    period: float = 0.5, solver: Callable[[Problem], Solution] | None = None
) -> RecedingHorizon:
    """Receding-horizon (shrinking to T) optimal feedback.

    At each ``t_k = k * period`` the optimal problem is re-solved from the state reached over
    ``[t_k, T]`` and its control applied open loop until ``t_{k+1}``, each interval its own
    simulation. Within :data:`HOLD_WINDOW` of ``T``, and after a re-solve that fails, the
    last solution is held.

    Parameters
    ----------
    period : float
        Sampling period in seconds, > 0.
    solver : callable, optional
        ``Solution = solver(problem)``; default :func:`ballbeam_cpp.solve` (shooting, or
        collocation when the problem has limits).

    Returns
    -------
    RecedingHorizon
        The controller; its ``run`` raises RuntimeError if the first solve fails.

    Raises
    ------
    ValueError
        If ``period`` is not a finite number > 0.
    """
    return RecedingHorizon(period, solver)
