"""CasADi Opti + Ipopt peer for the Hermite-Simpson collocation benchmark.

This module transcribes the ball-and-beam optimal control problem of Palmer and Feng
(1999) with *separated* Hermite-Simpson collocation on a uniform mesh and solves it
with CasADi's ``Opti`` stack and Ipopt (exact Hessian, MUMPS). It is the peer that
the C++ Hermite-Simpson solver is benchmarked against: same transcription, same mesh,
same initial guess, same Ipopt tolerance.

CasADi is an optional, benchmark-only dependency (the ``[bench]`` extra, which
``tools/setup.sh`` installs); it is imported lazily, so importing this module works without
it and only calling :func:`solve_hermite_simpson` or :func:`prepare_hermite_simpson` fails
(with an ``ImportError`` that says how to install it).

Problem, with state ``x = [r, r', theta, theta']`` and control ``u``::

    x1' = x2,  x2' = alpha (x1 x4^2 - beta sin x3),  x3' = x4,  x4' = u,
    J = int_0^T sum_i Q_i (x_i - xf_i)^2 + R u^2 dt,  x(0) = x0,  x(T) = xf.

Costate sign convention: the paper uses ``H = L + lambda^T f`` (so ``u = -lambda_4 / 2``
for ``R = 1``). CasADi's multipliers belong to the Lagrangian ``J + mu^T g``; with the
initial condition written as ``g = x_0 - x0 = 0`` its multiplier approximates
``-lambda(0)`` (observed error ``O(h^4)`` on the paper case), so
:func:`solve_hermite_simpson` returns its negative as ``lambda0``. The multipliers of the
first Simpson defect and midpoint constraint are each only ``O(h)`` from ``-lambda(0)``
and ``0``, and ``-2 R u_0`` only ``O(h^2)`` from ``lambda_4(0)``: neither is used.

Two timings of the same NLP. :func:`solve_hermite_simpson` builds an ``Opti`` problem and
solves it: its ``solve_time_s`` is the wall time of ``opti.solve()``, which includes CasADi
building the ``nlpsol`` (symbolic derivatives, sparsity) on the first call, not only Ipopt.
:func:`prepare_hermite_simpson` builds the same transcription and its ``nlpsol`` once; each
:meth:`PreparedSolve.solve` then times only the solver call (Ipopt and CasADi's derivative
evaluations), from the same starting point with no warm start.

Usage::

    .venv/bin/python tools/casadi_peer.py [--repeats 5]

prints the paper-case convergence table (cost and ``lambda(0)`` errors against the
paper, Ipopt iterations, median Opti build and solve times, median solve time of the
prebuilt ``nlpsol``) and a ``umax = 1.5`` run.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np

ArrayLike = Union[float, Sequence[float], np.ndarray]

#: The paper's problem: alpha, beta, T, x0, xf, Q, R.
PAPER_PROBLEM: dict[str, Any] = {
    "alpha": 0.7143,
    "beta": 9.81,
    "T": 6.0,
    "x0": [2.0, 0.0, 0.0, 0.0],
    "xf": [0.0, 0.0, 0.0, 0.0],
    "Q": [1.0, 1.0, 1.0, 1.0],
    "R": 1.0,
}
#: COLNEW's lambda(0) for the paper's problem (z(0)[4:], paper section 4).
PAPER_LAMBDA0 = np.array([8.525772371443, 6.960732795714, -22.53455679375, -4.002366083995])
#: The paper's optimal cost J*.
PAPER_COST = 8.36495000092


def _ipopt_options(tol: float) -> dict[str, Any]:
    """Ipopt's options for both timings: exact Hessian (the default), MUMPS, silent."""
    return {"tol": tol, "print_level": 0, "sb": "yes", "linear_solver": "mumps"}


def _import_casadi() -> Any:
    """Import CasADi, failing with an installation hint.

    Returns
    -------
    module
        The ``casadi`` module.

    Raises
    ------
    ImportError
        If CasADi is not installed.
    """
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "tools/casadi_peer.py needs CasADi (an optional, benchmark-only dependency); "
            'install the [bench] extra: `.venv/bin/pip install ".[bench]"` (tools/setup.sh does)'
        ) from exc
    return casadi


