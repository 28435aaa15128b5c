/**
 * @file shooting_system.hpp
 * @brief Multiple shooting's equations (private to cpp/src): the shooting system of one mesh,
 *        its sparse Newton matrix, the propagation of the segments, and the linear-quadratic
 *        guess, which solves the linearised system exactly.
 *
 * The Newton method (shooting_newton.hpp) iterates on these; the mesh ladder, the collocation
 * seed and the continuation (shooting_ladder.hpp) choose the meshes and the starts;
 * shooting.cpp drives them and certifies the answer.
 */
#ifndef BALLBEAM_SRC_SHOOTING_SYSTEM_HPP
#define BALLBEAM_SRC_SHOOTING_SYSTEM_HPP

#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include <algorithm>
#include <string>
#include <vector>

#include "abd_lu.hpp"
#include "ballbeam/integrator.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam::shooting {

/// Largest growth exp(kGrowthPerSegment) of the fastest linearised mode over one segment:
/// it bounds the condition of each sensitivity matrix G_k, and short segments keep the
/// Newton iteration close to linear.
constexpr double kGrowthPerSegment = 3.0;
/// Segments no longer than this, whatever the linearised growth: the nonlinear term
/// alpha x1 x4^2 can grow faster than the linearisation at the target predicts.
constexpr double kMaxSegmentLength = 1.5;

using Vec = Eigen::VectorXd;
using SpMat = Eigen::SparseMatrix<double>;

/// Integration tolerance for a Newton tolerance: the Newton correction is measured in a norm
/// relative to max(|z|, 1), and the flow's error reaches the unknowns amplified by at most the
/// per-segment growth; two orders of magnitude below tol leave that margin.
inline double integration_tol_for(double tol) {
  return std::max(tol * 1e-2, 1e-14);
}

/// Weighted max norm: relative for entries larger than one, absolute below.
inline double scaled_norm(const Vec& v, const Vec& scale) {
  return (v.array().abs() / scale.array()).maxCoeff();
}

/**
 * The multiple-shooting system for one boundary condition x(0) = x0 (the homotopy moves x0).
 * Unknowns S = [lambda(0), z_1, ..., z_{N-1}] and, when T is free, T last; residual and
 * Jacobian as in shooting.hpp. A free T keeps the nodes at fixed fractions tau_k = t_k / T of
 * the horizon (time scaled onto [0, 1]); since the system is autonomous, the end of segment
 * k, phi over T (tau_{k+1} - tau_k) from z_k, moves with T by (tau_{k+1} - tau_k) F(end),
 * and the extra condition is H(z_0) + w = 0 (H is constant along a solution, so this is
 * H(T) = -w), whose derivative in lambda(0) is dH/dlambda = f(x0, u) (envelope theorem).
 */
class ShootingSystem {
 public:
  ShootingSystem(const Problem& problem, std::vector<double> node_times);

  int size() const { return 8 * n_seg_ - 4 + (free_T_ ? 1 : 0); }
  int segments() const { return n_seg_; }
  const Problem& problem() const { return problem_; }
  bool free_T() const { return free_T_; }
  /// The node times at the unknowns S (those of the mesh when T is fixed).
  std::vector<double> times(const Vec& S) const;
  /// The node times for the final time T (the mesh scaled onto [0, T] when T is free).
  std::vector<double> times_at(double T) const;
  /// The final time at S: the mesh's when fixed, the unknown when free.
  double final_time(const Vec& S) const { return free_T_ ? S[size() - 1] : t_.back(); }

  Vec pack(const std::vector<Vec8>& nodes) const;
  std::vector<Vec8> unpack(const Vec& S, const Vec4& x0) const;

  /// Residual from the node values and the ends phi_k(z_k) of the propagated segments.
  Vec residual(const std::vector<Vec8>& nodes, const std::vector<Vec8>& ends) const;

  /// Block-bidiagonal Jacobian from the sensitivity matrices G_k (and, when T is free, its
  /// column from the segments' ends and its row from H's gradient at the first node).
  SpMat jacobian(const std::vector<Mat8>& G, const std::vector<Vec8>& nodes,
                 const std::vector<Vec8>& ends) const;

  /// The part of a segment end's change explained by a change dT of the final time.
  Vec8 end_shift(int k, const Vec8& end, double dT) const;

 private:
  static int col_of(int k) { return k == 0 ? 0 : 4 + 8 * (k - 1); }

