"""Pure-scipy reference solver for the ball-and-beam optimal control problem.

This module is independent of ``ballbeam_cpp``: it restates the problem from the
paper (Palmer & Feng 1999, eqs. (1), (4)-(11)) in its general weighted form and
solves the state/costate two-point boundary-value problem with
:func:`scipy.integrate.solve_bvp`, so the tests and the benchmark have a second,
independently written solver to compare against.

Problem (z = [x, lambda], 8 components)::

    x1' = x2
    x2' = alpha (x1 x4^2 - beta sin x3)
    x3' = x4
    x4' = u,                     u = -lambda4 / (2 R)          (paper eq. (10))
    lambda' = -2 diag(Q) (x - xf) - (df/dx)^T lambda           (paper eqs. (7)-(8))
    x(0) = x0,  x(T) = xf
    J = int_0^T  sum_i Q_i (x_i - xf_i)^2 + R u^2  dt          (paper eq. (4))

Written out, the costate equations are::

    lambda1' = -2 Q1 (x1 - xf1) - alpha x4^2 lambda2
    lambda2' = -2 Q2 (x2 - xf2) - lambda1
    lambda3' = -2 Q3 (x3 - xf3) + alpha beta cos(x3) lambda2
    lambda4' = -2 Q4 (x4 - xf4) - 2 alpha x1 x4 lambda2 - lambda3

With Q = (1, 1, 1, 1), R = 1, xf = 0 this is the paper's system (11).

How it is solved:

1. An initial guess from the linear-quadratic problem obtained by linearising the
   dynamics about (xf, u = 0); that BVP is linear, so ``solve_bvp`` solves it (to a
   loose 1e-6) in one Newton step per mesh from a straight-line guess.
2. The nonlinear BVP from that guess, with analytic ``fun_jac`` and ``bc_jac``.
3. If that fails, a continuation in the initial state, x0(s) = xf + s (x0 - xf),
   s -> 1, each step warm-started from the previous solution.

The cost J is then computed by Gauss-Legendre quadrature of the running cost on
each mesh interval of the collocation solution's dense (C1 piecewise-cubic)
output, which is accurate to the same O(h^4) order as the collocation itself.

``solve_bvp``'s ``tol`` bounds the relative collocation residual
``|z' - F(z)| / (1 + |F(z)|)`` (RMS on each mesh interval), not the error of z
itself. Meeting tol = 1e-10 takes meshes of 6,000-17,000 nodes here, on which the
fourth-order scheme leaves z(0) within ~1e-13 relative of the exact solution (see
``CASES``): far better than the residual bound suggests. Tighter tolerances do not
work reliably: the residual has a rounding floor near 1e-11.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_bvp

__all__ = [
    "CASES",
    "PAPER_COST",
    "PAPER_PROBLEM",
    "PAPER_Z0",
    "cost_by_quadrature",
    "reference_solve",
    "resolve_on_halved_mesh",
]

#: The paper's problem (Section 2 and Section 4).
PAPER_PROBLEM = {
    "alpha": 0.7143,
    "beta": 9.81,
    "T": 6.0,
    "x0": (2.0, 0.0, 0.0, 0.0),
    "xf": (0.0, 0.0, 0.0, 0.0),
    "Q": (1.0, 1.0, 1.0, 1.0),
    "R": 1.0,
}

#: z(0) returned by COLNEW in the paper (Section 4), 13 significant digits.
PAPER_Z0 = np.array(
    [2.0, 0.0, 0.0, 0.0, 8.525772371443, 6.960732795714, -22.53455679375, -4.002366083995]
)

#: Optimal cost J* for the paper's problem (project reference value).
PAPER_COST = 8.36495000092


def _case(**changes):
    problem = dict(PAPER_PROBLEM)
    problem.update(changes)
    return problem


#: Problems on which ``reference_solve`` converges reliably from the LQ guess (no
#: continuation needed), used by the cross-check tests.  For each, the z(0) from
#: tol = 1e-10 differs from a re-solve on the mesh with every interval halved by at most
#: 1e-12 absolute (2e-14 relative), and from tol = 1e-9 by at most 6.4e-12; the cost by
#: at most 1.5e-13 and 1.1e-12 (measured with scipy 1.17).  tol = 1e-11 is past what
#: solve_bvp reaches reliably here: the relative collocation residual has a rounding
#: floor near 1e-11 (eps |z| / h with |z| ~ 50 and h ~ 5e-4), and on T = 3 the mesh
#: refinement then diverges until SuperLU runs out of memory.
CASES = {
    "paper": _case(),
    "short_horizon": _case(T=3.0),
    "long_horizon": _case(T=12.0),
    "mixed_x0": _case(x0=(-1.5, 0.4, 0.1, -0.2)),
    "heavy_weights": _case(Q=(10.0, 1.0, 1.0, 1.0), R=0.1),
    "alpha_beta": _case(alpha=5.0 / 7.0, beta=9.0),
    "offset_target": _case(xf=(1.0, 0.0, 0.0, 0.0)),
    "combined": _case(
        T=8.0, x0=(-1.5, 0.4, 0.1, -0.2), xf=(1.0, 0.0, 0.0, 0.0), Q=(10.0, 1.0, 1.0, 1.0), R=0.1
    ),
}

# Gauss-Legendre rule used for the cost quadrature on each mesh interval. The
# dense output is a cubic on each interval, so the running cost there is a polynomial
# of degree 6, which 4 points integrate exactly.
_GAUSS_POINTS = 4


class _Model:
    """The state/costate vector field, its Jacobian and the boundary conditions."""

    def __init__(self, alpha, beta, x0, xf, Q, R):
        self.alpha = float(alpha)
        self.beta = float(beta)
        self.x0 = np.asarray(x0, dtype=float).reshape(4)
        self.xf = np.asarray(xf, dtype=float).reshape(4)
        self.Q = np.asarray(Q, dtype=float).reshape(4)
        self.R = float(R)

    # -- nonlinear Hamiltonian system -------------------------------------------------
    def fun(self, t, z):
        a, b, R = self.alpha, self.beta, self.R
        x1, x2, x3, x4, l1, l2, l3, l4 = z
        dx = z[:4] - self.xf[:, None]
        q2 = 2.0 * self.Q[:, None] * dx
        return np.vstack(
            (
                x2,
                a * (x1 * x4**2 - b * np.sin(x3)),
                x4,
                -l4 / (2.0 * R),
                -q2[0] - a * x4**2 * l2,
                -q2[1] - l1,
                -q2[2] + a * b * np.cos(x3) * l2,
                -q2[3] - 2.0 * a * x1 * x4 * l2 - l3,
            )
        )

    def fun_jac(self, t, z):
        a, b, R, Q = self.alpha, self.beta, self.R, self.Q
        x1, x3, x4, l2 = z[0], z[2], z[3], z[5]
        m = z.shape[1]
        J = np.zeros((8, 8, m))
        J[0, 1] = 1.0
        J[1, 0] = a * x4**2
        J[1, 2] = -a * b * np.cos(x3)
        J[1, 3] = 2.0 * a * x1 * x4
        J[2, 3] = 1.0
        J[3, 7] = -1.0 / (2.0 * R)
        J[4, 0] = -2.0 * Q[0]
        J[4, 3] = -2.0 * a * x4 * l2
        J[4, 5] = -a * x4**2
        J[5, 1] = -2.0 * Q[1]
        J[5, 4] = -1.0
        J[6, 2] = -2.0 * Q[2] - a * b * np.sin(x3) * l2
        J[6, 5] = a * b * np.cos(x3)
        J[7, 0] = -2.0 * a * x4 * l2
        J[7, 3] = -2.0 * Q[3] - 2.0 * a * x1 * l2
        J[7, 5] = -2.0 * a * x1 * x4
        J[7, 6] = -1.0
        return J

    # -- linear-quadratic approximation about (xf, u = 0) ------------------------------
    def _lq_matrices(self):
        """Return (M, c) with z' = M z + c the LQ Hamiltonian system (z = [x, lambda])."""
        a, b, R, Q, xf = self.alpha, self.beta, self.R, self.Q, self.xf
        A = np.zeros((4, 4))
        A[0, 1] = 1.0
        A[1, 0] = a * xf[3] ** 2
        A[1, 2] = -a * b * np.cos(xf[2])
        A[1, 3] = 2.0 * a * xf[0] * xf[3]
        A[2, 3] = 1.0
        f0 = np.array([xf[1], a * (xf[0] * xf[3] ** 2 - b * np.sin(xf[2])), xf[3], 0.0])
        M = np.zeros((8, 8))
        M[:4, :4] = A
        M[3, 7] = -1.0 / (2.0 * R)
        M[4:, :4] = -2.0 * np.diag(Q)
        M[4:, 4:] = -A.T
        # x' = f0 + A (x - xf) - B B^T lambda / (2R)  =>  constant term f0 - A xf;
        # lambda' = -2 Q (x - xf) - A^T lambda       =>  constant term 2 Q xf.
        c = np.concatenate((f0 - A @ xf, 2.0 * Q * xf))
        return M, c

    def bc(self, za, zb, x0):
        return np.concatenate((za[:4] - x0, zb[:4] - self.xf))

    @staticmethod
    def bc_jac(za, zb):
        dza = np.zeros((8, 8))
        dzb = np.zeros((8, 8))
        dza[:4, :4] = np.eye(4)
        dzb[4:, :4] = np.eye(4)
        return dza, dzb

    def running_cost(self, z):
        dx = z[:4] - self.xf[:, None]
        return np.sum(self.Q[:, None] * dx**2, axis=0) + z[7] ** 2 / (4.0 * self.R)


