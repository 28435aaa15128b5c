/**
 * @file shooting.hpp
 * @brief Indirect multiple shooting for the state/costate boundary-value problem.
 *
 * The horizon is cut at nodes 0 = t_0 < t_1 < ... < t_N = T. Unknowns are lambda(0) and
 * z_k = z(t_k) for k = 1..N-1 (8N - 4 numbers). With phi_k the CVODES flow of z' = F(z)
 * from t_k to t_{k+1} and z_0 = [x0, lambda(0)], the conditions are
 *
 *     phi_k(z_k) - z_{k+1} = 0      k = 0..N-2     (continuity)
 *     x-part of phi_{N-1}(z_{N-1}) - xf = 0        (terminal state)
 *
 * Their Jacobian is block bidiagonal with the sensitivity matrices G_k = d phi_k / d z_k
 * from CVODES's forward sensitivities; it is factorised by a block LU (a sparse LU when T is
 * free). The Newton method is
 * damped with Deuflhard's natural monotonicity test (the simplified Newton correction must
 * shrink), which is affine invariant and so insensitive to the very different scales of x
 * and lambda.
 *
 * The residuals phi_k(z_k) are integrated by an explicit Runge-Kutta-Fehlberg 7(8) method on
 * fixed-size states (flow.hpp), about fifty times cheaper per pass than CVODES for this
 * 8-dimensional system. A CVODES sensitivity pass, now the expensive part, is taken only when
 * the Jacobian in hand fails (a trial diverges, or the line search damps below 0.25): every
 * accepted step corrects each G_k by Broyden's rank-one update, and from the LQ guess the
 * first Jacobian is the linearised flow's exp(M h) that the guess was solved with
 * (docs/design-shooting.md).
 *
 * The paper (Section 3) warns that single shooting is unreliable because z' = F(z) is
 * unstable (eigenvalues of both signs, e.g. +-1.88 for its case); segments are chosen so that
 * the fastest linearised mode grows by at most exp(kGrowthPerSegment) over one of them.
 *
 * Initial guess: the solution of the linear-quadratic problem obtained by linearising about
 * (xf, lambda = 0), computed exactly by multiple shooting with matrix exponentials. When Newton
 * fails from it, the mesh is refined (doubled; or, when the guess cannot even be integrated over
 * a segment, cut to segments of half the time it lasted) and Newton restarts from the LQ guess
 * on the finer mesh, up to five meshes. Last, a homotopy x0(s) = xf + s (x0 - xf), s -> 1, is
 * followed from s = 0, where the LQ guess is exact.
 */
#ifndef BALLBEAM_SHOOTING_HPP
#define BALLBEAM_SHOOTING_HPP

#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "ballbeam/integrator.hpp"
#include "ballbeam/options.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/solution.hpp"
#include "ballbeam/stop.hpp"

namespace ballbeam {

/// The shooting options; their defaults, ranges and docs are declared in options.hpp.
struct ShootingOptions {
  double tol = option_default(OptionScope::Shooting, "tol");
  int max_iter = static_cast<int>(option_default(OptionScope::Shooting, "max_iter"));
  int segments = static_cast<int>(option_default(OptionScope::Shooting, "segments"));
  long max_steps = static_cast<long>(option_default(OptionScope::Shooting, "max_steps"));
  int output_points = static_cast<int>(option_default(OptionScope::Shooting, "output_points"));
  bool continuation = option_default(OptionScope::Shooting, "continuation") != 0.0;
  int max_continuation_steps =
      static_cast<int>(option_default(OptionScope::Shooting, "max_continuation_steps"));
  /// Method and corrector of the CVODES sensitivity passes. The fixed-point corrector needs no
  /// linear solves, which are a quarter of a pass with the dense Newton corrector for this
  /// non-stiff system (docs/design-shooting.md).
  Lmm lmm = Lmm::Adams;
  Corrector corrector = Corrector::FixedPoint;
  /// Tolerance of the CVODES sensitivity (Jacobian) passes: an error e in the Jacobian slows
  /// the Newton contraction by about e times the conditioning, and costs nothing in accuracy
  /// (the residuals are integrated at the solve's tolerance). Values below the integration
  /// tolerance act as that tolerance.
  double jacobian_tol = option_default(OptionScope::Shooting, "jacobian_tol");
  bool verbose = option_default(OptionScope::Shooting, "verbose") != 0.0;
  /// When it runs out the solve returns Status::TimeLimit (see stop.hpp).
  double max_time = option_default(OptionScope::Shooting, "max_time");
  /// When set (from any thread), the solve returns Status::Interrupted soon after.
  std::shared_ptr<CancelToken> cancel;
  /// Polled like `cancel`; true means interrupted (the Python binding's Ctrl-C check). It is
  /// called often, so it must rate-limit anything expensive itself.
  std::function<bool()> interrupted;
  /// Start from the collocation seed (bvp_collocation.hpp) on the mesh it grades, and nothing
  /// else, instead of the LQ guess (which takes the seed only when it fails on the automatic
  /// mesh). Method "shooting" sets it when the LQ guess's extremal is not a minimum.
  bool collocation_start = false;
  /// Optional initial guess: node values z(t_k), k = 0..N-1, on a uniform grid of N segments
  /// (overrides `segments`).
  std::vector<Vec8> initial_nodes;

  /// @throws InvalidArgument naming the field when a value is out of range.
  void validate() const;
};

/// Most segments a solve refines its own mesh to: shooting's mesh ladder, and the finer meshes
/// the hybrid tries from its collocation's guess.
inline constexpr int kMaxRefinedSegments = 2000;

/// The segment count chosen automatically for a problem (see kGrowthPerSegment).
int automatic_segments(const Problem& problem);

/// Solution of the problem linearised about (xf, 0) at the given nodes (the default guess).
/// @throws Error when it cannot be formed (its shooting matrix is singular or the linearised
///         flow overflows over a segment); solve_shooting reports that as a status.
std::vector<Vec8> lq_guess(const Problem& problem, const std::vector<double>& node_times);

/**
 * @brief Solve the problem by multiple shooting.
 * @return a Solution whose status says whether it converged; never throws for an
 *         algorithmic failure (an LQ guess that cannot be formed is Status::SingularJacobian),
 *         only for invalid options (InvalidArgument). Re-entrant: solves in parallel threads
 *         share no state.
 */
Solution solve_shooting(const Problem& problem, const ShootingOptions& options = {});

/**
 * @brief As above, but stopped by `stop` (for callers that run several solves under one
 *        limit, like the hybrid); the options' max_time, cancel and interrupted are ignored.
 */
Solution solve_shooting(const Problem& problem, const ShootingOptions& options,
                        StopCondition& stop);

}  // namespace ballbeam

#endif  // BALLBEAM_SHOOTING_HPP
