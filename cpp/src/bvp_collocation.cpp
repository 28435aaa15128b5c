#include "ballbeam/bvp_collocation.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "abd_lu.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/stop.hpp"

namespace ballbeam {
namespace {

using Vec = Eigen::VectorXd;
using SpMat = Eigen::SparseMatrix<double>;

/// F and dF/dz at the mesh points and the midpoints, and the residual, at one iterate.
struct Discretisation {
  const Problem& p;
  const std::vector<double>& t;
  std::size_t n;  ///< intervals

  Discretisation(const Problem& problem, const std::vector<double>& times)
      : p(problem), t(times), n(times.size() - 1) {}

  double h(std::size_t k) const { return t[k + 1] - t[k]; }

  static Vec8 midpoint(const Vec8& a, const Vec8& b, const Vec8& Fa, const Vec8& Fb, double h) {
    return 0.5 * (a + b) + (h / 8.0) * (Fa - Fb);
  }

  Vec residual(const std::vector<Vec8>& z) const {
    std::vector<Vec8> F(n + 1);
    for (std::size_t k = 0; k <= n; ++k) F[k] = hamiltonian_rhs(p, z[k]);
    Vec r(8 * static_cast<Eigen::Index>(n) + 8);
    r.head<4>() = z[0].head<4>() - p.x0();
    for (std::size_t k = 0; k < n; ++k) {
      const double hk = h(k);
      const Vec8 Fm = hamiltonian_rhs(p, midpoint(z[k], z[k + 1], F[k], F[k + 1], hk));
      r.segment<8>(4 + 8 * static_cast<Eigen::Index>(k)) =
          z[k + 1] - z[k] - (hk / 6.0) * (F[k] + 4.0 * Fm + F[k + 1]);
    }
    r.tail<4>() = terminal_residual(p, z[n]);
    return r;
  }

  /// The Jacobian's blocks: rows of defect k against z_k (A) and z_{k+1} (B).
  void blocks(const std::vector<Vec8>& z, std::vector<Mat8>& A, std::vector<Mat8>& B) const {
    std::vector<Vec8> F(n + 1);
    std::vector<Mat8> J(n + 1);
    for (std::size_t k = 0; k <= n; ++k) {
      F[k] = hamiltonian_rhs(p, z[k]);
      J[k] = hamiltonian_jacobian(p, z[k]);
    }
    const Mat8 I = Mat8::Identity();
    A.resize(n);
    B.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      const double hk = h(k);
      const Mat8 Jm = hamiltonian_jacobian(p, midpoint(z[k], z[k + 1], F[k], F[k + 1], hk));
      A[k] = -I - (hk / 6.0) * (J[k] + 4.0 * Jm * (0.5 * I + (hk / 8.0) * J[k]));
      B[k] = I - (hk / 6.0) * (J[k + 1] + 4.0 * Jm * (0.5 * I - (hk / 8.0) * J[k + 1]));
    }
  }

  /// The Jacobian's entries in a fixed order: the identity of x_0 - x0, then each defect's
  /// blocks A_k and B_k row by row, then E; `emit(row, col, value)` receives them.
  template <class Emit>
  void entries(const std::vector<Vec8>& z, Emit&& emit) const {
    std::vector<Mat8> A, B;
    blocks(z, A, B);
    for (int i = 0; i < 4; ++i) emit(i, i, 1.0);
    for (std::size_t k = 0; k < n; ++k) {
      const int row = 4 + 8 * static_cast<int>(k), col = 8 * static_cast<int>(k);
      for (int i = 0; i < 8; ++i) {
        for (int j = 0; j < 8; ++j) {
          emit(row + i, col + j, A[k](i, j));
          emit(row + i, col + 8 + j, B[k](i, j));
        }
      }
    }
    const Eigen::Matrix<double, 4, 8> E = terminal_matrix(p);
    const int last = 8 * static_cast<int>(n);
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 8; ++j) emit(last + 4 + i, last + j, E(i, j));
    }
  }

  int size() const { return 8 * static_cast<int>(n) + 8; }

  /// The sparse Jacobian, rows in the residual's order.
  SpMat jacobian(const std::vector<Vec8>& z) const {
    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(4 + 128 * n + 32);
    entries(z, [&](int i, int j, double v) { triplets.emplace_back(i, j, v); });
    SpMat M(size(), size());
    M.setFromTriplets(triplets.begin(), triplets.end());
    return M;
  }
};