def _vec4(value: ArrayLike, name: str) -> np.ndarray:
    """Broadcast a scalar or length-4 sequence to a float array of shape (4,).

    Parameters
    ----------
    value : float or array_like
        Scalar or four values.
    name : str
        Argument name, for the error message.

    Returns
    -------
    numpy.ndarray
        Array of shape (4,).

    Raises
    ------
    ValueError
        If ``value`` is neither a scalar nor of length 4.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(4, float(arr))
    if arr.shape != (4,):
        raise ValueError(f"{name} must be a scalar or have 4 entries, got shape {arr.shape}")
    return arr


@dataclass
class _Transcription:
    """An ``Opti`` problem with its starting point set, and the handles the results need."""

    opti: Any
    X: Any  # states at the mesh points, (4, N+1)
    U: Any  # controls at the mesh points, (1, N+1)
    init_con: Any  # x_0 - x0 = 0, whose multiplier is -lambda(0)
    intervals: int


def _transcribe(
    ca: Any,
    alpha: float,
    beta: float,
    T: float,
    x0: ArrayLike,
    xf: ArrayLike,
    Q: ArrayLike,
    R: float,
    intervals: int,
    umax: float | None,
    theta_max: float | None,
    r_max: float | None,
) -> _Transcription:
    """The separated Hermite-Simpson NLP as an ``Opti`` problem, starting point set.

    The arguments are those of :func:`solve_hermite_simpson`; the starting point is the
    straight line from ``x0`` to ``xf`` with ``u = 0``.

    Raises
    ------
    ValueError
        If an argument is out of range.
    """
    n = int(intervals)
    if n < 1:
        raise ValueError(f"intervals must be >= 1, got {intervals}")
    if not T > 0:
        raise ValueError(f"T must be > 0, got {T}")
    x0v, xfv, qv = _vec4(x0, "x0"), _vec4(xf, "xf"), _vec4(Q, "Q")
    h = T / n

    opti = ca.Opti()
    X = opti.variable(4, n + 1)
    U = opti.variable(1, n + 1)
    Xm = opti.variable(4, n)
    Um = opti.variable(1, n)

    def f(x: Any, u: Any) -> Any:
        """Right-hand side, column-wise on a (4, K) state matrix and (1, K) control."""
        return ca.vertcat(
            x[1, :],
            alpha * (x[0, :] * x[3, :] ** 2 - beta * ca.sin(x[2, :])),
            x[3, :],
            u,
        )

    def running_cost(x: Any, u: Any) -> Any:
        """Running cost, column-wise; returns a (1, K) row."""
        dx = x - ca.DM(xfv)
        return ca.mtimes(ca.DM(qv).T, dx**2) + R * u**2

    fk = f(X, U)
    fm = f(Xm, Um)
    xa, xb = X[:, :-1], X[:, 1:]
    fa, fb = fk[:, :-1], fk[:, 1:]
    opti.subject_to(xb - xa - h / 6 * (fa + 4 * fm + fb) == 0)
    opti.subject_to(Xm - (xa + xb) / 2 - h / 8 * (fa - fb) == 0)
    init_con = X[:, 0] - ca.DM(x0v) == 0
    opti.subject_to(init_con)
    opti.subject_to(X[:, n] - ca.DM(xfv) == 0)
    if umax is not None:
        opti.subject_to(opti.bounded(-umax, U, umax))
        opti.subject_to(opti.bounded(-umax, Um, umax))
    if theta_max is not None:
        opti.subject_to(opti.bounded(-theta_max, X[2, :], theta_max))
        opti.subject_to(opti.bounded(-theta_max, Xm[2, :], theta_max))
    if r_max is not None:
        opti.subject_to(opti.bounded(-r_max, X[0, :], r_max))
        opti.subject_to(opti.bounded(-r_max, Xm[0, :], r_max))

    lk = running_cost(X, U)
    lm = running_cost(Xm, Um)
    opti.minimize(h / 6 * (ca.sum2(lk[:, :-1]) + 4 * ca.sum2(lm) + ca.sum2(lk[:, 1:])))

    s = np.linspace(0.0, 1.0, n + 1)
    x_guess = x0v[:, None] + (xfv - x0v)[:, None] * s[None, :]
    opti.set_initial(X, x_guess)
    opti.set_initial(Xm, 0.5 * (x_guess[:, :-1] + x_guess[:, 1:]))
    opti.set_initial(U, 0.0)
    opti.set_initial(Um, 0.0)
    return _Transcription(opti, X, U, init_con, n)


def solve_hermite_simpson(
    alpha: float,
    beta: float,
    T: float,
    x0: ArrayLike,
    xf: ArrayLike,
    Q: ArrayLike,
    R: float,
    intervals: int,
    tol: float = 1e-10,
    umax: float | None = None,
    theta_max: float | None = None,
    r_max: float | None = None,
) -> dict[str, Any]:
    """Solve the ball-and-beam problem by separated Hermite-Simpson collocation in CasADi.

    Parameters
    ----------
    alpha, beta : float
        Model parameters (``x2' = alpha (x1 x4^2 - beta sin x3)``).
    T : float
        Final time (> 0).
    x0, xf : float or array_like
        Initial and target state (scalar or 4 values); ``x(T) = xf`` is imposed.
    Q : float or array_like
        State weights (scalar or 4 values) on ``(x_i - xf_i)^2``.
    R : float
        Control weight on ``u^2``.
    intervals : int
        Number ``N`` of uniform mesh intervals.
    tol : float, optional
        Ipopt ``tol``.
    umax : float, optional
        Bound ``|u| <= umax`` at mesh points and midpoints.
    theta_max : float, optional
        Bound ``|x3| <= theta_max`` at mesh points and midpoints.
    r_max : float, optional
        Bound ``|x1| <= r_max`` at mesh points and midpoints.

    Returns
    -------
    dict
        ``cost`` (Simpson-rule objective), ``t`` (mesh, shape (N+1,)), ``x`` (4, N+1),
        ``u`` (N+1,), ``lambda0`` (4,) estimate of the initial costate in the paper's
        convention ``H = L + lambda^T f`` (minus the multiplier of ``x_0 = x0``),
        ``success`` (bool), ``status`` (Ipopt return status), ``iterations`` (int),
        ``solve_time_s`` (wall time of ``opti.solve()`` only) and ``build_time_s``
        (wall time to build the ``Opti`` problem). On failure the values are Ipopt's
        last iterate.

    Raises
    ------
    ImportError
        If CasADi is not installed.
    ValueError
        If an argument is out of range.
    """
    ca = _import_casadi()
    t_build = time.perf_counter()
    hs = _transcribe(ca, alpha, beta, T, x0, xf, Q, R, intervals, umax, theta_max, r_max)
    opti, X, U, init_con, n = hs.opti, hs.X, hs.U, hs.init_con, hs.intervals
    opti.solver("ipopt", {"print_time": False}, _ipopt_options(tol))
    build_time = time.perf_counter() - t_build

    t_solve = time.perf_counter()
    try:
        sol: Any = opti.solve()
        success = True
    except RuntimeError:
        sol = opti.debug
        success = False
    solve_time = time.perf_counter() - t_solve

    stats = opti.stats()
    success = success and bool(stats.get("success", False))
    x_val = np.asarray(sol.value(X), dtype=float).reshape(4, n + 1)
    u_val = np.asarray(sol.value(U), dtype=float).reshape(n + 1)
    mu0 = np.asarray(sol.value(opti.dual(init_con)), dtype=float).reshape(4)
    return {
        "cost": float(sol.value(opti.f)),
        "t": np.linspace(0.0, T, n + 1),
        "x": x_val,
        "u": u_val,
        "lambda0": -mu0,
        "success": success,
        "status": str(stats.get("return_status", "unknown")),
        "iterations": int(stats.get("iter_count", -1)),
        "solve_time_s": solve_time,
        "build_time_s": build_time,
    }


class PreparedSolve:
    """The Hermite-Simpson NLP of :func:`solve_hermite_simpson` with its ``nlpsol`` built.

    Built by :func:`prepare_hermite_simpson`: the same ``Opti`` transcription, starting point
    and Ipopt options, handed to ``nlpsol`` once. :meth:`solve` then runs only the solver,
    cold (no warm start) from the same starting point every time, so its time is Ipopt's
    plus CasADi's evaluations of the derivatives, without the symbolic work of the build.
    """

    def __init__(self, ca: Any, hs: _Transcription, T: float, tol: float) -> None:
        opti = hs.opti
        self._n = hs.intervals
        self._T = T
        self._solver = ca.nlpsol(
            "hermite_simpson",
            "ipopt",
            {"x": opti.x, "f": opti.f, "g": opti.g},
            {"print_time": False, "ipopt": _ipopt_options(tol)},
        )
        self._start = {
            "x0": opti.value(opti.x, opti.initial()),
            "lbg": ca.evalf(opti.lbg),
            "ubg": ca.evalf(opti.ubg),
        }
        # The answer's pieces as functions of the NLP's unknowns and multipliers.
        self._unpack = ca.Function("unpack", [opti.x], [hs.X, hs.U, opti.f])
        self._mu0 = ca.Function("mu0", [opti.lam_g], [opti.dual(hs.init_con)])

    def solve(self) -> dict[str, Any]:
        """Run the prebuilt solver once.

        Returns
        -------
        dict
            The keys of :func:`solve_hermite_simpson`'s result but ``build_time_s``;
            ``solve_time_s`` is the wall time of the ``nlpsol`` call alone.
        """
        t_solve = time.perf_counter()
        out = self._solver(**self._start)
        solve_time = time.perf_counter() - t_solve
        stats = self._solver.stats()
        x_val, u_val, cost = self._unpack(out["x"])
        n = self._n
        return {
            "cost": float(cost),
            "t": np.linspace(0.0, self._T, n + 1),
            "x": np.asarray(x_val, dtype=float).reshape(4, n + 1),
            "u": np.asarray(u_val, dtype=float).reshape(n + 1),
            "lambda0": -np.asarray(self._mu0(out["lam_g"]), dtype=float).reshape(4),
            "success": bool(stats.get("success", False)),
            "status": str(stats.get("return_status", "unknown")),
            "iterations": int(stats.get("iter_count", -1)),
            "solve_time_s": solve_time,
        }


def prepare_hermite_simpson(
    alpha: float,
    beta: float,
    T: float,
    x0: ArrayLike,
    xf: ArrayLike,
    Q: ArrayLike,
    R: float,
    intervals: int,
    tol: float = 1e-10,
    umax: float | None = None,
    theta_max: float | None = None,
    r_max: float | None = None,
) -> PreparedSolve:
    """Build the NLP of :func:`solve_hermite_simpson` and its ``nlpsol`` once.

    Parameters
    ----------
    alpha, beta, T, x0, xf, Q, R, intervals, tol, umax, theta_max, r_max
        As for :func:`solve_hermite_simpson`.

    Returns
    -------
    PreparedSolve
        Whose :meth:`PreparedSolve.solve` times the solver call alone.

    Raises
    ------
    ImportError
        If CasADi is not installed.
    ValueError
        If an argument is out of range.
    """
    ca = _import_casadi()
    hs = _transcribe(ca, alpha, beta, T, x0, xf, Q, R, intervals, umax, theta_max, r_max)
    return PreparedSolve(ca, hs, T, tol)


def convergence_table(
    meshes: Sequence[int] = (50, 100, 200, 400), repeats: int = 5, tol: float = 1e-10
) -> list[dict[str, Any]]:
    """Solve the paper's problem on several meshes and compare with the paper.

    Parameters
    ----------
    meshes : sequence of int, optional
        Interval counts ``N``.
    repeats : int, optional
        Number of solves per mesh; the median ``solve_time_s`` is reported.
    tol : float, optional
        Ipopt ``tol``.

    Returns
    -------
    list of dict
        Per mesh: ``N``, ``cost``, ``cost_err`` (``|J - J*|``), ``cost_order``
        (``log2`` of the ratio to the previous mesh's error, NaN for the first; exact
        only when successive ``N`` double), ``lambda0_rel_err`` (max-norm relative error
        of ``lambda0`` against the paper), ``iterations``, ``solve_time_s`` (median),
        ``build_time_s`` (median), ``success`` and ``status`` of the ``Opti`` solves, and
        the same for the prebuilt ``nlpsol`` (:func:`prepare_hermite_simpson`):
        ``nlpsol_time_s`` (median of its solver calls), ``nlpsol_cost_err``,
        ``nlpsol_lambda0_rel_err``, ``nlpsol_iterations`` and ``nlpsol_success``.
    """
    rows: list[dict[str, Any]] = []
    prev: tuple[int, float] | None = None
    for n in meshes:
        runs = [
            solve_hermite_simpson(**PAPER_PROBLEM, intervals=n, tol=tol) for _ in range(repeats)
        ]
        prepared = prepare_hermite_simpson(**PAPER_PROBLEM, intervals=n, tol=tol)
        nlpsol_runs = [prepared.solve() for _ in range(repeats)]
        res, alone = runs[0], nlpsol_runs[0]
        err = abs(res["cost"] - PAPER_COST)
        order = math.nan
        if prev is not None and err > 0 and prev[1] > 0:
            order = math.log(prev[1] / err) / math.log(n / prev[0])
        prev = (n, err)
        lam_err = _lambda0_error(res["lambda0"])
        rows.append(
            {
                "N": n,
                "cost": res["cost"],
                "cost_err": err,
                "cost_order": order,
                "lambda0_rel_err": lam_err,
                "iterations": res["iterations"],
                "solve_time_s": statistics.median(r["solve_time_s"] for r in runs),
                "build_time_s": statistics.median(r["build_time_s"] for r in runs),
                "success": all(r["success"] for r in runs),
                "status": res["status"],
                "nlpsol_time_s": statistics.median(r["solve_time_s"] for r in nlpsol_runs),
                "nlpsol_cost_err": abs(alone["cost"] - PAPER_COST),
                "nlpsol_lambda0_rel_err": _lambda0_error(alone["lambda0"]),
                "nlpsol_iterations": alone["iterations"],
                "nlpsol_success": all(r["success"] for r in nlpsol_runs),
            }
        )
    return rows


def _lambda0_error(lambda0: np.ndarray) -> float:
    """Max-norm error of ``lambda0`` against the paper's, relative to its max-norm."""
    return float(np.max(np.abs(lambda0 - PAPER_LAMBDA0)) / np.max(np.abs(PAPER_LAMBDA0)))


def main(argv: Sequence[str] | None = None) -> int:
    """Print the paper-case convergence table and a ``umax = 1.5`` run.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 if every solve converged, 1 otherwise.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="solves per mesh (median time)")
    parser.add_argument("--tol", type=float, default=1e-10, help="Ipopt tol")
    args = parser.parse_args(argv)

    casadi = _import_casadi()
    print(f"CasADi {casadi.__version__}, Ipopt tol={args.tol:g}, median of {args.repeats}")
    rows = convergence_table(repeats=args.repeats, tol=args.tol)
    print(
        f"{'N':>5} {'cost':>16} {'|J-J*|':>10} {'order':>6} {'lam0 rel':>10} "
        f"{'iter':>5} {'solve ms':>9} {'build ms':>9} {'nlpsol ms':>9}  status"
    )
    for r in rows:
        print(
            f"{r['N']:>5} {r['cost']:>16.12f} {r['cost_err']:>10.3e} {r['cost_order']:>6.2f} "
            f"{r['lambda0_rel_err']:>10.3e} {r['iterations']:>5} "
            f"{1e3 * r['solve_time_s']:>9.2f} {1e3 * r['build_time_s']:>9.2f} "
            f"{1e3 * r['nlpsol_time_s']:>9.2f}  {r['status']}"
        )
        if (r["nlpsol_cost_err"], r["nlpsol_lambda0_rel_err"], r["nlpsol_iterations"]) != (
            r["cost_err"],
            r["lambda0_rel_err"],
            r["iterations"],
        ):
            print(
                f"      nlpsol differs: |J-J*| {r['nlpsol_cost_err']:.3e}, lam0 rel "
                f"{r['nlpsol_lambda0_rel_err']:.3e}, {r['nlpsol_iterations']} iterations"
            )
    ok = all(r["success"] and r["nlpsol_success"] for r in rows)

    bounded = solve_hermite_simpson(**PAPER_PROBLEM, intervals=200, tol=args.tol, umax=1.5)
    print(
        f"umax=1.5, N=200: cost={bounded['cost']:.10f}  max|u|={np.max(np.abs(bounded['u'])):.6f}"
        f"  iter={bounded['iterations']}  solve={1e3 * bounded['solve_time_s']:.2f} ms"
        f"  {bounded['status']}"
    )
    return 0 if ok and bounded["success"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
