/**
 * @file second_order.hpp
 * @brief The second-order test of an extremal: the Jacobi condition, which tells a local
 *        minimum of J from any other solution of the state/costate system.
 *
 * The boundary residual and the Hamiltonian's spread hold for every extremal (every solution
 * of paper eq. 11 with its end conditions); a saddle of J passes both. Here H_uu = 2R > 0
 * (strengthened Legendre-Clebsch), so an extremal is a strict local minimum exactly when the
 * second variation
 *
 *     d2J = dx(T)^T phi_xx dx(T) + int_0^T [dx; du]^T [[H_xx, 0], [0, 2R]] [dx; du] dt,
 *     dx' = A(x) dx + B du,  dx(0) = 0,  dx_i(T) = 0 for each fixed component i,
 *
 * is positive definite, and that holds exactly when the Riccati equation of this accessory
 * problem has a solution on [0, T] (Bryson & Ho, Applied Optimal Control, Sec. 6.3; Hestenes,
 * Calculus of Variations and Optimal Control Theory, Ch. 6). In its linear form: integrate
 * the linearised state/costate system dz' = (dF/dz)(z(t)) dz backward from T with the four
 * columns of the terminal Lagrangian subspace,
 *
 *     fixed component i:  dx = 0,    dlambda = e_i
 *     free component i:   dx = e_i,  dlambda = 2 S_i e_i     (phi_xx = diag(2 S_i))
 *
 * and call Y(t) = [X(t); Lambda(t)] the 8 x 4 result. The extremal is a minimum when X(t) is
 * nonsingular on [0, T): then S = Lambda X^-1 is the Riccati solution. A t where X is
 * singular is a point conjugate (focal) to the end; for the fixed-end problem the same
 * extremal then also has a point conjugate to 0 in (0, T] (Morse index theorem), the form the
 * issue's hand check uses, det Phi_x,lambda(t, 0).
 *
 * Numerically, Y's columns would align with the fastest mode (growth e^(mu T)), so at every
 * accepted step Y is replaced by the orthonormal Q of Y = Q R with diag(R) > 0. That keeps the
 * subspace and the sign of det X, and d(t) = det(X_Q(t)) lies in [-1, 1] (|d| is the product
 * of the cosines of the principal angles between Y's span and the x-space). Conjugate points
 * are sign changes of d between trusted samples, located by bisection. A sample is trusted
 * when the smallest singular value of X_Q exceeds kJacobiFloor: the integration error of X_Q
 * is of the check's tolerance (absolute), so below that floor d's sign may be noise. Next to
 * the end, where X(T) = 0 for a fixed component, X_Q starts singular (its smallest singular
 * value grows like (T - t)^7 for the fixed-end problem), so the reference sign is that of
 * the first trusted sample; no conjugate point can lie that close to T.
 *
 * The test is screened: it runs first at 1e-7 with a floor of 1e-5 (the same hundredfold
 * margin), and that answer stands when it finds a minimum with every sample after the first
 * trusted one above its floor; a sign change, a sample below the floor or a failed
 * integration is decided by the test at the caller's tolerance (docs/design-shooting.md,
 * item 11). On the 150 problems of the benchmarks both give the same outcome, 6 of them
 * (margins below 1e-5) at the second stage; the screen is half the cost.
 */
#ifndef BALLBEAM_SECOND_ORDER_HPP
#define BALLBEAM_SECOND_ORDER_HPP

#include <limits>
#include <string>
#include <vector>

#include "ballbeam/problem.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

/// Smallest singular value of X_Q below which det X_Q's sign is not trusted: a hundred times
/// the check's default tolerance (1e-10), the absolute error of X_Q's entries.
inline constexpr double kJacobiFloor = 1e-8;

/// What the Jacobi test found along one extremal.
struct SecondOrderCheck {
  bool checked = false;  ///< false when it did not run (no converged extremal)
  bool minimum = false;  ///< checked and X(t) nonsingular on [0, T): a strict local minimum
  /// Points conjugate to T, in decreasing order of t (sign changes of det X; a point at t = 0
  /// itself, where X_Q ends with a singular value below kJacobiFloor, is listed as 0).
  std::vector<double> conjugate_times;
  /// Smallest singular value of X_Q at t = 0 (at most 1): how far t = 0 is from being
  /// conjugate to T, in the test's scale (S(0) = Lambda X^-1 is then at most about 1/margin).
  double margin = std::numeric_limits<double>::quiet_NaN();
  std::string message;  ///< why the test could not run, or what it found
};

/**
 * @brief Run the Jacobi test along the extremal through the shooting nodes.
 * @param node_times t_0 = 0 < ... < t_N = T
 * @param nodes      z(t_k), k = 0..N-1
 * @param zT         z(T)
 * @param tol        integration tolerance of the linearised system (rtol and atol) of the
 *                   test that decides; below 1e-7 the screen runs first
 * @return `checked` false with a message when the integration fails (a diverging base
 *         trajectory); never throws for an algorithmic failure.
 * @throws InvalidArgument when the nodes and times do not match.
 */
SecondOrderCheck check_second_order(const Problem& problem, const std::vector<double>& node_times,
                                    const std::vector<Vec8>& nodes, const Vec8& zT,
                                    double tol = 1e-10);

/// One sentence on a check: "a local minimum (Jacobi test: no conjugate point)", "not a
/// minimum (Jacobi test: 2 points conjugate to T, at t = 3.1, 1.2)", or why it did not run.
std::string describe(const SecondOrderCheck& check);

}  // namespace ballbeam

#endif  // BALLBEAM_SECOND_ORDER_HPP