/// The Jacobian's blocks, factorised in almost-block-diagonal form (abd_lu.hpp).
class BlockJacobian {
 public:
  explicit BlockJacobian(const Discretisation& d) : d_(d) {
    initial_.setZero();
    initial_.leftCols<4>().setIdentity();
  }

  /// The matrix at z, factorised; false when it is singular.
  bool factorize(const std::vector<Vec8>& z) {
    d_.blocks(z, A_, B_);
    return lu_.factorize(initial_, A_, B_, terminal_matrix(d_.p));
  }
  Vec solve(const Vec& b) const { return lu_.solve(b); }

 private:
  const Discretisation& d_;
  AbdLu::Rows4 initial_;  ///< the rows of x_0 - x0
  std::vector<Mat8> A_, B_;
  AbdLu lu_;
};

Vec pack(const std::vector<Vec8>& z) {
  Vec v(8 * static_cast<Eigen::Index>(z.size()));
  for (std::size_t k = 0; k < z.size(); ++k) v.segment<8>(8 * static_cast<Eigen::Index>(k)) = z[k];
  return v;
}

std::vector<Vec8> unpack(const Vec& v) {
  std::vector<Vec8> z(static_cast<std::size_t>(v.size() / 8));
  for (std::size_t k = 0; k < z.size(); ++k) z[k] = v.segment<8>(8 * static_cast<Eigen::Index>(k));
  return z;
}

/// The correction's size relative to max(|z|, 1), per entry (shooting's norm).
double scaled(const Vec& dz, const Vec& z) {
  return (dz.array().abs() / z.array().abs().max(1.0)).maxCoeff();
}

/// The damped Newton iteration (Deuflhard's natural monotonicity test with his prediction
/// of the damping factor, as shooting's Newton).
class Newton {
 public:
  Newton(const Discretisation& d, const BvpSettings& settings, StopCondition* stop)
      : d_(d), settings_(settings), stop_(stop), lu_(d) {}

  BvpResult run(std::vector<Vec8> guess) {
    BvpResult out;
    out.t = d_.t;
    Vec z = pack(guess);
    Vec r = d_.residual(guess);
    double damping = 1.0;
    for (out.iterations = 0; out.iterations < settings_.max_iter; ++out.iterations) {
      if (stop_ != nullptr && stop_->poll()) return fail(out, stop_->describe());
      if (!r.allFinite()) return fail(out, "the residual is not finite");
      if (!lu_.factorize(unpack(z))) return fail(out, "singular Newton matrix");
      const Vec dz = lu_.solve(-r);
      const double size = scaled(dz, z);
      if (!std::isfinite(size)) return fail(out, "the Newton correction is not finite");
      if (size <= settings_.tol) {
        z += dz;
        return succeed(out, z);
      }
      if (!step(z, r, dz, size, damping)) {
        return fail(out, "no damped step passed the monotonicity test (damping " +
                             format_number(damping) + ")");
      }
    }
    return fail(out, "no convergence in " + std::to_string(settings_.max_iter) + " iterations");
  }

 private:
  /// One damped step from z along dz: z and r move on, `damping` becomes the next step's
  /// first try. False when the damping falls below the least allowed.
  bool step(Vec& z, Vec& r, const Vec& dz, double size, double& damping) {
    double lambda = std::min(1.0, damping);
    while (lambda >= settings_.min_damping) {
      const Vec trial = z + lambda * dz;
      const Vec r_trial = d_.residual(unpack(trial));
      if (!r_trial.allFinite()) {
        lambda *= 0.25;
        continue;
      }
      const Vec simplified = lu_.solve(-r_trial);
      const double theta = scaled(simplified, z) / size;
      // Deuflhard's estimate of the best damping from the deviation of the simplified step.
      const double deviation = scaled(simplified - (1.0 - lambda) * dz, z);
      const double predicted =
          deviation > 0.0 ? std::min(1.0, 0.5 * size * lambda * lambda / deviation) : 1.0;
      if (theta < 1.0 - 0.25 * lambda) {
        z = trial;
        r = r_trial;
        damping = lambda == 1.0 ? 1.0 : std::min(1.0, std::max(predicted, 2.0 * lambda));
        return true;
      }
      lambda = std::min(0.5 * lambda, predicted);
    }
    damping = lambda;
    return false;
  }

  BvpResult& fail(BvpResult& out, const std::string& why) {
    out.converged = false;
    out.message = why + " after " + std::to_string(out.iterations) + " iterations";
    return out;
  }

