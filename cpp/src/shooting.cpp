#include "ballbeam/shooting.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <unsupported/Eigen/MatrixFunctions>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include "ballbeam/bvp_collocation.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/flow.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/options.hpp"
#include "ballbeam/stop.hpp"

namespace ballbeam {
namespace {

/// Largest growth exp(kGrowthPerSegment) of the fastest linearised mode over one segment:
/// it bounds the condition of each sensitivity matrix G_k, and short segments keep the
/// Newton iteration close to linear.
constexpr double kGrowthPerSegment = 3.0;
/// Segments no longer than this, whatever the linearised growth: the nonlinear term
/// alpha x1 x4^2 can grow faster than the linearisation at the target predicts.
constexpr double kMaxSegmentLength = 1.5;
/// The automatic mesh is refined at most kMeshAttempts - 1 times, and to at most
/// kMaxRefinedSegments segments (shooting.hpp), before continuation is tried.
constexpr int kMeshAttempts = 5;
constexpr int kMaxContinuationSegments = 1000;
/// Newton iterations allowed per continuation step: a step that needs more is better halved.
constexpr int kContinuationNewtonIterations = 30;
/// A Newton iteration whose damping stays below kStallDamping for kStallIterations
/// consecutive steps has stalled.
constexpr double kStallDamping = 0.02;
constexpr int kStallIterations = 5;
/// On a mesh that can still be refined, an iteration whose trial steps fail to integrate this
/// many times in a row (the damped trajectories diverge) gives the mesh up. Such failures
/// each cost up to a step budget: in the far corner of the paper's grid (x0 = (4, 0, -0.3, 0))
/// the 4-segment mesh spent 3.4 s on them, 95% of the solve, before the 16-segment mesh
/// converged in 0.07 s.
constexpr int kDivergedTrialsPerMesh = 3;
/// Smallest damping factor tried before the Newton method gives up.
constexpr double kMinDamping = 1e-8;
/// Newton iterations from the LQ guess on the automatic mesh before the collocation seed is
/// tried: the paper's case takes 14; a guess that needs more is far from the solution, and
/// from the seed Newton takes 2-4 (docs/design-shooting.md, "The globalisation").
constexpr int kLqIterations = 20;
/// Step budget of the Newton iterations' integrations per segment: kStepBudgetFactor times
/// what the initial guess needed, at least kMinStepBudget (the guess's own pass may take
/// kFirstPassSteps). Residuals are integrated at one tolerance throughout, so a trial that
/// needs several times the guess's steps is spinning up, not merely more accurate.
constexpr long kStepBudgetFactor = 4;
constexpr long kMinStepBudget = 1000;
constexpr long kFirstPassSteps = 10000;
/// The LQ guess's own pass has a fifth of that: far from the solution (far initial states,
/// heavy weights) it spins the beam up, and the collocation seed takes over after it fails.
/// That failure cost 10 000 steps on the first segment of `large_x0_weights` (about 3 ms).
constexpr long kLqFirstPassSteps = 2000;
/// Convergence also asks the scaled defects to be below kResidualFactor times the correction
/// (or tol): each G_k amplifies a node error by up to exp(kGrowthPerSegment) ~ 20, so defects
/// of up to 20 times the node error are what a correct linearisation predicts.
constexpr double kResidualFactor = 20.0;
/// A secant-updated Jacobian whose line search damps below this is replaced by a fresh one.
constexpr double kSecantDamping = 0.25;

using Clock = std::chrono::steady_clock;
using Vec = Eigen::VectorXd;
using SpMat = Eigen::SparseMatrix<double>;

/// Integration tolerance for a Newton tolerance: the Newton correction is measured in a norm
/// relative to max(|z|, 1), and the flow's error reaches the unknowns amplified by at most the
/// per-segment growth; two orders of magnitude below tol leave that margin.
double integration_tol_for(double tol) {
  return std::max(tol * 1e-2, 1e-14);
}

/// Weighted max norm: relative for entries larger than one, absolute below.
double scaled_norm(const Vec& v, const Vec& scale) {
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
  ShootingSystem(const Problem& problem, std::vector<double> node_times)
      : problem_(problem),
        t_(std::move(node_times)),
        n_seg_(static_cast<int>(t_.size()) - 1),
        free_T_(problem.free_T()),
        E_(terminal_matrix(problem)) {
    if (free_T_) {
      for (double t : t_) tau_.push_back(t / t_.back());
      tau_.back() = 1.0;
    }
  }

  int size() const { return 8 * n_seg_ - 4 + (free_T_ ? 1 : 0); }
  int segments() const { return n_seg_; }
  bool free_T() const { return free_T_; }
  /// The node times at the unknowns S (those of the mesh when T is fixed).
  std::vector<double> times(const Vec& S) const {
    if (!free_T_) return t_;
    std::vector<double> t(tau_.size());
    const double T = S[size() - 1];
    for (std::size_t k = 0; k < t.size(); ++k) t[k] = T * tau_[k];
    return t;
  }
  /// The node times for the final time T (the mesh scaled onto [0, T] when T is free).
  std::vector<double> times_at(double T) const {
    Vec S = Vec::Zero(size());
    if (free_T_) S[size() - 1] = T;
    return times(S);
  }
  /// The final time at S: the mesh's when fixed, the unknown when free.
  double final_time(const Vec& S) const { return free_T_ ? S[size() - 1] : t_.back(); }

  Vec pack(const std::vector<Vec8>& nodes) const {
    Vec S(size());
    S.head<4>() = nodes[0].tail<4>();
    for (int k = 1; k < n_seg_; ++k) S.segment<8>(4 + 8 * (k - 1)) = nodes[k];
    if (free_T_) S[size() - 1] = t_.back();
    return S;
  }

  std::vector<Vec8> unpack(const Vec& S, const Vec4& x0) const {
    std::vector<Vec8> nodes(static_cast<std::size_t>(n_seg_));
    nodes[0].head<4>() = x0;
    nodes[0].tail<4>() = S.head<4>();
    for (int k = 1; k < n_seg_; ++k) nodes[k] = S.segment<8>(4 + 8 * (k - 1));
    return nodes;
  }

  /// Residual from the node values and the ends phi_k(z_k) of the propagated segments.
  Vec residual(const std::vector<Vec8>& nodes, const std::vector<Vec8>& ends) const {
    Vec F(size());
    for (int k = 0; k + 1 < n_seg_; ++k) F.segment<8>(8 * k) = ends[k] - nodes[k + 1];
    F.segment<4>(8 * n_seg_ - 8) = terminal_residual(problem_, ends[n_seg_ - 1]);
    if (free_T_) F[size() - 1] = hamiltonian(problem_, nodes[0]) + problem_.time_weight();
    return F;
  }

  /// Block-bidiagonal Jacobian from the sensitivity matrices G_k (and, when T is free, its
  /// column from the segments' ends and its row from H's gradient at the first node).
  SpMat jacobian(const std::vector<Mat8>& G, const std::vector<Vec8>& nodes,
                 const std::vector<Vec8>& ends) const {
    std::vector<Eigen::Triplet<double>> trips;
    trips.reserve(static_cast<std::size_t>(81 * n_seg_ + 4));
    for (int k = 0; k < n_seg_; ++k) {
      const bool last = k + 1 == n_seg_;
      // The last block's rows are the end conditions E z(T) (rows of G where fixed).
      const Eigen::Matrix<double, 8, 8> block = last ? end_rows(G[k]) : G[k];
      add_block(trips, k, block, last ? 4 : 8);
      if (!last) {
        for (int i = 0; i < 8; ++i) trips.emplace_back(8 * k + i, col_of(k + 1) + i, -1.0);
      }
    }
    if (free_T_) add_time_terms(trips, nodes, ends);
    SpMat J(size(), size());
    J.setFromTriplets(trips.begin(), trips.end());
    return J;
  }

  /// The part of a segment end's change explained by a change dT of the final time.
  Vec8 end_shift(int k, const Vec8& end, double dT) const {
    if (!free_T_ || dT == 0.0) return Vec8::Zero();
    return (tau_[k + 1] - tau_[k]) * dT * hamiltonian_rhs(problem_, end);
  }

 private:
  static int col_of(int k) { return k == 0 ? 0 : 4 + 8 * (k - 1); }

  /// G's rows of the end conditions: row i of G where x_i(T) is fixed, row i of E G where free.
  Eigen::Matrix<double, 8, 8> end_rows(const Mat8& G) const {
    Eigen::Matrix<double, 8, 8> out = G;
    for (int i = 0; i < 4; ++i) {
      if (problem_.free_final(i)) out.row(i) = E_.row(i) * G;
    }
    return out;
  }

  void add_block(std::vector<Eigen::Triplet<double>>& trips, int k, const Mat8& block,
                 int rows) const {
    const int first_col = (k == 0) ? 4 : 0;  // z_0's state part is fixed by x0
    for (int j = first_col; j < 8; ++j) {
      for (int i = 0; i < rows; ++i) {
        trips.emplace_back(8 * k + i, col_of(k) + j - first_col, block(i, j));
      }
    }
  }

  void add_time_terms(std::vector<Eigen::Triplet<double>>& trips, const std::vector<Vec8>& nodes,
                      const std::vector<Vec8>& ends) const {
    const int col_T = size() - 1;
    for (int k = 0; k < n_seg_; ++k) {
      Vec8 d = end_shift(k, ends[k], 1.0);
      const int rows = k + 1 < n_seg_ ? 8 : 4;
      if (rows == 4) d.head<4>() = E_ * d;
      for (int i = 0; i < rows; ++i) trips.emplace_back(8 * k + i, col_T, d[i]);
    }
    const Vec8 gradient = hamiltonian_gradient(problem_, nodes[0]);
    for (int j = 0; j < 4; ++j) trips.emplace_back(col_T, j, gradient[4 + j]);
  }

  const Problem& problem_;
  std::vector<double> t_;
  int n_seg_;
  bool free_T_;
  Eigen::Matrix<double, 4, 8> E_;
  std::vector<double> tau_;  ///< node fractions of T, when T is free
};

/// A sparse LU whose pattern analysis is done once per system.
class NewtonMatrix {
 public:
  bool factorize(const SpMat& J) {
    if (!analysed_) {
      lu_.analyzePattern(J);
      analysed_ = true;
    }
    lu_.factorize(J);
    return lu_.info() == Eigen::Success;
  }
  /// -J^{-1} F; false when the result is not finite (a numerically singular matrix).
  bool correction(const Vec& F, Vec& out) {
    out = -lu_.solve(F);
    return lu_.info() == Eigen::Success && out.allFinite();
  }