def cost_by_quadrature(sol, mesh, Q, xf, R, points=_GAUSS_POINTS):
    """Integrate the running cost of a ``solve_bvp`` solution over its mesh.

    Parameters
    ----------
    sol : callable
        Dense output ``sol(t) -> (8, m)`` (``res.sol`` of ``solve_bvp``).
    mesh : ndarray
        The solution's mesh (``res.x``); the dense output is a cubic on each
        interval, so a Gauss-Legendre rule per interval avoids integrating across
        its C1 joins.
    Q, xf, R
        Weights and target of the running cost sum Q_i (x_i - xf_i)^2 + R u^2,
        with u = -lambda4 / (2R).
    points : int
        Gauss-Legendre points per mesh interval.

    Returns
    -------
    float
        J = int_0^T L dt.
    """
    Q = np.asarray(Q, dtype=float).reshape(4, 1)
    xf = np.asarray(xf, dtype=float).reshape(4, 1)
    nodes, weights = np.polynomial.legendre.leggauss(points)
    left, right = mesh[:-1], mesh[1:]
    half = 0.5 * (right - left)
    t = (0.5 * (left + right))[:, None] + half[:, None] * nodes[None, :]
    z = sol(t.ravel())
    L = np.sum(Q * (z[:4] - xf) ** 2, axis=0) + z[7] ** 2 / (4.0 * float(R))
    return float(np.sum(half[:, None] * weights[None, :] * L.reshape(t.shape)))