  BvpResult& succeed(BvpResult& out, const Vec& z) {
    out.converged = true;
    out.z = unpack(z);
    ++out.iterations;
    out.message = "converged in " + std::to_string(out.iterations) + " iterations";
    return out;
  }

  const Discretisation& d_;
  BvpSettings settings_;
  StopCondition* stop_;
  BlockJacobian lu_;
};

void require_matching(const Problem& p, const std::vector<double>& t, const std::vector<Vec8>& z) {
  if (t.size() < 2 || z.size() != t.size()) {
    throw InvalidArgument("bvp collocation: the guess must have one z per mesh point (" +
                          std::to_string(t.size()) + "), got " + std::to_string(z.size()));
  }
  if (p.free_T()) throw InvalidArgument("bvp collocation: the final time must be fixed");
}

/// Coarse mesh: intervals per second of horizon, and their least and largest number; a coarse
/// solve that fails is tried again on kCoarseRetries meshes, each twice as fine.
constexpr double kCoarsePerSecond = 2.0;
constexpr int kCoarseMin = 12;
constexpr int kCoarseMax = 400;
constexpr int kCoarseRetries = 2;
/// The graded mesh: growth of the fastest mode over one interval (h mu), and its least and
/// largest number of intervals. At h mu = 1 Hermite-Simpson's local error, about
/// (h mu)^5 / 2880 relative, is 3e-4: inside shooting's region of convergence, which then
/// takes 2-4 iterations (docs/design-shooting.md has the measurements).
constexpr double kGradedGrowth = 1.0;
constexpr int kGradedMin = 16;
constexpr int kGradedMax = 4000;
/// Newton tolerances: the coarse solve only places the graded mesh; the graded one seeds
/// shooting, whose Newton then needs a few iterations.
constexpr double kCoarseTol = 1e-3;
constexpr double kGradedTol = 1e-8;
/// The seed's shooting mesh: segments of up to kMaxGrowthFactor times the growth asked for,
/// when that keeps their number near kFewSegments (seed_intervals_per_segment).
constexpr int kFewSegments = 24;
constexpr double kMaxGrowthFactor = 2.0;
/// Where Newton fails on the graded mesh from the coarse solution, the coarse mesh is refined
/// (settled_coarse) until the total growth along its solution changes by at most kSettled, each
/// refinement solved to kStepTol, and the graded mesh placed again from that.
constexpr double kSettled = 0.25;
constexpr double kStepTol = 1e-4;
/// Newton iterations of the first graded solve before the coarse mesh is refined: at most 12
/// were needed over issue 24's map and tools/bench_broad.py's cases where it converges; where
/// it fails it does so by damping after 20-25 iterations of 10 ms each (2000 intervals).
constexpr int kGradedIterations = 15;

/// The coarse solve's fallback when the straight line fails on every coarse mesh: a
/// continuation in x0, x0(s) = xf + s (x0 - xf) from z = [xf, 0] at s = 0, on the coarse mesh,
/// whose intervals are halved when the step in s falls below kMinStep. Far initial states whose
/// costates reach 1e5-1e6 need it (x0 = (6, 0, -0.75, 0) of the paper's problem: 384 intervals,
/// 17 steps, 0.12 s, where the straight line fails on every mesh; docs/design-shooting.md).
constexpr double kFirstStep = 0.25;
constexpr double kMinStep = 1.0 / 64.0;
constexpr int kContinuationMax = 1600;
constexpr int kContinuationSteps = 100;
constexpr int kContinuationIterations = 15;
constexpr double kContinuationTol = 1e-4;

/// The problem with the initial state x0(s) = xf + s (x0 - xf).
Problem with_x0_at(const Problem& p, double s) {
  return p.with_x0(p.xf() + s * (p.x0() - p.xf()));
}

/// z on the mesh with every interval halved (midpoints linear).
std::vector<Vec8> halved(const std::vector<Vec8>& z) {
  std::vector<Vec8> out;
  out.reserve(2 * z.size() - 1);
  for (std::size_t k = 0; k + 1 < z.size(); ++k) {
    out.push_back(z[k]);
    out.push_back(0.5 * (z[k] + z[k + 1]));
  }
  out.push_back(z.back());
  return out;
}