 private:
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

struct NewtonOutcome {
  Status status = Status::MaxIterations;
  std::string message;
  int iterations = 0;
  int jacobians = 0;
  std::vector<Vec8> nodes;
  double T = 0.0;  ///< the final time of `nodes` (the free one's value when T is free)
  /// When the guess itself could not be integrated: how long its failing segment lasted.
  double guess_survived = -1.0;
  /// The mesh was given up after NewtonSettings::max_diverged diverged trials in a row.
  bool trials_diverged = false;
};

/// The integrators of one solve: the RKF78 flow for residual passes (flow.hpp), CVODES for
/// the sensitivity passes that give the Newton matrix.
struct Flows {
  Flow residual;
  Integrator sensitivity;
};

struct NewtonSettings {
  double tol = 1e-10;          ///< on the scaled correction
  int max_iter = 100;          ///< Newton iterations
  double jacobian_tol = 1e-4;  ///< CVODES tolerance of the sensitivity passes
  bool verbose = false;
  /// Consecutive failed trial integrations in one iteration after which the mesh is given
  /// up (0: never; the damping goes on down to kMinDamping).
  int max_diverged = 0;
  /// Whether a trial that diverges with a secant-updated or linearised Jacobian takes a fresh
  /// CVODES pass; the LQ guess's probe before the collocation seed does not (on far states
  /// such passes along spinning trajectories were two thirds of a solve).
  bool retry_fresh = true;
};

/**
 * Damped Newton method on one mesh with the natural monotonicity test (Deuflhard, "Newton
 * Methods for Nonlinear Problems", 2004, Sec. 3.3: the error-oriented global Newton method
 * NLEQ-ERR).
 *
 * Residual passes run on the RKF78 flow at the solve's integration tolerance; they cost tens
 * of microseconds. CVODES's sensitivity passes cost about fifty times as much, so they are
 * taken rarely and at the looser `jacobian_tol` (an error of relative size e in the Jacobian
 * only slows the contraction by about e): between them each block G_k is corrected by the
 * secant (Broyden) rank-one update from the accepted step, which keeps the block sparsity (as
 * in multiple-shooting codes since Bock's MUSCOD), and a fresh pass is taken only when an
 * updated Jacobian fails the monotonicity test or contracts slowly.
 */
class Newton {
 public:
  Newton(const ShootingSystem& sys, Flows& flows, const Vec4& x0, const NewtonSettings& settings,
         StopCondition& stop)
      : sys_(sys), flows_(flows), x0_(x0), settings_(settings), stop_(stop) {}

  /// `approximate_G`: blocks to start the secant updates from instead of a CVODES pass (the
  /// LQ guess's linearised flow); empty: a CVODES pass at the guess.
  NewtonOutcome run(const std::vector<Vec8>& guess, const std::vector<Mat8>& approximate_G) {
    S_ = sys_.pack(guess);
    if (stop_.poll()) return stopped(0);
    if (std::optional<NewtonOutcome> failed = start(guess, approximate_G)) return *failed;
    for (int it = 1; it <= settings_.max_iter; ++it) {
      out_.iterations = it;
      if (stop_.poll()) return stopped(it);
      if (!lu_.correction(F_, dx_)) {
        return fail(Status::SingularJacobian, "the Newton matrix is singular");
      }
      scale_ = S_.cwiseAbs().cwiseMax(1.0);
      norm_dx_ = scaled_norm(dx_, scale_);
      predict_damping();
      Trial trial;
      const Step step = damped_step(it, trial);
      if (step == Step::Failed) return failure_;
      if (step == Step::RetryFresh) {
        if (!refresh_jacobian(S_, sys_.unpack(S_, x0_), it)) return failure_;
        prev_norm_ = 0.0;
        continue;
      }
      if (std::optional<NewtonOutcome> done = accept(trial, it)) return *done;
    }
    return fail(Status::MaxIterations,
                "no convergence in " + std::to_string(settings_.max_iter) + " Newton iterations");
  }

