/**
 * @file collocation.hpp
 * @brief The direct method: Hermite-Simpson collocation solved by Ipopt.
 *
 * Mesh t_k, k = 0..N (uniform t_k = k h, h = T / N, unless refined; see below), with midpoints
 * t_{k+1/2}. The unknowns are the state and control at every mesh point and midpoint (separated
 * Hermite-Simpson, Betts, Practical Methods for Optimal Control, 2nd ed., Sec. 4.6.2): x_k, u_k,
 * x_{k+1/2}, u_{k+1/2}, 5 (2N + 1) numbers. With f_k = f(x_k, u_k) (paper eq. 1) the constraints
 * are, for k = 0..N-1,
 *
 *     zeta_k = x_{k+1} - x_k - h/6 (f_k + 4 f_{k+1/2} + f_{k+1})            = 0   (Simpson)
 *     xi_k   = x_{k+1/2} - (x_k + x_{k+1})/2 - h/8 (f_k - f_{k+1})          = 0   (Hermite)
 *
 * plus x_0 - x0 = 0 and x_N,i - xf_i = 0 for each fixed component i of x(T) as equality
 * constraints (not bounds, so that a state bound that x0 or xf violates is an infeasible
 * problem rather than inconsistent bounds, and so that their multipliers are available for the
 * costate at the ends). The objective J = phi(x(T), T) + int_0^T L dt (paper eq. 3),
 * L = sum_i Q_i (x_i - xf_i)^2 + R u^2, integrates L by Simpson's rule:
 *
 *     J_h = sum_k h/6 (L_k + 4 L_{k+1/2} + L_{k+1}) + phi(x_N, T),
 *     phi = sum_{i free} S_i (x_N,i - xf_i)^2 (+ w T when T is free; terminal_cost).
 *
 * A free component i of x(T) (Problem::free_final) thus has no end constraint and its penalty
 * in the objective, whose gradient 2 S_i (x_N,i - xf_i) and Hessian 2 S_i are exact; with
 * every component fixed and T fixed the NLP is the one of the fixed-end problem, unknown for
 * unknown and operation for operation, so its answers do not change by a bit.
 *
 * The problem's limits (Problem::limits) are bounds: |u| <= umax on every control unknown,
 * |x3| <= theta_max and |x1| <= r_max on every state unknown (mesh points and midpoints).
 *
 * Costate estimate. Ipopt's Lagrangian is J_h + sum_k (nu_k^T zeta_k + mu_k^T xi_k)
 * + pi_0^T (x_0 - x0) + sum_{i fixed} pi_N,i (x_N,i - xf_i). Its stationarity in x_{k+1/2} gives
 * mu_k = (2h/3) (A_{k+1/2}^T nu_k - Lx_{k+1/2}) = O(h), and in an interior x_k it splits
 * into one part from interval k-1 and one from interval k that must be equal; the part from
 * interval k is, with A = df/dx and Lx = 2 diag(Q) (x - xf) at x_k,
 *
 *     lambda_k = -nu_k - mu_k / 2 + h/6 (Lx_k - A_k^T nu_k) - h/8 A_k^T mu_k,  k = 0..N-1,
 *
 * and at k = 0 the same stationarity gives lambda_0 = -pi_0 exactly. At t_N, lambda_N is
 * minus the part of interval N-1, as at an interior point (where that part is -lambda_k):
 * with nu, mu, h those of interval N-1,
 *
 *     lambda_N = -(nu - mu / 2 + h/6 (Lx_N - A_N^T nu) + h/8 A_N^T mu),
 *
 * and the stationarity in x_N, -lambda_N + pi_N + dphi/dx_N = 0 (pi_N,i = 0 where x_N,i is
 * free), makes it lambda_N,i = pi_N,i for a fixed component (which is what is reported) and
 * lambda_N,i = 2 S_i (x_N,i - xf_i) for a free one: the transversality condition
 * lambda_i(T) = dphi/dx_i(T) comes out of the estimate. It holds to Ipopt's tolerance for the
 * discrete costate (measured 3e-18 for S = (0, 0, 1, 1) on the paper's problem), and for the
 * continuous one to the discretisation error: integrating the state/costate system from the
 * collocation's z0 to T misses it by 0.55, 3.5e-2, 2.2e-3, 1.4e-4 for N = 120, 240, 480, 960
 * (h^4, the end amplifying z0's error by the system's growth exp(2T)).
 *
 * So the costate of H = L + lambda^T f is, to leading order, MINUS the multiplier of the
 * Simpson defect (no 1/h, since the defects are not divided by h; the sign comes from Ipopt's
 * f + g^T lambda and the defect orientation x_{k+1} - x_k, i.e. a multiplier of x' - f), and
 * lambda_0 = -pi_0, lambda_N = pi_N are the continuous transversality relations. The
 * O(h) end corrections matter: -nu_k alone is an O(h^2) estimate at the midpoint and O(h) at
 * the mesh points. Because the tail of the NLP from any t_k with x_k fixed has the same
 * multipliers, lambda_k is the "initial costate" of that tail and inherits the accuracy of
 * lambda_0 (cf. Betts, Practical Methods for Optimal Control, 2nd ed., Sec. 4.11; W. W. Hager,
 * Numer. Math. 87 (2000) for the Runge-Kutta (Lobatto IIIA) view of the scheme).
 * Verified numerically against the shooting solution on the paper's problem: the max error of
 * lambda_k over the mesh falls like h^4 (0.59, 6.4e-2, 4.7e-3, 3.1e-4 for N = 10, 20, 40, 80).
 *
 * Starting point: the linear-quadratic solution about (xf, 0) (lq_guess) at every point, x and
 * u = -lambda_4 / (2R); without limits and with T fixed, also the multipliers its costate
 * predicts by the relations above (nu_k = -lambda(t_{k+1/2}), mu_k = 0, pi_0 = -lambda(0),
 * pi_N = lambda near T), from which Ipopt starts instead of its least-squares estimate.
 *
 * First derivatives and the Hessian of the Lagrangian are exact and sparse. Their patterns are
 * blocks, dense within each: 4 x 5 per (defect, point) pair in the Jacobian, the lower triangle
 * of 5 x 5 per point in the Hessian, structural zeros included, because the pattern decides the
 * linear solver's elimination tree and with it most of the solve time
 * (docs/design-collocation.md, "Where the time goes").
 *
 * Non-uniform meshes. Everything above holds with h replaced by h_k = t_{k+1} - t_k in the
 * defects and costate of interval k; a mesh point's Simpson weight is (h_{k-1} + h_k) / 6.
 * The default mesh is uniform; mesh refinement makes it non-uniform.
 *
 * Free final time (Problem::free_T, price w = time_weight). T is one more unknown and the
 * mesh is fractions 0 = tau_0 < ... < tau_N = 1 of it: t_k = T tau_k, h_k = T dtau_k,
 * dtau_k = tau_{k+1} - tau_k, in the defects, the Simpson weights and phi's w T. The defects
 * and J_h are linear in T, so the derivatives are
 *
 *     d zeta_k / dT = -dtau_k/6 (f_k + 4 f_{k+1/2} + f_{k+1}),
 *     d xi_k / dT   = -dtau_k/8 (f_k - f_{k+1}),
 *     d J_h / dT    = sum_q wtau_q L_q + w    (wtau_q: point q's Simpson weight per unit T),
 *
 * and the Hessian of the Lagrangian gains the row of T against each point's (x_q, u_q): sigma
 * wtau_q dL_q + [df/dx | df/du]_q^T (the multipliers of the rows evaluating f at q times their
 * coefficient of f per unit T), and no (T, T) entry: exact, so Ipopt converges quadratically at
 * the end (constraint violation 3.0e-5, 8.1e-7, 2.2e-10, 9.0e-15 in the last iterations on the
 * paper's problem with w = 0.1, N = 480). Stationarity in T is the discrete form of int_0^1 H dtau
 * + w = 0 with lambda ~ -nu, and H is constant along an optimal trajectory of this autonomous
 * problem, so H = -w (paper eq. 5; the free-time transversality condition H(T) = -dphi/dT):
 * measured max |H + w| over the mesh 5.4e-8 for w = 1, 8e-8 for w = 0.1 (N = 480). The costate
 * estimate is the one above with h = h_k = T dtau_k: the defects are in time, so their multipliers
 * need no rescaling by T. The result's mesh t = T_opt tau spans [0, T_opt]; mesh refinement splits
 * intervals in tau (the same pieces as in t) from the error estimate in time, and starts the next
 * solve at the interpolated answer and T_opt.
 *
 * Starting point and bracket: the linear-quadratic guess on the mesh T_g tau at the problem's T =
 * T_g (the guess), and T = T_g, with T bounded to the bracket [T_c / 2, 2 T_c] around T_c = T_g;
 * while the answer sits on a bound of its bracket (within 1e-6 relative), the bracket is
 * re-centred on the answer and the NLP solved again from it. The bracket is a trust region for T:
 * without it Ipopt's first step in T is the Newton step -V'/V'' of V(T) = J*(T) + w T, nearly
 * linear over a long horizon (V'' ~ 0), which took the paper's problem (w = 1) from T = 6 to below
 * 0.41 (the objective, which includes w T, fell to 0.41), then wandered for 27 iterations at
 * N = 480 and had not converged after five minutes at N = 960; bracketed, it takes 9 iterations
 * at every N from 60 to 960.
 * An answer inside its bracket is an optimum of the unbounded NLP (the bound's multiplier is
 * zero); T is always within [kMinFreeTime, kMaxHorizon]. A guess much shorter than the optimum
 * inherits the difficulty of the fixed-T problem at the guess (the paper's problem at T = 1 is
 * already too hard: collocation ends infeasible after 574 iterations), so guess long: a guess of
 * 20 or 100 for the optimum 3.8 costs 2 or 4 re-centrings, 21 or 37 iterations.
 *
 * Mesh refinement (Betts 2nd ed. Sec. 4.7). On interval k, let x_H be the cubic Hermite
 * interpolant through x_k, x_{k+1} with slopes f_k, f_{k+1} and u_Q the quadratic through
 * u_k, u_{k+1/2}, u_{k+1}; at an NLP solution x_H(t_{k+1/2}) = x_{k+1/2} and the ODE residual
 * eps(t) = x_H'(t) - f(x_H(t), u_Q(t)) vanishes at t_k, t_{k+1/2}, t_{k+1}. The estimate is
 *
 *     eta_k = max_i int_{t_k}^{t_{k+1}} |eps_i(t)| dt / max(1, max_j |x_i(t_j)|),
 *
 * by 4-point Gauss-Legendre on each half interval. It falls like h^4 (measured on the paper's
 * problem, see the tests). With mesh_tol > 0, every interval with eta_k > mesh_tol is split
 * into M = clamp(ceil((eta_k / mesh_tol)^(1/4)), 2, 5) equal pieces, the previous solution is
 * interpolated onto the new mesh (x_H, u_Q) as the next starting point, and the NLP is solved
 * again, until max eta_k <= mesh_tol or max_mesh_iterations re-solves. The status is that of
 * the last solve; the message says whether the mesh tolerance was met.
 *
 * Thread safety. Ipopt 3.11 with MUMPS is not safe to run in parallel threads: MUMPS keeps
 * global state (its sequential build aborts the process when two factorisations run at once),
 * and Ipopt 3.11, unlike 3.14, does not serialise its calls. solve_collocation (and so
 * solve_hybrid's coarse solve) and check_derivatives therefore hold one process-wide mutex for
 * the whole life of each Ipopt application: collocation solves from several threads are safe
 * but run one at a time. Another library in the same process that drives MUMPS itself is not
 * covered by that lock.
 */