BvpResult coarse_by_continuation(const Problem& p, int n, const BvpSettings& final_settings,
                                 StopCondition* stop, int& iterations) {
  std::vector<double> t = uniform_grid(p.T(), n + 1);
  Vec8 zf = Vec8::Zero();
  zf.head<4>() = p.xf();
  std::vector<Vec8> done(t.size(), zf), before = done;
  double s_done = 0.0, s_before = 0.0, ds = kFirstStep;
  BvpResult last;
  for (int step = 0; step < kContinuationSteps && s_done < 1.0; ++step) {
    if (ds < kMinStep) {
      if (2 * n > kContinuationMax) break;
      n *= 2;
      t = uniform_grid(p.T(), n + 1);
      done = halved(done);
      before = halved(before);
      ds = std::min(kFirstStep, 4.0 * ds);
    }
    const double s = std::min(1.0, s_done + ds);
    // The secant through the last two solutions predicts (the first step starts at [xf, 0]).
    std::vector<Vec8> guess = done;
    if (s_done > 0.0) {
      const double w = (s - s_done) / (s_done - s_before);
      for (std::size_t k = 0; k < guess.size(); ++k) guess[k] += w * (done[k] - before[k]);
    }
    BvpSettings settings = final_settings;
    if (s < 1.0) settings.tol = kContinuationTol;
    settings.max_iter = kContinuationIterations;
    last = solve_bvp_collocation(with_x0_at(p, s), t, guess, settings, stop);
    iterations += last.iterations;
    if (stop != nullptr && stop->stopped()) break;
    if (!last.converged) {
      ds *= 0.5;
      continue;
    }
    before = std::move(done);
    done = last.z;
    s_before = s_done;
    s_done = s;
    if (last.iterations <= 4) ds *= 2.0;
  }
  if (!(s_done >= 1.0)) {
    last.converged = false;
    last.message = "the continuation in x0 stalled at s = " + format_number(s_done) + " on " +
                   std::to_string(n) + " intervals";
  }
  return last;
}

/// Graded intervals per shooting segment of the seed: growth_per_segment's worth of growth
/// (each interval adds graded_growth), or more when that makes more than kFewSegments
/// segments, up to kMaxGrowthFactor times as much. A segment is a CVODES restart of the
/// sensitivity pass, the bulk of a far state's solve: x0 = (5, 0, -0.75, 0) of the map had 131
/// segments (14 % fewer instructions with 66), box 19 of the broad list 50 (14 % with 25),
/// `large_x0_weights` 26 (5 % with 19); no problem of the map, the broad list or bench.py's
/// cases took longer or changed its answer (docs/design-shooting.md, item 13). The finer seed
/// (refinement > 1) keeps growth_per_segment: at x0 = (6, 0, -0.75, 0) it took 25 iterations on
/// 519 segments and a third more instructions than its 14 on 1038.
int seed_intervals_per_segment(int intervals, double growth_per_segment, double graded_growth,
                               int refinement) {
  const int base = std::max(1, static_cast<int>(growth_per_segment / graded_growth));
  if (refinement > 1 || intervals / base <= kFewSegments) return base;
  const int most = std::max(base, static_cast<int>(kMaxGrowthFactor * base));
  return std::clamp((intervals + kFewSegments - 1) / kFewSegments, base, most);
}

/// The largest |Re(eigenvalue)| of dF/dz at z: the local growth rate of the linearised flow.
double growth_rate(const Problem& p, const Vec8& z) {
  const Mat8 J = hamiltonian_jacobian(p, z);
  if (!J.allFinite()) return 0.0;
  return Eigen::EigenSolver<Mat8>(J, false).eigenvalues().real().cwiseAbs().maxCoeff();
}

/// Phi(t_k) = int_0^t_k rho dt with rho = max(growth rate, 1 / T) (trapezoid rule).
std::vector<double> cumulative_growth(const Problem& p, const BvpResult& coarse) {
  std::vector<double> phi(coarse.t.size(), 0.0);
  double before = std::max(growth_rate(p, coarse.z[0]), 1.0 / p.T());
  for (std::size_t k = 1; k < coarse.t.size(); ++k) {
    const double now = std::max(growth_rate(p, coarse.z[k]), 1.0 / p.T());
    phi[k] = phi[k - 1] + 0.5 * (before + now) * (coarse.t[k] - coarse.t[k - 1]);
    before = now;
  }
  return phi;
}