def _solve(model, x0, t, z, tol, bc_tol, max_nodes):
    return solve_bvp(
        model.fun,
        lambda za, zb: model.bc(za, zb, x0),
        t,
        z,
        fun_jac=model.fun_jac,
        bc_jac=lambda za, zb: model.bc_jac(za, zb),
        tol=tol,
        bc_tol=bc_tol,
        max_nodes=max_nodes,
    )


def _lq_guess(model, T, initial_nodes, max_nodes):
    """Solve the linear-quadratic BVP (linearised dynamics) for an initial guess."""
    M, c = model._lq_matrices()
    t = np.linspace(0.0, T, initial_nodes)
    z = np.zeros((8, t.size))
    z[:4] = model.xf[:, None] + np.outer(model.x0 - model.xf, 1.0 - t / T)

    def fun(_t, zz):
        return M @ zz + c[:, None]

    def fun_jac(_t, zz):
        return np.broadcast_to(M[:, :, None], (8, 8, zz.shape[1])).copy()

    # A loose tolerance is enough for a starting guess; the BVP is linear, so its
    # Newton iteration converges in one step on every mesh.
    return solve_bvp(
        fun,
        lambda za, zb: model.bc(za, zb, model.x0),
        t,
        z,
        fun_jac=fun_jac,
        bc_jac=lambda za, zb: model.bc_jac(za, zb),
        tol=1e-6,
        max_nodes=max_nodes,
    )