#ifndef BALLBEAM_COLLOCATION_HPP
#define BALLBEAM_COLLOCATION_HPP

#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "ballbeam/options.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/status.hpp"
#include "ballbeam/stop.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

/// The collocation options; the numeric ones' defaults, ranges and docs are declared in
/// options.hpp.
struct CollocationOptions {
  /// Mesh intervals N; 0: automatic (see automatic_intervals).
  int intervals = static_cast<int>(option_default(OptionScope::Collocation, "intervals"));
  double tol = option_default(OptionScope::Collocation, "tol");  ///< Ipopt "tol"
  int max_iter = static_cast<int>(option_default(OptionScope::Collocation, "max_iter"));
  /// Ipopt "print_level"; 0 prints nothing, > 0 logs to stderr.
  int print_level = static_cast<int>(option_default(OptionScope::Collocation, "print_level"));
  std::string linear_solver = "mumps";  ///< Ipopt "linear_solver"
  /// Mesh refinement: 0 solves on the given mesh only; > 0 refines the intervals whose error
  /// estimate exceeds mesh_tol and re-solves, until none does or max_mesh_iterations. See
  /// "Mesh refinement" above.
  double mesh_tol = option_default(OptionScope::Collocation, "mesh_tol");
  int max_mesh_iterations =
      static_cast<int>(option_default(OptionScope::Collocation, "max_mesh_iterations"));
  /// Status::TimeLimit when it runs out (polled once per Ipopt iteration, stop.hpp).
  double max_time = option_default(OptionScope::Collocation, "max_time");
  /// When set (from any thread), the solve returns Status::Interrupted soon after.
  std::shared_ptr<CancelToken> cancel;
  /// Polled like `cancel`; true means interrupted (see ShootingOptions::interrupted).
  std::function<bool()> interrupted;

