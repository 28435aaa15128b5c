/**
 * @file solution.hpp
 * @brief Outcome of a solve: a status, a message, the initial state/costate, the cost,
 *        optimality diagnostics and the trajectory.
 */
#ifndef BALLBEAM_SOLUTION_HPP
#define BALLBEAM_SOLUTION_HPP

#include <string>
#include <vector>

#include "ballbeam/integrator.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/second_order.hpp"
#include "ballbeam/status.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

struct Solution {
  Status status = Status::MaxIterations;
  std::string message;
  Problem problem;

  /// [x(0), lambda(0)]. When the solve did not converge, z0, cost, boundary_residual and
  /// hamiltonian_spread are NaN and there are no nodes or trajectory, except for
  /// Status::NotAMinimum: then they are the extremal the Jacobi test rejected (a Result made
  /// of it drops them).
  Vec8 z0 = Vec8::Zero();
  double cost = 0.0;  ///< J, integrated along with the state in the final pass
  /// max |.| of x(0) - x0, x(T) - xf and the matching defects between segments, from the
  /// final, sensitivity-free integration at the solve tolerance
  double boundary_residual = 0.0;
  double hamiltonian_spread = 0.0;  ///< max |H(t) - H(0)| over the output grid
  /// The Jacobi test along the extremal Newton converged to; a solve whose extremal fails it
  /// has Status::NotAMinimum.
  SecondOrderCheck second_order;
  int iterations = 0;          ///< Newton iterations, over all continuation steps
  int continuation_steps = 0;  ///< 0 when Newton converged from the initial guess
  double solve_time_s = 0.0;
  IntegratorStats stats;

  /// Shooting nodes t_0 = 0 < ... < t_N = T and the state/costate at t_0 .. t_{N-1}.
  std::vector<double> node_times;
  std::vector<Vec8> nodes;

  /// Trajectory on the output grid.
  std::vector<double> t;
  std::vector<Vec8> z;
  std::vector<double> hamiltonian;

  /// Integration settings that produced the trajectory; used by evaluate().
  IntegratorSettings integrator;

  bool converged() const { return status == Status::Converged; }
  int segments() const { return static_cast<int>(nodes.size()); }

  /// What a solve that did not converge reports: z0, cost, boundary_residual and
  /// hamiltonian_spread become NaN, and the nodes and the trajectory are dropped.
  void discard_answer();

  /**
   * @brief Dense output: z at arbitrary times in [0, T], by integrating from the nearest
   *        shooting node at the solve's integration tolerance.
   * @throws InvalidArgument if a time is not finite or outside [0, T], or the solve did not
   *         produce nodes.
   */
  std::vector<Vec8> evaluate(const std::vector<double>& times) const;
};

}  // namespace ballbeam

#endif  // BALLBEAM_SOLUTION_HPP
