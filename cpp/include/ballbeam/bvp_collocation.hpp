/**
 * @file bvp_collocation.hpp
 * @brief Shooting's globalisation: the state/costate boundary-value problem (paper eq. 11)
 *        discretised by Hermite-Simpson collocation (Lobatto IIIA, order 4) and solved by a
 *        damped Newton method, without Ipopt.
 *
 * On a mesh t_0 = 0 < ... < t_N = T with h_k = t_{k+1} - t_k, the unknowns are z_k = z(t_k),
 * k = 0..N (8 (N + 1) numbers), and the conditions
 *
 *     x_0 - x0 = 0                                                   (4)
 *     z_{k+1} - z_k - h_k / 6 (F_k + 4 F(z_{k+1/2}) + F_{k+1}) = 0,   k = 0..N-1   (8 N)
 *     z_{k+1/2} = (z_k + z_{k+1}) / 2 + h_k / 8 (F_k - F_{k+1})
 *     E z_N - e = 0  (terminal_residual: x(T) = xf, or transversality)  (4)
 *
 * The Jacobian is exact (from dF/dz, hamiltonian_jacobian) and almost block diagonal; a block
 * LU with partial pivoting factorises it (cpp/src/abd_lu.hpp). Unlike shooting, no unstable mode
 * can grow between two mesh points, so Newton converges from a poor start (COLNEW's: x linear from
 * x0 to xf, costates zero), where shooting's linear-quadratic guess cannot even be integrated. The
 * damping is Deuflhard's natural monotonicity test, as in shooting (its norm relative to max(|z|,
 * 1)). Its solution, accurate to O(h^4), starts multiple shooting, which gives the answer to the
 * solve's tolerance, and the Jacobi test (docs/design-shooting.md).
 */
#ifndef BALLBEAM_BVP_COLLOCATION_HPP
#define BALLBEAM_BVP_COLLOCATION_HPP

#include <string>
#include <vector>

#include "ballbeam/problem.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

class StopCondition;

struct BvpSettings {
  double tol = 1e-6;          ///< Newton stops when the correction is below this (relative norm)
  int max_iter = 40;          ///< Newton iterations
  double min_damping = 1e-4;  ///< below this damping factor the iteration has failed
};

struct BvpResult {
  bool converged = false;
  std::string message;
  int iterations = 0;
  std::vector<double> t;  ///< the mesh
  std::vector<Vec8> z;    ///< z(t_k) at every mesh point
};

/// COLNEW's start: x linear from x0 to xf, costates zero, at the mesh points.
std::vector<Vec8> straight_line_guess(const Problem& problem, const std::vector<double>& t);

/// The discretisation's residual (8 (N + 1) numbers, in the order above) at `z`.
Eigen::VectorXd bvp_residual(const Problem& problem, const std::vector<double>& t,
                             const std::vector<Vec8>& z);

/// Its exact Jacobian with respect to [z_0, ..., z_N], dense (for tests; the solver
/// factorises the same blocks).
Eigen::MatrixXd bvp_jacobian(const Problem& problem, const std::vector<double>& t,
                             const std::vector<Vec8>& z);

/**
 * @brief Solve the collocation equations by damped Newton from `guess` (one z per mesh point).
 *        Fixed final time only (the free-T search runs fixed-T solves).
 * @param stop polled once per iteration; may be null
 * @throws InvalidArgument when the guess does not match the mesh, or T is free.
 */
BvpResult solve_bvp_collocation(const Problem& problem, const std::vector<double>& t,
                                std::vector<Vec8> guess, const BvpSettings& settings = {},
                                StopCondition* stop = nullptr);

/// Multiple shooting's start from the collocation: node times (t_0 = 0 < ... < t_N = T) and
/// z at t_0 .. t_{N-1}.
struct ShootingSeed {
  bool ok = false;
  std::string message;
  int iterations = 0;  ///< collocation Newton iterations, both meshes
  /// The straight line failed on every coarse mesh and so did the continuation in x0 (on
  /// meshes of up to 1600 intervals): the direct method found no path to x0.
  bool homotopy_failed = false;
  std::vector<double> node_times;
  std::vector<Vec8> nodes;
  /// The coarse solution the graded mesh was placed by (set when ok): a finer seed of the same
  /// problem can start from it (collocation_seed's `coarse_start`).
  BvpResult coarse;
};

/**
 * @brief The globalisation: collocation on a coarse uniform mesh from the straight-line
 *        guess, then on a mesh graded by the local growth rate of the linearised flow, whose
 *        points are chosen as shooting nodes so that no segment lets a mode grow by more than
 *        exp(growth_per_segment) (docs/design-shooting.md, "The globalisation").
 *
 * The growth rate at a point is the largest |Re| of the eigenvalues of dF/dz there: near a far
 * initial state it can be twenty times the rate at the target (mu = 56 against 2.8 on the
 * `large_x0_weights` case), so uniform segments sized at the target diverge.
 * `refinement`: the graded mesh has that many times the intervals (mu h = 1 / refinement).
 * `coarse_start`: a converged coarse solution of this problem (an earlier seed's `coarse`) to
 * place the graded mesh by instead of solving the coarse mesh again.
 */
ShootingSeed collocation_seed(const Problem& problem, double growth_per_segment,
                              double max_segment_length, StopCondition* stop, int refinement = 1,
                              const BvpResult* coarse_start = nullptr);

}  // namespace ballbeam

#endif  // BALLBEAM_BVP_COLLOCATION_HPP
