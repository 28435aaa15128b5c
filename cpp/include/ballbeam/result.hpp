/**
 * @file result.hpp
 * @brief One result type for every method: what a solve found, in fields that mean the same
 *        whatever the method, with each method's own diagnostics beside them.
 *
 * Shooting reports Newton's numbers (segments, node times, boundary and matching residual,
 * continuation steps, integrator counters); collocation reports Ipopt's and the mesh's
 * (intervals, largest defect, mesh refinement); the hybrid both (its collocation is the coarse
 * solve that seeded shooting). A field that a method does not have is absent, not filled with
 * another method's number under the same name.
 */
#ifndef BALLBEAM_RESULT_HPP
#define BALLBEAM_RESULT_HPP

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "ballbeam/collocation.hpp"
#include "ballbeam/hybrid.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/solution.hpp"
#include "ballbeam/status.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

struct Result {
  Method method = Method::Shooting;
  Status status = Status::MaxIterations;
  std::string message;
  Problem problem;

  /// [x(0), lambda(0)], the cost J and max |H(t) - H(0)| over the output grid; NaN when the
  /// solve did not converge (and then there is no trajectory).
  Vec8 z0 = Vec8::Constant(std::numeric_limits<double>::quiet_NaN());
  double cost = std::numeric_limits<double>::quiet_NaN();
  double hamiltonian_spread = std::numeric_limits<double>::quiet_NaN();
  double solve_time_s = 0.0;

  /// The trajectory on the output grid (shooting: CVODES's output grid; collocation: the
  /// mesh), with the control the method used (collocation's may sit on a bound) and
  /// H = L + lambda^T f at that control.
  std::vector<double> t;
  std::vector<Vec8> z;
  std::vector<double> u;
  std::vector<double> hamiltonian;

  /// Shooting and the hybrid's polish: the Newton solve, its trajectory moved into the fields
  /// above (its nodes stay, for evaluate()).
  std::optional<Solution> shooting;
  /// Collocation, and the coarse solve that seeded the hybrid.
  std::optional<CollocationResult> collocation;

  bool converged() const { return status == Status::Converged; }

  /// Iterations of the method's own solver: Newton's (shooting, hybrid), Ipopt's (collocation).
  int iterations() const;

  /**
   * @brief Dense output z(t) at times in [0, T]: integrated from the nearest shooting node
   *        (shooting, hybrid), or collocation's Hermite cubic state and linear costate.
   * @throws InvalidArgument for a time that is not finite or outside [0, T], or a result
   *         without a trajectory.
   */
  std::vector<Vec8> evaluate(const std::vector<double>& times) const;

  /// @throws InvalidArgument naming the field when the arrays' lengths disagree, or a method's
  ///         diagnostics are missing (used when a result is read back from a pickle).
  void check() const;
};

Result make_result(Solution shooting);
Result make_result(CollocationResult collocation, const Problem& problem);
Result make_result(HybridResult hybrid);

/**
 * @brief Shooting's starting nodes z(t_k), k = 0..N-1, from a converged result for the same
 *        horizon: its dense output at its own shooting nodes or, when `segments` (> 0) asks
 *        for another count or the guess has none (collocation), at N uniform nodes (N =
 *        `segments`, else the guess's intervals, at most kMaxSegments). The first node's
 *        state becomes the problem's x0.
 * @throws InvalidArgument if the guess did not converge or solved another horizon.
 */
std::vector<Vec8> warm_start_nodes(const Result& guess, const Problem& problem, int segments);

}  // namespace ballbeam

#endif  // BALLBEAM_RESULT_HPP