  /// @throws InvalidArgument naming the field when a value is out of range.
  void validate() const;
};

/// Lower bound of the unknown T of a free-final-time problem (upper: kMaxHorizon). T must stay
/// positive for the mesh h_k = T dtau_k to mean anything. An optimum this short would need an
/// enormous time weight (J grows like T^-7 as T -> 0 without limits, x1 being four integrals
/// of u), so the bound only keeps Ipopt's iterates off T <= 0.
inline constexpr double kMinFreeTime = 1e-3;

/// The mesh chosen when CollocationOptions::intervals is 0: max(50, 80 T), capped at
/// kMaxCollocationIntervals. For the paper's problem (T = 6) it is 480 intervals; the h^4
/// error of J there is about 2e-9 relative (2e-7 at 25 T = 150 intervals, measured).
int automatic_intervals(const Problem& problem);

/// One solve of a mesh-refinement sequence (the first is the starting mesh).
struct MeshIteration {
  int intervals = 0;
  double error_estimate = 0.0;  ///< largest per-interval estimate on this mesh
  double cost = 0.0;
  int ipopt_iterations = 0;
};

struct CollocationResult {
  Status status = Status::MaxIterations;
  std::string message;
  int ipopt_status = 0;           ///< Ipopt::ApplicationReturnStatus as an int
  std::string ipopt_status_name;  ///< e.g. "Solve_Succeeded"
  int ipopt_iterations = 0;       ///< summed over all solves of a mesh refinement
  double solve_time_s = 0.0;      ///< wall time of the whole call, all solves
  int intervals = 0;