 private:
  struct Trial {
    Vec S;
    std::vector<Vec8> nodes;
    Propagation prop;
    Vec dx_bar;  ///< simplified correction at the trial point
    double norm_bar = 0.0;
  };
  enum class Step { Accepted, RetryFresh, Failed };

  NewtonOutcome fail(Status status, std::string why) {
    out_.status = status;
    out_.message = std::move(why);
    out_.nodes = sys_.unpack(S_, x0_);
    out_.T = sys_.final_time(S_);
    return out_;
  }

  /// The stop condition fired (polled here or inside an integration): say where.
  NewtonOutcome stopped(int it) {
    return fail(stop_.status(), stop_.describe() +
                                    (it == 0 ? std::string(" at the initial guess")
                                             : " in Newton iteration " + std::to_string(it)) +
                                    " on " + std::to_string(sys_.segments()) + " segments");
  }

  /// Integrate the guess, set the step budgets from it and take the first Jacobian.
  std::optional<NewtonOutcome> start(const std::vector<Vec8>& guess,
                                     const std::vector<Mat8>& approximate_G) {
    // The guess's own integration gets a budget too (kFirstPassSteps per segment, the LQ
    // guess's, which brings its linearised blocks, kLqFirstPassSteps): an LQ guess far from
    // the nonlinear solution can drive the beam into ever faster spinning.
    flows_.residual.set_max_steps(approximate_G.empty() ? kFirstPassSteps : kLqFirstPassSteps);
    if (!residual_at(S_, guess, current_)) {
      if (current_.stopped) return stopped(0);
      out_.guess_survived = current_.survived;
      return fail(Status::IntegrationFailure,
                  "integration from the initial guess failed: " + current_.message);
    }
    F_ = sys_.residual(guess, current_.ends);
    // A trial point whose segments need far more steps than the guess's is diverging (or
    // oscillating ever faster): cut it short and damp, rather than spend the step budget.
    const long budget = std::max(kMinStepBudget, kStepBudgetFactor * current_.max_steps);
    flows_.residual.set_max_steps(budget);
    flows_.sensitivity.set_max_steps(budget);
    // The linearised flow's blocks are the LQ guess's own Jacobian: when they serve, the
    // secant updates correct them and no CVODES pass is needed until a step fails with them.
    if (approximate_G.size() == guess.size()) {
      G_ = approximate_G;
      if (lu_.factorize(sys_.jacobian(G_, guess, current_.ends))) {
        fresh_ = false;
        return std::nullopt;
      }
    }
    if (!refresh_jacobian(S_, guess, 0)) return failure_;
    return std::nullopt;
  }

  bool residual_at(const Vec& S, const std::vector<Vec8>& z, Propagation& prop) {
    if (!valid_time(S, prop)) return false;
    prop = propagate(flows_.residual, sys_.times(S), z, false);
    return prop.ok;
  }

  /// A CVODES sensitivity pass and the factorisation of its Newton matrix; false (with
  /// failure_ set) when either fails.
  bool refresh_jacobian(const Vec& S, const std::vector<Vec8>& z, int it) {
    const double jtol = settings_.jacobian_tol;
    flows_.sensitivity.set_tolerances(jtol, jtol);
    Propagation prop = propagate(flows_.sensitivity, sys_.times(S), z, true);
    ++out_.jacobians;
    fresh_ = true;
    const std::string where =
        it == 0 ? std::string(" at the initial guess") : " at iteration " + std::to_string(it);
    if (prop.stopped || stop_.stopped()) {
      failure_ = stopped(it);
      return false;
    }
    if (!prop.ok) {
      failure_ = fail(Status::IntegrationFailure,
                      "sensitivity integration failed: " + prop.message + where);
      return false;
    }
    G_ = std::move(prop.G);
    if (!lu_.factorize(sys_.jacobian(G_, z, prop.ends))) {
      failure_ = fail(Status::SingularJacobian, "the Newton matrix is singular" + where);
      return false;
    }
    return true;
  }

  /// Deuflhard's prediction of the damping factor from the last two corrections.
  void predict_damping() {
    if (prev_norm_ > 0.0) {
      const double denom = scaled_norm(prev_bar_ - dx_, scale_) * norm_dx_;
      const double mu = denom > 0.0 ? prev_norm_ * prev_bar_norm_ / denom * lambda_ : 1.0;
      lambda_ = std::min(1.0, mu);
    }
    lambda_ = std::max(lambda_, kMinDamping);
  }

  /// The line search: damp until the simplified correction shrinks (the monotonicity test).
  Step damped_step(int it, Trial& trial) {
    int diverged = 0;
    while (true) {
      trial.S = S_ + lambda_ * dx_;
      trial.nodes = sys_.unpack(trial.S, x0_);
      const bool integrated = residual_at(trial.S, trial.nodes, trial.prop);
      if (trial.prop.stopped) {
        failure_ = stopped(it);
        return Step::Failed;
      }
      if (!integrated && settings_.verbose) {
        std::fprintf(stderr, "  newton %3d  segments %4d  lambda %.3g  integration failed: %s\n",
                     it, sys_.segments(), lambda_, trial.prop.message.c_str());
      }
      // A trial that diverges with a secant-updated (or linearised) Jacobian blames it.
      if (!integrated && !fresh_ && settings_.retry_fresh) return Step::RetryFresh;
      diverged = integrated ? 0 : diverged + 1;
      if (settings_.max_diverged > 0 && diverged >= settings_.max_diverged) {
        out_.trials_diverged = true;
        failure_ = fail(Status::IntegrationFailure,
                        "the damped Newton steps diverged (" + std::to_string(diverged) +
                            " trial integrations failed in iteration " + std::to_string(it) +
                            ", the last down to lambda " + std::to_string(lambda_) +
                            "): " + trial.prop.message);
        return Step::Failed;
      }
      if (integrated) {
        if (!lu_.correction(sys_.residual(trial.nodes, trial.prop.ends), trial.dx_bar)) {
          failure_ = fail(Status::SingularJacobian, "the Newton matrix became singular");
          return Step::Failed;
        }
        trial.norm_bar = scaled_norm(trial.dx_bar, scale_);
        const double theta = trial.norm_bar / norm_dx_;
        log_step(it, trial.norm_bar, theta);
        if (theta <= 1.0 - lambda_ / 4.0 || (lambda_ == 1.0 && trial.norm_bar <= settings_.tol)) {
          return Step::Accepted;
        }
      }
      // A secant-updated Jacobian is damped like a fresh one, down to kSecantDamping; below
      // that it is likely the culprit and a fresh one is taken.
      if (!fresh_ && lambda_ <= kSecantDamping) return Step::RetryFresh;
      lambda_ = reduced_damping(integrated, trial);
      if (lambda_ < kMinDamping) {
        failure_ =
            integrated
                ? fail(Status::LineSearchFailure, "no damped Newton step reduced the correction")
                : fail(Status::IntegrationFailure,
                       "integration failed for every damped step: " + trial.prop.message);
        return Step::Failed;
      }
    }
  }

  /// The damping after a rejected trial: halved when the trial did not integrate, otherwise
  /// Deuflhard's a posteriori estimate, kept within [0.1, 0.5] of the last.
  double reduced_damping(bool integrated, const Trial& trial) const {
    if (!integrated) return 0.5 * lambda_;
    const double w = scaled_norm(trial.dx_bar - (1.0 - lambda_) * dx_, scale_);
    const double mu = w > 0.0 ? 0.5 * norm_dx_ * lambda_ * lambda_ / w : 0.5 * lambda_;
    return std::max(std::min(mu, 0.5 * lambda_), 0.1 * lambda_);
  }