  /// G's rows of the end conditions: row i of G where x_i(T) is fixed, row i of E G where free.
  Eigen::Matrix<double, 8, 8> end_rows(const Mat8& G) const;
  void add_block(std::vector<Eigen::Triplet<double>>& trips, int k, const Mat8& block,
                 int rows) const;
  void add_time_terms(std::vector<Eigen::Triplet<double>>& trips, const std::vector<Vec8>& nodes,
                      const std::vector<Vec8>& ends) const;

  const Problem& problem_;
  std::vector<double> t_;
  int n_seg_;
  bool free_T_;
  Eigen::Matrix<double, 4, 8> E_;
  std::vector<double> tau_;  ///< node fractions of T, when T is free
};

/**
 * The Newton matrix's LU. With T fixed it is almost block diagonal once the end of the last
 * segment is an unknown w_N too: rows [C] (x_0 fixed), [G_k  -I] per segment, [E] (the end
 * conditions on w_N), solved by abd_lu.hpp in a tenth of the instructions SparseLU took on
 * 14 segments, a fifth on 4 (docs/design-shooting.md). A free T adds a dense column and row;
 * that system keeps a sparse LU whose pattern analysis is done once.
 */
class NewtonMatrix {
 public:
  bool factorize(const ShootingSystem& sys, const std::vector<Mat8>& G,
                 const std::vector<Vec8>& nodes, const std::vector<Vec8>& ends);
  /// -J^{-1} F; false when the result is not finite (a numerically singular matrix).
  bool correction(const Vec& F, Vec& out);

 private:
  bool blocks_ = false;  ///< the last factorisation was the block one
  AbdLu abd_;
  std::vector<Mat8> minus_identity_;
  Eigen::SparseLU<SpMat, Eigen::COLAMDOrdering<int>> lu_;
  bool analysed_ = false;
};

struct Propagation {
  bool ok = false;
  std::string message;
  std::vector<Vec8> ends;
  std::vector<Mat8> G;
  long max_steps = 0;     ///< most steps any one segment took
  double survived = 0.0;  ///< on failure: how long the failing segment's integration lasted
  bool stopped = false;   ///< on failure: the stop condition fired (see Integrator::set_stop)
};

/// The segments' ends (and, for a CVODES Integrator asked for them, their sensitivities).
template <class Integration>
Propagation propagate(Integration& flow, const std::vector<double>& t,
                      const std::vector<Vec8>& nodes, bool sensitivities) {
  Propagation out;
  const std::size_t n = nodes.size();
  out.ends.resize(n);
  if (sensitivities) out.G.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    SegmentRequest req;
    req.t0 = t[k];
    req.t1 = t[k + 1];
    req.z0 = nodes[k];
    req.sensitivities = sensitivities;
    SegmentResult res = flow.integrate(req);
    if (!res.ok) {
      out.message = res.message;
      out.survived = res.t_reached - t[k];
      out.stopped = res.stopped;
      return out;
    }
    out.ends[k] = res.z1;
    out.max_steps = std::max(out.max_steps, res.steps);
    if (sensitivities) out.G[k] = res.G;
  }
  out.ok = true;
  return out;
}

/// The LQ guess and the blocks Phi_k of the linearised flow it was solved with.
struct LqSolution {
  std::vector<Vec8> nodes;
  std::vector<Mat8> G;
};

/// The linear-quadratic guess on the mesh t (shooting.hpp's lq_guess); throws Error when the
/// linearised flow overflows over a segment or its shooting matrix is singular.
LqSolution lq_solution(const Problem& p, const std::vector<double>& t);

/// How far the LQ guess (its `nodes` on the mesh t, from lq_solution) leaves the linearisation
/// it was made with: the largest neglected term of f2, |x1 x4^2 - beta (sin x3 - x3)|, over the
/// largest linear one, beta |x3|, along the LQ trajectory (the nodes carried by their linear
/// flow to kNonlinearitySamples points a segment); 0 where x3 stays 0, infinite where the
/// trajectory is not finite.
double lq_nonlinearity(const Problem& p, const std::vector<double>& t,
                       const std::vector<Vec8>& nodes);

/// lq_solution as an outcome: false (with the reason in `why`) when it cannot be formed on this
/// mesh, which for a valid problem is an algorithmic failure (extreme parameters make the
/// linearised flow overflow or its shooting matrix singular), not a usage error.
bool try_lq_guess(const Problem& p, const std::vector<double>& t, std::vector<Vec8>& guess,
                  std::string& why, std::vector<Mat8>* blocks = nullptr);

}  // namespace ballbeam::shooting

#endif  // BALLBEAM_SRC_SHOOTING_SYSTEM_HPP