/// The mesh on which Phi grows by equal steps, with z interpolated linearly from the coarse
/// solution onto it.
void graded_mesh(const BvpResult& coarse, const std::vector<double>& phi, int n,
                 std::vector<double>& t, std::vector<Vec8>& z) {
  t.assign(static_cast<std::size_t>(n) + 1, 0.0);
  z.assign(t.size(), Vec8::Zero());
  std::size_t j = 0;
  for (std::size_t k = 0; k < t.size(); ++k) {
    const double target = phi.back() * static_cast<double>(k) / n;
    while (j + 2 < phi.size() && phi[j + 1] < target) ++j;
    const double w = std::clamp((target - phi[j]) / (phi[j + 1] - phi[j]), 0.0, 1.0);
    t[k] = coarse.t[j] + w * (coarse.t[j + 1] - coarse.t[j]);
    z[k] = coarse.z[j] + w * (coarse.z[j + 1] - coarse.z[j]);
  }
  t.front() = 0.0;
  t.back() = coarse.t.back();
}

/**
 * The coarse solution refined until the growth it grades by has settled: the uniform mesh's
 * intervals halved (z interpolated, solved to kStepTol from there) until the total growth
 * Phi(T) along two successive solutions differs by at most kSettled of the latter, or the mesh
 * would exceed kContinuationMax intervals. `iterations` gains every solve's. A coarse
 * solution far from the answer (costates 4x too large on 168 intervals) grades the mesh where
 * its own growth is, not the answer's, and Newton then fails on that graded mesh.
 */
BvpResult settled_coarse(const Problem& p, BvpResult coarse, StopCondition* stop, int& iterations) {
  BvpSettings settings;
  settings.tol = kStepTol;
  double before = cumulative_growth(p, coarse).back();
  while (2 * (coarse.t.size() - 1) <= static_cast<std::size_t>(kContinuationMax)) {
    const std::vector<double> t =
        uniform_grid(p.T(), static_cast<int>(2 * (coarse.t.size() - 1)) + 1);
    BvpResult finer = solve_bvp_collocation(p, t, halved(coarse.z), settings, stop);
    iterations += finer.iterations;
    if (!finer.converged) return finer;
    coarse = std::move(finer);
    const double after = cumulative_growth(p, coarse).back();
    if (std::abs(after - before) <= kSettled * after) break;
    before = after;
  }
  return coarse;
}

/// The graded mesh placed by the growth along `coarse` (at h mu = graded_growth, between
/// kGradedMin and kGradedMax times `refinement` intervals) into `t`, solved there to kGradedTol
/// in at most max_iter Newton iterations from `coarse` interpolated.
BvpResult solve_graded(const Problem& p, const BvpResult& coarse, double graded_growth,
                       int refinement, int max_iter, StopCondition* stop, std::vector<double>& t) {
  const std::vector<double> phi = cumulative_growth(p, coarse);
  const int n = std::clamp(static_cast<int>(std::ceil(phi.back() / graded_growth)),
                           kGradedMin * refinement, kGradedMax * refinement);
  std::vector<Vec8> guess;
  graded_mesh(coarse, phi, n, t, guess);
  BvpSettings settings;
  settings.tol = kGradedTol;
  settings.max_iter = max_iter;
  return solve_bvp_collocation(p, t, guess, settings, stop);
}

/**
 * The coarse uniform mesh's solution from the straight line, retried on kCoarseRetries meshes
 * each twice as fine, then by the continuation in x0 (coarse_by_continuation), into `coarse`.
 * False when every try failed (the reason in seed.message, seed.homotopy_failed when the
 * continuation stalled); seed.iterations gains every solve's.
 */
bool coarse_stage(const Problem& p, StopCondition* stop, ShootingSeed& seed, BvpResult& coarse) {
  int n0 =
      std::clamp(static_cast<int>(std::ceil(kCoarsePerSecond * p.T())), kCoarseMin, kCoarseMax);
  BvpSettings coarse_settings;
  coarse_settings.tol = kCoarseTol;
  for (int attempt = 0;; ++attempt, n0 *= 2) {
    const std::vector<double> t0 = uniform_grid(p.T(), n0 + 1);
    coarse = solve_bvp_collocation(p, t0, straight_line_guess(p, t0), coarse_settings, stop);
    seed.iterations += coarse.iterations;
    if (coarse.converged) return true;
    if (stop != nullptr && stop->stopped()) {
      seed.message = "collocation on " + std::to_string(n0) + " intervals: " + coarse.message;
      return false;
    }
    if (attempt == kCoarseRetries) {
      const std::string straight = coarse.message;
      coarse = coarse_by_continuation(p, n0, coarse_settings, stop, seed.iterations);
      if (coarse.converged) return true;
      seed.homotopy_failed = stop == nullptr || !stop->stopped();
      seed.message = "collocation on up to " + std::to_string(n0) +
                     " intervals from the straight line: " + straight + "; " + coarse.message;
      return false;
    }
  }
}

}  // namespace