  std::vector<double> t;      ///< mesh t_0 .. t_N
  std::vector<Vec4> x;        ///< x at the mesh points (N + 1)
  std::vector<double> u;      ///< u at the mesh points (N + 1)
  std::vector<double> t_mid;  ///< midpoints t_{k+1/2} (N)
  std::vector<Vec4> x_mid;    ///< x at the midpoints (N)
  std::vector<double> u_mid;  ///< u at the midpoints (N)
  std::vector<Vec4> lambda;   ///< costate estimates at the mesh points (N + 1), see above

  double cost = 0.0;            ///< J = phi(x(T), T) + the integral of L by Simpson's rule
  double max_defect = 0.0;      ///< max |.| of zeta_k, xi_k, x_0 - x0, x_N,i - xf_i (i fixed)
  int mesh_iterations = 0;      ///< re-solves done by mesh refinement
  double error_estimate = 0.0;  ///< largest per-interval error estimate on the final mesh
  std::vector<double> interval_error;       ///< eta_k per interval of the final mesh (N)
  std::vector<MeshIteration> mesh_history;  ///< every solve, starting mesh first
  Vec8 z0 = Vec8::Zero();                   ///< [x_0, lambda(t_0)]
  /// The final time t_N of the answer: the optimal T when T is free, else the problem's T;
  /// NaN for a free T without an answer (a stopped or failed solve).
  double T_opt = std::numeric_limits<double>::quiet_NaN();