def _result(model, res, continuation_steps):
    return {
        "z0": res.y[:, 0].copy(),
        "cost": cost_by_quadrature(res.sol, res.x, model.Q, model.xf, model.R),
        "sol": res,
        "success": bool(res.success),
        "niter": int(res.niter),
        "nodes": int(res.x.size),
        "continuation_steps": continuation_steps,
        "message": res.message,
    }


def reference_solve(
    alpha,
    beta,
    T,
    x0,
    xf,
    Q,
    R,
    tol=1e-10,
    *,
    bc_tol=None,
    max_nodes=1_000_000,
    initial_nodes=101,
    continuation_tol=1e-6,
):
    """Solve the ball-and-beam optimal control BVP with ``scipy.integrate.solve_bvp``.

    Parameters
    ----------
    alpha, beta, T : float
        Model constants and the final time.
    x0, xf, Q : array_like, shape (4,)
        Initial state, target state, diagonal state weights.
    R : float
        Control weight.
    tol : float
        ``solve_bvp`` tolerance on the relative collocation residual.
    bc_tol : float, optional
        Tolerance on the boundary residuals (default: ``tol``; the boundary
        conditions are linear, so they hold to rounding error anyway).
    max_nodes : int
        Mesh size limit passed to ``solve_bvp``.
    initial_nodes : int
        Size of the uniform mesh of the LQ initial guess.
    continuation_tol : float
        Tolerance of the intermediate continuation steps (used only if the
        direct solve from the LQ guess fails).

    Returns
    -------
    dict
        ``z0`` (8,) state and costate at t = 0; ``cost`` J by quadrature;
        ``sol`` the ``solve_bvp`` result (``sol.sol(t)`` dense output, ``sol.x``
        mesh, ``sol.y`` values); ``success``; ``niter`` (mesh-refinement
        iterations of the final solve); ``nodes`` (final mesh size);
        ``continuation_steps`` (0 when the LQ guess sufficed); ``message``.
    """
    model = _Model(alpha, beta, x0, xf, Q, R)
    T = float(T)
    if bc_tol is None:
        bc_tol = tol

    guess = _lq_guess(model, T, initial_nodes, max_nodes)
    res = _solve(model, model.x0, guess.x, guess.y, tol, bc_tol, max_nodes)
    steps = 0
    if not res.success:
        # Continuation in the initial state from the target, where the LQ guess
        # is accurate; the step is halved on failure and grown on success.
        s, ds = 0.0, 0.25
        t, z = guess.x, guess.y
        while s < 1.0:
            s_try = min(1.0, s + ds)
            x0_s = model.xf + s_try * (model.x0 - model.xf)
            step_tol = tol if s_try == 1.0 else continuation_tol
            trial = _solve(model, x0_s, t, z, step_tol, max(bc_tol, step_tol), max_nodes)
            steps += 1
            if trial.success:
                s, t, z, res = s_try, trial.x, trial.y, trial
                ds = min(2.0 * ds, 1.0)
            else:
                ds *= 0.5
                if ds < 1e-3:
                    res = trial
                    break

    return _result(model, res, steps)


def resolve_on_halved_mesh(previous, alpha, beta, T, x0, xf, Q, R, tol=1e-10):
    """Re-solve on the mesh of ``previous`` with every interval halved (an error estimate).

    The collocation scheme is fourth order at the nodes, so the difference between the
    two solutions' z(0) is about 15/16 of the error of ``previous`` (Richardson).

    Parameters
    ----------
    previous : dict
        A converged result of :func:`reference_solve` for the same problem.
    alpha, beta, T, x0, xf, Q, R, tol
        As for :func:`reference_solve`.

    Returns
    -------
    dict
        Same keys as :func:`reference_solve` (``continuation_steps`` is 0).
    """
    model = _Model(alpha, beta, x0, xf, Q, R)
    mesh = previous["sol"].x
    fine = np.sort(np.concatenate((mesh, 0.5 * (mesh[:-1] + mesh[1:]))))
    res = _solve(model, model.x0, fine, previous["sol"].sol(fine), tol, tol, 4 * fine.size)
    return _result(model, res, 0)