std::vector<Vec8> straight_line_guess(const Problem& p, const std::vector<double>& t) {
  std::vector<Vec8> z(t.size(), Vec8::Zero());
  for (std::size_t k = 0; k < t.size(); ++k) {
    const double s = t[k] / t.back();
    z[k].head<4>() = (1.0 - s) * p.x0() + s * p.xf();
  }
  return z;
}

Eigen::VectorXd bvp_residual(const Problem& p, const std::vector<double>& t,
                             const std::vector<Vec8>& z) {
  require_matching(p, t, z);
  return Discretisation(p, t).residual(z);
}

Eigen::MatrixXd bvp_jacobian(const Problem& p, const std::vector<double>& t,
                             const std::vector<Vec8>& z) {
  require_matching(p, t, z);
  return Eigen::MatrixXd(Discretisation(p, t).jacobian(z));
}

BvpResult solve_bvp_collocation(const Problem& p, const std::vector<double>& t,
                                std::vector<Vec8> guess, const BvpSettings& settings,
                                StopCondition* stop) {
  require_matching(p, t, guess);
  guess.front().head<4>() = p.x0();
  const Discretisation d(p, t);
  Newton newton(d, settings, stop);
  return newton.run(std::move(guess));
}

}  // namespace ballbeam

namespace ballbeam {

ShootingSeed collocation_seed(const Problem& p, double growth_per_segment,
                              double max_segment_length, StopCondition* stop, int refinement,
                              const BvpResult* coarse_start) {
  if (refinement < 1) throw InvalidArgument("collocation_seed: refinement must be at least 1");
  const double graded_growth = kGradedGrowth / refinement;
  ShootingSeed seed;
  BvpResult coarse;
  if (coarse_start != nullptr && coarse_start->converged) {
    require_matching(p, coarse_start->t, coarse_start->z);
    coarse = *coarse_start;
  } else if (!coarse_stage(p, stop, seed, coarse)) {
    return seed;
  }
  std::vector<double> t1;
  BvpResult graded =
      solve_graded(p, coarse, graded_growth, refinement, kGradedIterations, stop, t1);
  seed.iterations += graded.iterations;
  const bool settled = !graded.converged && (stop == nullptr || !stop->stopped());
  if (settled) {
    coarse = settled_coarse(p, std::move(coarse), stop, seed.iterations);
    if (coarse.converged) {
      graded = solve_graded(p, coarse, graded_growth, refinement, BvpSettings{}.max_iter, stop, t1);
      seed.iterations += graded.iterations;
    }
  }
  const int n1 = static_cast<int>(t1.size()) - 1;
  if (!graded.converged) {
    seed.message = "collocation on " + std::to_string(n1) + " graded intervals: " + graded.message;
    return seed;
  }
  // Shooting nodes among the graded mesh points: a segment ends before Phi has grown by
  // growth_per_segment over it (each interval adds graded_growth) or it exceeds the length.
  // Beyond kFewSegments segments, each takes more growth, up to kMaxGrowthFactor times
  // growth_per_segment, so that the mesh stays near kFewSegments.
  const int per_segment =
      seed_intervals_per_segment(n1, growth_per_segment, graded_growth, refinement);
  std::size_t start = 0;
  seed.node_times.push_back(0.0);
  seed.nodes.push_back(graded.z[0]);
  for (std::size_t k = 1; k < t1.size(); ++k) {
    const bool last = k + 1 == t1.size();
    const bool long_enough = static_cast<int>(k - start) >= per_segment ||
                             (k + 1 < t1.size() && t1[k + 1] - t1[start] > max_segment_length);
    if (last || long_enough) {
      seed.node_times.push_back(t1[k]);
      if (!last) seed.nodes.push_back(graded.z[k]);
      start = k;
    }
  }
  seed.ok = true;
  seed.coarse = coarse;
  seed.message = "collocation on " + std::to_string(coarse.t.size() - 1) + " + " +
                 std::to_string(n1) + " graded intervals (" + std::to_string(seed.iterations) +
                 " iterations" + (settled ? ", the coarse mesh refined" : "") + ")";
  return seed;
}

}  // namespace ballbeam