  bool converged() const { return status == Status::Converged; }

  /// What a stopped solve reports: no mesh, trajectory or costate; cost, max_defect,
  /// error_estimate and z0 NaN (mesh_history keeps the solves that finished).
  void discard_answer();

  /**
   * @brief Dense output z(t) = [x(t), lambda(t)] at arbitrary times in [t_0, t_N].
   *
   * On mesh interval k the state is the cubic Hermite interpolant x_H of "Mesh refinement"
   * above (through x_k, x_{k+1} with slopes f(x_k, u_k), f(x_{k+1}, u_{k+1}): the scheme's own
   * cubic, fourth order, through the midpoint state at a solution), and the costate is
   * interpolated linearly between the mesh estimates (second order only).
   * @param problem  the problem that was solved (f needs its model constants)
   * @throws InvalidArgument if a time is not finite or outside [t_0, t_N], or the result has
   *         no trajectory (a stopped solve).
   */
  std::vector<Vec8> evaluate(const Problem& problem, const std::vector<double>& times) const;
};

/**
 * @brief Solve the problem by Hermite-Simpson collocation and Ipopt.
 * @return a result whose status says whether Ipopt converged; never throws for an algorithmic
 *         failure, only for invalid options (InvalidArgument) or a failure to set Ipopt up
 *         (Error).
 */
CollocationResult solve_collocation(const Problem& problem, const CollocationOptions& options = {});

/**
 * @brief As above, but stopped by `stop` (shared with the caller, e.g. the hybrid); the
 *        options' max_time, cancel and interrupted are ignored.
 */
CollocationResult solve_collocation(const Problem& problem, const CollocationOptions& options,
                                    StopCondition& stop);

/**
 * @brief Run Ipopt's second-order derivative checker on the transcription (at a perturbed
 *        starting point, no iterations) and report what it found.
 *
 * Nothing is printed or written: an Ipopt journal counts the entries the checker flags as it
 * reports them (cpp/src/ipopt_journal.hpp).
 * @param intervals  mesh intervals, >= 1
 * @param tol        Ipopt "derivative_test_tol": relative error above which an entry counts
 * @param options    the linear solver is taken from here (the bounds are the problem's
 *                   limits); intervals, tol, max_iter and print_level are ignored
 * @return the number of gradient, Jacobian and Hessian entries the checker flagged (0: none).
 * @throws Error if Ipopt stopped before the checker finished (its status is named).
 */
int check_derivatives(const Problem& problem, int intervals, double tol = 1e-6,
                      const CollocationOptions& options = {});

}  // namespace ballbeam

#endif  // BALLBEAM_COLLOCATION_HPP
