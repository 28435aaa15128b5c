/**
 * @file hamiltonian.hpp
 * @brief The model and its Hamiltonian (state/costate) system with analytic derivatives.
 *
 * With H = L(x, u) + lambda^T f(x, u) (paper eq. 5) and L = sum_i Q_i (x_i - xf_i)^2 + R u^2,
 * stationarity dH/du = 0 gives u = -lambda4 / (2 R) (paper eq. 10 for R = 1), and the costate
 * equation lambda' = -dH/dx (paper eq. 7) becomes, with A(x) = df/dx,
 *
 *     lambda' = -2 diag(Q) (x - xf) - A(x)^T lambda,
 *
 * i.e. for the ball and beam
 *
 *     lambda1' = -2 Q1 (x1 - xf1) - alpha x4^2 lambda2
 *     lambda2' = -2 Q2 (x2 - xf2) - lambda1
 *     lambda3' = -2 Q3 (x3 - xf3) + alpha beta cos(x3) lambda2
 *     lambda4' = -2 Q4 (x4 - xf4) - 2 alpha x1 x4 lambda2 - lambda3.
 *
 * Together with the dynamics this is the 8-dimensional system z' = F(z), z = [x, lambda]; for
 * Q = 1, R = 1, xf = 0 it is the paper's eq. (11).
 */
#ifndef BALLBEAM_HAMILTONIAN_HPP
#define BALLBEAM_HAMILTONIAN_HPP

#include "ballbeam/problem.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

/// Optimal control u = -lambda4 / (2 R).
inline double optimal_control(const Problem& p, const Vec8& z) {
  return -z[7] / (2.0 * p.R());
}

/// Dynamics f(x, u), paper eq. (1).
Vec4 dynamics(const Problem& p, const Vec4& x, double u);

/// Jacobian A(x) = df/dx of the dynamics (independent of u).
Mat4 dynamics_jacobian(const Problem& p, const Vec4& x);

/// Right-hand side F(z) of the state/costate system (paper eq. 11, general weights).
Vec8 hamiltonian_rhs(const Problem& p, const Vec8& z);

/// Analytic Jacobian dF/dz (8x8).
Mat8 hamiltonian_jacobian(const Problem& p, const Vec8& z);

/// Running cost L(x, u) = sum_i Q_i (x_i - xf_i)^2 + R u^2, the integrand of paper eqs. (3)-(4)
/// with general weights; every cost in the core (shooting's and simulate's quadratures,
/// collocation's Simpson sum) integrates this function.
double running_cost(const Problem& p, const Vec4& x, double u);

/// Running cost L(x, u) at the optimal control u = -lambda4 / (2R).
double running_cost(const Problem& p, const Vec8& z);

/// Hamiltonian H = L(x, u) + lambda^T f(x, u) at a given control u, e.g. collocation's, which
/// may sit on a bound |u| <= umax where u = -lambda4 / (2R) does not hold.
double hamiltonian(const Problem& p, const Vec8& z, double u);

/// Hamiltonian H(x, lambda) = L + lambda^T f at the optimal control; constant along an
/// optimal trajectory because the problem is autonomous.
double hamiltonian(const Problem& p, const Vec8& z);

/// Terminal cost phi(x(T), T) = sum_{i free} S_i (x_i(T) - xf_i)^2 + w T (w T only when T is
/// free); zero for the fixed-end problem.
double terminal_cost(const Problem& p, const Vec4& xT, double T);

/**
 * @brief The four end conditions at t = T, zero on the solution: x_i(T) - xf_i for a fixed
 *        component, the transversality condition lambda_i(T) - 2 S_i (x_i(T) - xf_i) for a
 *        free one. They are linear in z(T): E z(T) - e with E = terminal_matrix(p).
 */
Vec4 terminal_residual(const Problem& p, const Vec8& zT);

/// d terminal_residual / d z(T), a constant 4x8 matrix.
Eigen::Matrix<double, 4, 8> terminal_matrix(const Problem& p);

/// Gradient of the optimal-control Hamiltonian H(z) (paper eq. 5 at u = -lambda4 / 2R):
/// dH/dx = 2 Q (x - xf) + A^T lambda = -lambda', dH/dlambda = f = x' (envelope theorem).
Vec8 hamiltonian_gradient(const Problem& p, const Vec8& z);

/**
 * @brief Linearisation of the state/costate system about (x, lambda) = (xf, 0):
 *        z' ~ M (z - zf) + c with zf = [xf, 0].
 *
 * M is the Hamiltonian matrix [[A, -B B^T / (2R)], [-2 diag(Q), -A^T]] with A = df/dx(xf) and
 * B = df/du = e4; c = [f(xf, 0), 0] vanishes when xf is an equilibrium (xf2 = 0, xf4 = 0,
 * sin xf3 = 0), and then x' ~ A (x - xf) + B u is the model linearised at xf (LQR's model).
 */
struct Linearisation {
  Mat8 M;
  Vec8 c;
  Mat4 A;  ///< df/dx at xf
  Vec4 B;  ///< df/du = e4
};
Linearisation linearise_at_target(const Problem& p);

}  // namespace ballbeam

#endif  // BALLBEAM_HAMILTONIAN_HPP