  void log_step(int it, double norm_bar, double theta) const {
    if (!settings_.verbose) return;
    std::fprintf(stderr,
                 "  newton %3d  segments %4d  |dx| %.3e  lambda %.3g  |dx_bar| %.3e  "
                 "theta %.3f  %s\n",
                 it, sys_.segments(), norm_dx_, lambda_, norm_bar, theta,
                 fresh_ ? "fresh " : "secant");
  }

  /// Converged when what remains after applying the simplified correction is within tol:
  /// about theta * norm_bar for an iteration contracting by theta (Deuflhard's a posteriori
  /// estimate), asked to be a tenth of tol, or norm_bar itself below tol. The defects must
  /// agree with the correction's size too: a secant-updated Jacobian could otherwise make a
  /// correction look smaller than the error it leaves.
  bool converged(const Trial& trial) const {
    const double tol = settings_.tol;
    const double theta = trial.norm_bar / norm_dx_;
    const bool small_correction =
        trial.norm_bar <= tol ||
        (theta <= 0.5 && theta / (1.0 - theta) * trial.norm_bar <= 0.1 * tol);
    return lambda_ == 1.0 && small_correction &&
           scaled_norm(F_, scale_) <= kResidualFactor * std::max(tol, trial.norm_bar);
  }

  /// Take the accepted trial; returns the outcome when the iteration ends here.
  std::optional<NewtonOutcome> accept(Trial& trial, int it) {
    // Stalled: heavily damped steps, again and again, mean the guess is outside Newton's
    // region of convergence on this mesh; say so early so that a finer mesh or the
    // continuation can take over.
    small_steps_ = lambda_ < kStallDamping ? small_steps_ + 1 : 0;
    if (small_steps_ >= kStallIterations) {
      return fail(Status::LineSearchFailure, "the Newton iteration stalled (damping below " +
                                                 std::to_string(kStallDamping) + " for " +
                                                 std::to_string(kStallIterations) + " iterations)");
    }
    const std::vector<Vec8> old_nodes = sys_.unpack(S_, x0_);
    const double dT = sys_.final_time(trial.S) - sys_.final_time(S_);
    S_ = trial.S;
    F_ = sys_.residual(trial.nodes, trial.prop.ends);
    // Convergence is judged with a Jacobian that a CVODES pass stands behind: the linearised
    // blocks, secant-updated, can make a correction look far smaller than the error it leaves
    // (x0 = (1.8, 0, 0.28, 0) "converged" in 6 iterations 2.3e-8 from the solution at tol
    // 1e-10). Their first convergence takes a fresh pass and one more step instead.
    const bool done = converged(trial);
    if (done && out_.jacobians == 0) {
      current_ = std::move(trial.prop);
      if (!refresh_jacobian(trial.S, trial.nodes, it)) return failure_;
      prev_norm_ = 0.0;
      return std::nullopt;
    }
    if (done) {
      S_ += trial.dx_bar;
      out_.status = Status::Converged;
      out_.message = "converged in " + std::to_string(it) + " Newton iterations";
      out_.nodes = sys_.unpack(S_, x0_);
      out_.T = sys_.final_time(S_);
      return out_;
    }
    // Every accepted step updates the Jacobian: a residual pass costs a fiftieth of a
    // sensitivity pass, so slow contraction is cheaper than a fresh Jacobian.
    secant_update(old_nodes, dT, trial);
    current_ = std::move(trial.prop);
    if (!lu_.factorize(sys_.jacobian(G_, trial.nodes, current_.ends))) {
      if (!refresh_jacobian(trial.S, trial.nodes, it)) return failure_;
    } else {
      fresh_ = false;
    }
    prev_norm_ = norm_dx_;
    prev_bar_ = trial.dx_bar;
    prev_bar_norm_ = trial.norm_bar;
    return std::nullopt;
  }

  /// Secant update of each block: G_k dz_k must reproduce the observed change of phi_k, less
  /// the part a change dT of a free final time explains.
  void secant_update(const std::vector<Vec8>& old_nodes, double dT, const Trial& trial) {
    for (std::size_t k = 0; k < G_.size(); ++k) {
      const Vec8 dz = trial.nodes[k] - old_nodes[k];
      const double dz2 = dz.squaredNorm();
      if (dz2 > 0.0) {
        const Vec8 change = trial.prop.ends[k] - current_.ends[k] -
                            sys_.end_shift(static_cast<int>(k), current_.ends[k], dT);
        G_[k] += (change - G_[k] * dz) * dz.transpose() / dz2;
      }
    }
  }

  /// A free final time must stay in (0, kMaxHorizon]: a trial beyond fails like a trial that
  /// does not integrate (and is damped).
  bool valid_time(const Vec& S, Propagation& prop) const {
    const double T = sys_.final_time(S);
    if (T > 0.0 && T <= kMaxHorizon) return true;
    prop = Propagation{};
    prop.message =
        "the free final time left (0, " + format_number(kMaxHorizon) + "]: T = " + format_number(T);
    return false;
  }

  const ShootingSystem& sys_;
  Flows& flows_;
  const Vec4 x0_;
  const NewtonSettings settings_;
  StopCondition& stop_;

  NewtonOutcome out_;
  NewtonOutcome failure_;
  NewtonMatrix lu_;
  std::vector<Mat8> G_;
  Vec S_, F_, dx_, scale_;
  Propagation current_;  ///< the residual pass at S_
  double norm_dx_ = 0.0;
  double lambda_ = 1.0;
  bool fresh_ = true;
  int small_steps_ = 0;
  double prev_norm_ = 0.0, prev_bar_norm_ = 0.0;
  Vec prev_bar_;
};

NewtonOutcome newton(const ShootingSystem& sys, Flows& flows, const Vec4& x0,
                     const std::vector<Vec8>& guess, const NewtonSettings& settings,
                     StopCondition& stop, const std::vector<Mat8>& approximate_G = {}) {
  return Newton(sys, flows, x0, settings, stop).run(guess, approximate_G);
}

NewtonSettings newton_settings(const ShootingOptions& options) {
  NewtonSettings settings;
  settings.tol = options.tol;
  settings.max_iter = options.max_iter;
  // Values below the integration tolerance act as that tolerance (shooting.hpp).
  settings.jacobian_tol = std::max(options.jacobian_tol, integration_tol_for(options.tol));
  settings.verbose = options.verbose;
  return settings;
}

/// Final, sensitivity-free pass at the solve tolerance: trajectory, cost, diagnostics.
void finish(Solution& sol, Flow& flow, const ShootingOptions& options) {
  const Problem& p = sol.problem;
  const int n_seg = sol.segments();
  const int n_out =
      options.output_points > 0 ? options.output_points : automatic_output_points(p.T());
  sol.t = uniform_grid(p.T(), n_out);
  sol.z.clear();
  sol.z.reserve(sol.t.size());

  double cost = 0.0, residual = 0.0;
  Vec8 zT = Vec8::Zero();
  std::size_t i = 0;
  for (int k = 0; k < n_seg; ++k) {
    const double t0 = sol.node_times[k], t1 = sol.node_times[k + 1];
    const std::size_t first = i;
    while (i < sol.t.size() && (sol.t[i] < t1 || k == n_seg - 1)) ++i;
    SegmentRequest req;
    req.t0 = t0;
    req.t1 = t1;
    req.z0 = sol.nodes[k];
    req.cost = true;
    req.output_times = sol.t.data() + first;
    req.n_output = static_cast<int>(i - first);
    SegmentResult res = flow.integrate(req);
    if (res.stopped) return;  // the caller reports the stop
    if (!res.ok) {
      sol.status = Status::IntegrationFailure;
      sol.message = "final integration failed: " + res.message;
      return;
    }
    cost += res.cost;
    sol.z.insert(sol.z.end(), res.outputs.begin(), res.outputs.end());
    const double defect = (k + 1 < n_seg) ? (res.z1 - sol.nodes[k + 1]).cwiseAbs().maxCoeff()
                                          : terminal_residual(p, res.z1).cwiseAbs().maxCoeff();
    residual = std::max(residual, defect);
    zT = res.z1;
  }
  sol.cost = cost + terminal_cost(p, zT.head<4>(), p.T());
  sol.boundary_residual =
      std::max(residual, (sol.nodes[0].head<4>() - p.x0()).cwiseAbs().maxCoeff());
  if (p.free_T()) {
    // The free final time's condition H(T) = -w, at the integrated end.
    sol.boundary_residual =
        std::max(sol.boundary_residual, std::abs(hamiltonian(p, zT) + p.time_weight()));
  }
  sol.hamiltonian.resize(sol.z.size());
  double spread = 0.0;
  for (std::size_t j = 0; j < sol.z.size(); ++j) {
    sol.hamiltonian[j] = hamiltonian(p, sol.z[j]);
    spread = std::max(spread, std::abs(sol.hamiltonian[j] - sol.hamiltonian[0]));
  }
  sol.hamiltonian_spread = spread;
}

}  // namespace

void ShootingOptions::validate() const {
  check_options(OptionScope::Shooting, {{"tol", tol},
                                        {"max_iter", max_iter},
                                        {"segments", segments},
                                        {"max_steps", static_cast<double>(max_steps)},
                                        {"output_points", output_points},
                                        {"max_continuation_steps", max_continuation_steps},
                                        {"jacobian_tol", jacobian_tol},
                                        {"max_time", max_time}});
  if (!initial_nodes.empty()) {
    if (static_cast<int>(initial_nodes.size()) > kMaxSegments) {
      throw InvalidArgument("initial_nodes must have at most " + std::to_string(kMaxSegments) +
                            " entries");
    }
    for (const Vec8& z : initial_nodes) {
      if (!z.allFinite()) throw InvalidArgument("initial_nodes must be finite");
    }
  }
}

int automatic_segments(const Problem& p) {
  const Linearisation lin = linearise_at_target(p);
  // A linearisation that overflows (extreme alpha, beta, Q, R or xf) has no meaningful
  // growth rate; the segment length alone decides, and the LQ guess reports the failure.
  double mu = 0.0;
  if (lin.M.allFinite()) {
    mu = std::max(Eigen::EigenSolver<Mat8>(lin.M, false).eigenvalues().real().maxCoeff(), 0.0);
  }
  const double by_growth = std::isnan(mu) ? 0.0 : std::ceil(p.T() * mu / kGrowthPerSegment);
  const double by_length = std::ceil(p.T() / kMaxSegmentLength);
  const double n = std::max({2.0, by_growth, by_length});
  return static_cast<int>(std::min(n, static_cast<double>(kMaxSegments)));
}

namespace {

/// The LQ guess and the blocks Phi_k of the linearised flow it was solved with.
struct LqSolution {
  std::vector<Vec8> nodes;
  std::vector<Mat8> G;
};

LqSolution lq_solution(const Problem& p, const std::vector<double>& t) {
  // With w = z - zf the linearised system is w' = M w + c; over a segment of length h,
  // exp([[M, c], [0, 0]] h) = [[Phi, psi], [0, 1]] gives w(t + h) = Phi w(t) + psi.
  // The linear multiple-shooting system is then solved exactly by one Newton step from w = 0.
  const Linearisation lin = linearise_at_target(p);
  const int n_seg = static_cast<int>(t.size()) - 1;
  Vec8 zf = Vec8::Zero();
  zf.head<4>() = p.xf();
  ShootingSystem sys(p, t);
  std::vector<Vec8> nodes(static_cast<std::size_t>(n_seg), zf);
  nodes[0].head<4>() = p.x0();
  std::vector<Vec8> ends(nodes.size());
  std::vector<Mat8> G(nodes.size());
  for (int k = 0; k < n_seg; ++k) {
    Eigen::Matrix<double, 9, 9> aug = Eigen::Matrix<double, 9, 9>::Zero();
    aug.topLeftCorner<8, 8>() = lin.M * (t[k + 1] - t[k]);
    aug.topRightCorner<8, 1>() = lin.c * (t[k + 1] - t[k]);
    const Eigen::Matrix<double, 9, 9> E = aug.exp();
    if (!E.allFinite()) {
      // Every segment of a uniform mesh has the same exponential: fail now, not after all.
      throw Error("the linear-quadratic guess overflows over a segment of " +
                  std::to_string(t[k + 1] - t[k]) + " s");
    }
    G[k] = E.topLeftCorner<8, 8>();
    ends[k] = zf + G[k] * (nodes[k] - zf) + E.topRightCorner<8, 1>();
  }
  NewtonMatrix lu;
  Vec dS;
  if (!lu.factorize(sys.jacobian(G, nodes, ends)) ||
      !lu.correction(sys.residual(nodes, ends), dS)) {
    throw Error("the linear-quadratic guess is singular");
  }
  return {sys.unpack(sys.pack(nodes) + dS, p.x0()), std::move(G)};
}

}  // namespace

std::vector<Vec8> lq_guess(const Problem& p, const std::vector<double>& t) {
  return lq_solution(p, t).nodes;
}

namespace {

/// lq_guess as an outcome: false (with the reason in `why`) when it cannot be formed on this
/// mesh, which for a valid problem is an algorithmic failure (extreme parameters make the
/// linearised flow overflow or its shooting matrix singular), not a usage error.
bool try_lq_guess(const Problem& p, const std::vector<double>& t, std::vector<Vec8>& guess,
                  std::string& why, std::vector<Mat8>* blocks = nullptr) {
  try {
    LqSolution lq = lq_solution(p, t);
    guess = std::move(lq.nodes);
    if (blocks != nullptr) *blocks = std::move(lq.G);
  } catch (const Error& error) {
    why = error.what();
    return false;
  }
  if (!std::all_of(guess.begin(), guess.end(), [](const Vec8& z) { return z.allFinite(); })) {
    why = "the linear-quadratic guess is not finite";
    return false;
  }
  return true;
}

}  // namespace

namespace {

/**
 * Homotopy x0(s) = xf + s (x0 - xf), s: 0 -> 1, on a fixed mesh. At s = 0 the solution is
 * z = [xf, 0] everywhere and its tangent in s is the LQ guess's deviation from it, the first
 * predictor; later the secant through the last two solutions predicts. Intermediate problems
 * are solved to a loose tolerance, the last one to the requested tolerance.
 */
NewtonOutcome continuation(const Problem& problem, const ShootingSystem& sys, Flows& flows,
                           const std::vector<Vec8>& lq, const ShootingOptions& options,
                           int& iterations, int& steps, StopCondition& stop) {
  Vec8 zf = Vec8::Zero();
  zf.head<4>() = problem.xf();
  const Vec4 dx0 = problem.x0() - problem.xf();
  std::vector<Vec8> done(lq.size(), zf), tangent(lq.size());
  for (std::size_t k = 0; k < lq.size(); ++k) tangent[k] = lq[k] - zf;
  double s_done = 0.0, ds = 0.25;
  const double loose_tol = std::max(options.tol, std::min(1e-6, std::sqrt(options.tol)));
  NewtonOutcome last;
  while (true) {
    if (steps >= options.max_continuation_steps || ds < 1e-4) {
      NewtonOutcome out;
      out.status = Status::ContinuationFailure;
      out.message = "continuation in x0 stalled at s = " + std::to_string(s_done) + " after " +
                    std::to_string(steps) + " steps (last Newton: " + last.message + ")";
      return out;
    }
    ++steps;
    const double s = std::min(1.0, s_done + ds);
    std::vector<Vec8> predicted(done.size());
    for (std::size_t k = 0; k < done.size(); ++k) {
      predicted[k] = done[k] + (s - s_done) * tangent[k];
    }
    const bool final_step = s >= 1.0;
    NewtonSettings settings = newton_settings(options);
    settings.tol = final_step ? options.tol : loose_tol;
    settings.max_iter = std::min(options.max_iter, kContinuationNewtonIterations);
    const double itol = integration_tol_for(settings.tol);
    flows.residual.set_tolerances(itol, itol);
    last = newton(sys, flows, problem.xf() + s * dx0, predicted, settings, stop);
    if (options.verbose) {
      std::fprintf(stderr, "continuation s = %.6f: %s\n", s, last.message.c_str());
    }
    iterations += last.iterations;
    if (stop.stopped()) {
      last.message +=
          " (continuation step " + std::to_string(steps) + ", s = " + std::to_string(s) + ")";
      return last;
    }
    if (last.status != Status::Converged) {
      ds *= 0.5;
      continue;
    }
    if (final_step) return last;
    for (std::size_t k = 0; k < done.size(); ++k) {
      tangent[k] = (last.nodes[k] - done[k]) / (s - s_done);
    }
    done = last.nodes;
    s_done = s;
    // Easy steps lengthen the next one; a hard one (many iterations) keeps it.
    if (last.iterations <= 5) {
      ds *= 2.0;
    } else if (last.iterations <= 10) {
      ds *= 1.5;
    }
  }
}

/// Least time for a double integrator with |acceleration| <= alpha beta to go from
/// (x0_1, x0_2) to (xf_1, 0): a lower bound on the time the ball needs when it moves toward the
/// pivot (xf_1 between 0 and x0_1), since alpha x1 x4^2 then opposes the motion. 0 otherwise.
double minimum_time_hint(const Problem& p) {
  if (p.free_final(0)) return 0.0;  // the ball need not reach xf1
  const double x1 = p.x0()[0], target = p.xf()[0];
  const bool inward =
      (x1 >= 0.0) ? (target >= 0.0 && target <= x1) : (target <= 0.0 && target >= x1);
  if (!inward) return 0.0;
  const double a = p.alpha() * p.beta();
  const double d = x1 - target, v = p.x0()[1];
  // Bang-bang: decelerate toward the target first if the stopping point overshoots it.
  if (d + v * std::abs(v) / (2.0 * a) > 0.0) return (v + 2.0 * std::sqrt(v * v / 2.0 + a * d)) / a;
  return (-v + 2.0 * std::sqrt(v * v / 2.0 - a * d)) / a;
}

/// CVODES settings of the sensitivity passes (reported as the solution's integrator) and the
/// RKF78 settings of the residual and final passes, both at the solve's integration tolerance.
IntegratorSettings sensitivity_settings(const ShootingOptions& options) {
  IntegratorSettings settings;
  settings.max_steps = options.max_steps;
  settings.lmm = options.lmm;
  settings.corrector = options.corrector;
  settings.rtol = settings.atol = integration_tol_for(options.tol);
  settings.sensitivities = true;
  settings.quadrature = false;
  return settings;
}

FlowSettings flow_settings(const ShootingOptions& options) {
  FlowSettings settings;
  settings.max_steps = options.max_steps;
  settings.rtol = settings.atol = integration_tol_for(options.tol);
  return settings;
}

/// Where the mesh ladder (and the continuation) ended: the outcome and its mesh.
struct MeshOutcome {
  NewtonOutcome result;
  std::vector<double> t;
  int iterations = 0;
  int continuation_steps = 0;
};

/// Newton from the LQ guess (or the user's nodes) on one mesh.
/// `probe`: the LQ guess's first try before the collocation seed, given up at its first
/// diverged trial, without a fresh CVODES pass for it.
NewtonOutcome newton_on_mesh(const Problem& problem, const ShootingOptions& options, Flows& flows,
                             StopCondition& stop, const std::vector<double>& t, int max_diverged,
                             bool probe = false) {
  std::vector<Vec8> guess;
  std::vector<Mat8> lq_blocks;
  std::string why;
  if (!options.initial_nodes.empty()) {
    guess = options.initial_nodes;
    guess[0].head<4>() = problem.x0();
  } else if (!try_lq_guess(problem, t, guess, why, &lq_blocks)) {
    NewtonOutcome failed;
    failed.status = Status::SingularJacobian;
    failed.message = why + " (on " + std::to_string(t.size() - 1) + " segments)";
    return failed;
  }
  NewtonSettings settings = newton_settings(options);
  settings.max_diverged = probe ? 1 : max_diverged;
  settings.retry_fresh = !probe;
  const ShootingSystem sys(problem, t);
  return newton(sys, flows, problem.x0(), guess, settings, stop, lq_blocks);
}

/// Newton from the collocation's seed (bvp_collocation.hpp) on the mesh the seed chose, into
/// `out` when it converges; otherwise `out` keeps what it had and the outcome says why.
NewtonOutcome from_collocation(const Problem& problem, const ShootingOptions& options, Flows& flows,
                               StopCondition& stop, MeshOutcome& out) {
  const ShootingSeed seed = collocation_seed(problem, kGrowthPerSegment, kMaxSegmentLength, &stop);
  if (options.verbose) std::fprintf(stderr, "seed: %s\n", seed.message.c_str());
  NewtonOutcome result;
  if (!seed.ok) {
    result.status = stop.stopped() ? stop.status() : Status::LineSearchFailure;
    result.message = stop.stopped() ? stop.describe() + " in the collocation seed" : seed.message;
    return result;
  }
  const ShootingSystem sys(problem, seed.node_times);
  result = newton(sys, flows, problem.x0(), seed.nodes, newton_settings(options), stop, {});
  out.iterations += result.iterations;
  if (options.verbose) {
    std::fprintf(stderr, "mesh of %zu segments from the seed: %s\n", seed.nodes.size(),
                 result.message.c_str());
  }
  result.message += " from a " + seed.message;
  if (result.status == Status::Converged) {
    out.result = result;
    out.t = seed.node_times;
  }
  return result;
}

/**
 * Meshes to try, finer each time: shorter segments make the shooting system more nearly
 * linear in its unknowns, which widens Newton's region of convergence (in the limit it is a
 * collocation method's). The mesh doubles after a failed Newton iteration; when the guess
 * itself cannot be integrated over a segment (it spins the beam ever faster), the next mesh
 * has segments of half the time it lasted. A user's mesh (or initial guess) is tried alone.
 */
MeshOutcome mesh_ladder(const Problem& problem, const ShootingOptions& options, Flows& flows,
                        StopCondition& stop) {
  const bool user_mesh = options.segments > 0 || !options.initial_nodes.empty();
  int n_seg = !options.initial_nodes.empty() ? static_cast<int>(options.initial_nodes.size())
              : options.segments > 0         ? options.segments
                                             : automatic_segments(problem);
  MeshOutcome out;
  if (options.collocation_start && !user_mesh) {
    out.result = from_collocation(problem, options, flows, stop, out);
    return out;
  }
  bool seeded = user_mesh;  // whether the collocation seed has had its turn
  ShootingOptions first = options;
  if (!seeded) first.max_iter = std::min(options.max_iter, kLqIterations);
  for (int attempt = 0;; ++attempt) {
    out.t = uniform_grid(problem.T(), n_seg + 1);
    if (stop.poll()) {
      out.result.status = stop.status();
      out.result.message = stop.describe() + " before the Newton iteration on " +
                           std::to_string(n_seg) + " segments";
      return out;
    }
    const bool refinable =
        !user_mesh && attempt + 1 < kMeshAttempts && 2 * n_seg <= kMaxRefinedSegments;
    out.result = newton_on_mesh(problem, seeded ? options : first, flows, stop, out.t,
                                refinable ? kDivergedTrialsPerMesh : 0, !seeded);
    out.iterations += out.result.iterations;
    if (options.verbose) {
      std::fprintf(stderr, "mesh of %d segments: %s\n", n_seg, out.result.message.c_str());
    }
    if (out.result.status == Status::Converged || stop.stopped() || user_mesh ||
        attempt + 1 >= kMeshAttempts) {
      return out;
    }
    // The LQ guess failed (or was slow) on the automatic mesh: the globalisation by
    // collocation; when it fails too, the LQ guess has the same mesh again with every
    // iteration if it ran out of them, then the finer meshes.
    if (!seeded) {
      seeded = true;
      NewtonOutcome from_seed = from_collocation(problem, options, flows, stop, out);
      if (from_seed.status == Status::Converged) return out;
      if (stop.stopped()) {
        out.result = std::move(from_seed);
        return out;
      }
      const bool cut_short =
          out.result.status == Status::MaxIterations || out.result.trials_diverged;
      if (cut_short && attempt + 1 < kMeshAttempts) {
        --attempt;
        continue;
      }
    }
    int next = 2 * n_seg;
    if (out.result.guess_survived > 0.0) {
      const double wanted = std::ceil(2.0 * problem.T() / out.result.guess_survived);
      next = std::max(next, static_cast<int>(std::min(wanted, 1e9)));
    }
    if (next > kMaxRefinedSegments) return out;
    n_seg = next;
  }
}

/// The continuation in x0 on the ladder's last mesh, when the ladder failed. Continuation
/// costs tens of Newton solves: on meshes beyond kMaxContinuationSegments (very long horizons
/// with very fast modes) the failure is reported instead of taking minutes.
void continue_if_failed(const Problem& problem, const ShootingOptions& options, Flows& flows,
                        StopCondition& stop, MeshOutcome& mesh) {
  if (mesh.result.status == Status::Converged || stop.stopped() || !options.continuation ||
      static_cast<int>(mesh.t.size()) - 1 > kMaxContinuationSegments) {
    return;
  }
  std::vector<Vec8> lq;
  std::string why;
  if (!try_lq_guess(problem, mesh.t, lq, why)) return;
  const ShootingSystem sys(problem, mesh.t);
  mesh.result = continuation(problem, sys, flows, lq, options, mesh.iterations,
                             mesh.continuation_steps, stop);
}

/// The problem with T fixed at its value (the free-T solve's starting problem).
Problem fixed_time(const Problem& p) {
  FinalConditions ends = p.final_conditions();
  ends.free_T = false;
  ends.time_weight = 0.0;
  return Problem(p.alpha(), p.beta(), p.T(), p.x0(), p.xf(), p.Q(), p.R(), p.limits(), ends);
}

/// Fixed-T solves of a free-T problem's outer iteration: at most this many, and close enough
/// for the Newton method with T as an unknown once H is within kFreeTimeClose (relative) of -w.
constexpr int kFreeTimeSolves = 40;
constexpr double kFreeTimeClose = 0.05;

/// One fixed-T solve of the outer iteration: its outcome and r = ln(-H) - ln(w), which falls
/// as T grows (H rises towards 0 from below; H >= 0 counts as -infinity: T is too long).
struct FixedTimeSolve {
  MeshOutcome mesh;
  double T = 0.0;
  double r = 0.0;
};

FixedTimeSolve solve_fixed_time(const Problem& problem, double T, const ShootingOptions& options,
                                const std::vector<Vec8>& warm, Flows& flows, StopCondition& stop) {
  const Problem fixed = fixed_time(problem.with_T(T));
  FixedTimeSolve out;
  out.T = T;
  if (!warm.empty()) {
    ShootingOptions from_warm = options;
    from_warm.initial_nodes = warm;
    out.mesh = mesh_ladder(fixed, from_warm, flows, stop);
  }
  if (warm.empty() || (out.mesh.result.status != Status::Converged && !stop.stopped())) {
    out.mesh = mesh_ladder(fixed, options, flows, stop);
    continue_if_failed(fixed, options, flows, stop, out.mesh);
  }
  if (out.mesh.result.status == Status::Converged) {
    const double H = hamiltonian(fixed, out.mesh.result.nodes[0]);
    out.r = H < 0.0 ? std::log(-H) - std::log(problem.time_weight())
                    : -std::numeric_limits<double>::infinity();
  }
  return out;
}

/// The next T of the outer iteration: a secant step in r, kept inside the bracket of the root
/// (bisected when it leaves it) and within a factor 2 of the last T.
double next_free_time(const FixedTimeSolve& last, const FixedTimeSolve* before, double low,
                      double high) {
  double T = last.r > 0.0 ? 1.5 * last.T : last.T / 1.5;
  if (before != nullptr && std::isfinite(last.r) && std::isfinite(before->r) &&
      last.r != before->r) {
    T = last.T - last.r * (last.T - before->T) / (last.r - before->r);
  }
  T = std::clamp(T, 0.5 * last.T, 2.0 * last.T);
  if (!(T > low && T < high)) T = std::isfinite(high) ? 0.5 * (low + high) : 2.0 * low;
  return std::min(T, kMaxHorizon);
}

/**
 * A free final time. The fixed-T optimum J*(T) has the derivative H, so the optimal T solves
 * H(T) = -w. An outer iteration of fixed-T solves (each warm-started from the last) finds a T
 * whose H is within kFreeTimeClose of -w, by a safeguarded secant method on ln(-H), which is
 * nearly linear in T (H decays like exp(-2 mu T) with the system's slowest stable rate mu);
 * then the Newton method with T as an unknown (time scaled onto [0, 1]) converges from its
 * nodes. Its Jacobian is taken at the integration tolerance: dT/dlambda(0) is a small
 * difference of the sensitivities, which jacobian_tol's looser passes blur.
 */
MeshOutcome free_time_outcome(const Problem& problem, const ShootingOptions& options, Flows& flows,
                              StopCondition& stop) {
  FixedTimeSolve last = solve_fixed_time(problem, problem.T(), options, {}, flows, stop);
  std::optional<FixedTimeSolve> before;
  double low = 0.0, high = std::numeric_limits<double>::infinity();
  int solves = 1, iterations = last.mesh.iterations;
  const auto failed = [&](const std::string& why) {
    if (last.mesh.result.status == Status::Converged) {
      last.mesh.result.status = Status::ContinuationFailure;
    }
    last.mesh.result.message = "with T free, " + why + ": " + last.mesh.result.message;
    last.mesh.iterations = iterations;
    return last.mesh;
  };
  while (std::abs(last.r) > kFreeTimeClose) {
    if (last.mesh.result.status != Status::Converged || stop.stopped()) {
      return failed("the fixed-T problem at T = " + format_number(last.T));
    }
    (last.r > 0.0 ? low : high) = last.T;
    if (solves >= kFreeTimeSolves || (std::isfinite(high) && !(high - low > 1e-9 * high))) {
      return failed("no T with H(T) = -w found in " + std::to_string(solves) +
                    " fixed-T solves (last T = " + format_number(last.T) + ")");
    }
    const double T = next_free_time(last, before ? &*before : nullptr, low, high);
    FixedTimeSolve next =
        solve_fixed_time(problem, T, options, last.mesh.result.nodes, flows, stop);
    if (options.verbose) {
      std::fprintf(stderr, "free T: T = %.10g, ln(-H/w) = %.3e (%s)\n", T, next.r,
                   next.mesh.result.message.c_str());
    }
    ++solves;
    iterations += next.mesh.iterations;
    before = std::move(last);
    last = std::move(next);
  }
  if (last.mesh.result.status != Status::Converged || stop.stopped()) {
    return failed("the fixed-T problem at T = " + format_number(last.T));
  }
  const ShootingSystem sys(problem, last.mesh.t);
  NewtonSettings settings = newton_settings(options);
  settings.jacobian_tol = integration_tol_for(options.tol);
  MeshOutcome mesh = last.mesh;
  mesh.result = newton(sys, flows, problem.x0(), last.mesh.result.nodes, settings, stop);
  mesh.iterations = iterations + mesh.result.iterations;
  const std::string start =
      std::to_string(solves) + " fixed-T solves to T = " + format_number(last.T);
  if (mesh.result.status == Status::Converged) {
    mesh.t = sys.times_at(mesh.result.T);
    mesh.result.message += " with T free (after " + start + ")";
  } else {
    mesh.result.message = "with T free, after " + start + ": " + mesh.result.message;
  }
  return mesh;
}

/// The second-order test of the converged extremal: one that is not a minimum is not the
/// answer, whatever its residuals (second_order.hpp).
void check_minimum(Solution& sol) {
  sol.second_order = check_second_order(sol.problem, sol.node_times, sol.nodes, sol.z.back());
  if (sol.second_order.minimum) return;
  const std::string found = "the Newton method " + sol.message +
                            " to an extremal with J = " + format_number(sol.cost) + ": ";
  sol.status = sol.second_order.checked ? Status::NotAMinimum : Status::IntegrationFailure;
  sol.message = found + sol.second_order.message;
}

/// The final pass over the converged nodes (trajectory, cost, diagnostics) and the
/// independent check of what the Newton method claims.
IntegratorStats certify(Solution& sol, const ShootingOptions& options, StopCondition& stop) {
  Flow flow(sol.problem, flow_settings(options));
  flow.set_stop(&stop);
  finish(sol, flow, options);
  if (stop.stopped()) {
    sol.status = stop.status();
    sol.message =
        stop.describe() + " in the final integration, after the Newton method " + sol.message;
  }
  if (sol.continuation_steps > 0) {
    sol.message += " after " + std::to_string(sol.continuation_steps) + " continuation steps";
  }
  // The defects of the final integration, relative to the solution's size, must be of the
  // integration tolerance's order (they are ~1e-11 for the paper's case at tol 1e-10).
  // sqrt(tol) only flags a wrong answer, never a merely imprecise one.
  double size = 1.0;
  for (const Vec8& z : sol.z) size = std::max(size, z.cwiseAbs().maxCoeff());
  if (sol.converged() && !(sol.boundary_residual <= std::sqrt(options.tol) * size)) {
    sol.status = Status::IntegrationFailure;
    sol.message =
        "the converged nodes do not integrate to a continuous trajectory "
        "(boundary residual " +
        std::to_string(sol.boundary_residual) + ")";
  }
  if (sol.converged()) check_minimum(sol);
  return flow.stats();
}

/// A failed solve whose horizon is shorter than gravity allows says so.
void explain_failure(Solution& sol) {
  const Problem& problem = sol.problem;
  if (const double tmin = minimum_time_hint(problem); problem.T() < 1.5 * tmin) {
    sol.message += "; note: T = " + std::to_string(problem.T()) + " is close to or below " +
                   std::to_string(tmin) +
                   " s, the least time in which gravity alone (acceleration <= alpha beta) can "
                   "bring the ball to rest at xf1; the centrifugal term only pushes the ball "
                   "away from the pivot, so the target may be unreachable";
  }
}

}  // namespace

Solution solve_shooting(const Problem& problem, const ShootingOptions& options) {
  return with_stop_of(options,
                      [&](StopCondition& stop) { return solve_shooting(problem, options, stop); });
}

Solution solve_shooting(const Problem& problem, const ShootingOptions& options,
                        StopCondition& stop) {
  options.validate();
  require_modelled_limits(problem, Method::Shooting);
  const auto start = Clock::now();
  Solution sol;
  sol.problem = problem;
  Flows flows{Flow(problem, flow_settings(options)),
              Integrator(problem, sensitivity_settings(options))};
  flows.residual.set_stop(&stop);
  flows.sensitivity.set_stop(&stop);

  MeshOutcome mesh;
  if (problem.free_T()) {
    mesh = free_time_outcome(problem, options, flows, stop);
  } else {
    mesh = mesh_ladder(problem, options, flows, stop);
    continue_if_failed(problem, options, flows, stop, mesh);
  }

  sol.status = mesh.result.status;
  sol.message = mesh.result.message;
  sol.iterations = mesh.iterations;
  sol.continuation_steps = mesh.continuation_steps;
  sol.integrator = sensitivity_settings(options);
  IntegratorStats final_stats;
  if (sol.converged()) {
    if (problem.free_T()) sol.problem = problem.with_T(mesh.result.T);
    sol.node_times = mesh.t;
    sol.nodes = mesh.result.nodes;
    sol.z0 = sol.nodes[0];
    final_stats = certify(sol, options, stop);
  }
  if (!sol.converged() && !stop.stopped()) explain_failure(sol);
  // No trajectory of this problem to show: the numbers say so rather than look perfect. A
  // rejected extremal stays for its caller to examine; results drop it (make_result).
  if (!sol.converged() && sol.status != Status::NotAMinimum) sol.discard_answer();
  sol.stats = flows.residual.stats() + flows.sensitivity.stats() + final_stats;
  sol.solve_time_s = std::chrono::duration<double>(Clock::now() - start).count();
  return sol;
}

}  // namespace ballbeam
