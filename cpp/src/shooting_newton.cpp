#include "shooting_newton.hpp"

#include <algorithm>
#include <cstdio>
#include <optional>
#include <utility>

#include "ballbeam/error.hpp"

namespace ballbeam::shooting {
namespace {

/// A Newton iteration whose damping stays below kStallDamping for kStallIterations
/// consecutive steps has stalled.
constexpr double kStallDamping = 0.02;
constexpr int kStallIterations = 5;
/// Smallest damping factor tried before the Newton method gives up.
constexpr double kMinDamping = 1e-8;
/// Step budget of the Newton iterations' integrations per segment: kStepBudgetFactor times
/// what the initial guess needed, at least kMinStepBudget (the guess's own pass may take
/// kFirstPassSteps). The guess is integrated at the solve's tolerance and trials at most at it
/// (kInexactFactor), so a trial that needs several times the guess's steps is spinning up,
/// not merely more accurate.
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
/// Inexact residuals: a trial's residual pass is integrated at kInexactFactor times the
/// simplified correction it is expected to give (scaled, as the corrections), at most
/// kLooseResidualTol and at least the solve's integration tolerance, which the last
/// iterations reach by themselves; convergence is declared only on a trial integrated within
/// kConvergedTolFactor times that tolerance. Far from the solution RKF78 then takes about 4
/// times fewer steps: 17 % fewer instructions on the paper's case, 10 % on `long_horizon`
/// (docs/design-shooting.md, item 10).
constexpr double kInexactFactor = 1e-6;
constexpr double kLooseResidualTol = 1e-7;
constexpr double kConvergedTolFactor = 10.0;

/**
 * Damped Newton method on one mesh with the natural monotonicity test (Deuflhard, "Newton
 * Methods for Nonlinear Problems", 2004, Sec. 3.3: the error-oriented global Newton method
 * NLEQ-ERR).
 *
 * Residual passes run on the RKF78 flow, the guess's at the solve's integration tolerance and
 * each trial's at a tolerance set by the correction it is expected to give (kInexactFactor);
 * they cost tens of microseconds. CVODES's sensitivity passes cost about fifty times as much, so
 * they are taken rarely and at the looser `jacobian_tol` (an error of relative size e in the
 * Jacobian only slows the contraction by about e): between them each block G_k is corrected by the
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
      if (it == 1) first_norm_dx_ = norm_dx_;
      if (settings_.max_correction_growth > 0.0 &&
          norm_dx_ > settings_.max_correction_growth * first_norm_dx_) {
        return fail(Status::LineSearchFailure,
                    "the Newton corrections grew " + format_number(norm_dx_ / first_norm_dx_) +
                        "-fold in " + std::to_string(it) + " iterations");
      }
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
    double tol = 0.0;  ///< integration tolerance of its residual pass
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
    set_residual_tol(base_tol_);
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
      if (lu_.factorize(sys_, G_, guess, current_.ends)) {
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
    if (!lu_.factorize(sys_, G_, z, prop.ends)) {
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
      const double expected = std::max(theta_, 1.0 - lambda_) * norm_dx_;
      trial.tol =
          std::clamp(kInexactFactor * expected, base_tol_, std::max(base_tol_, kLooseResidualTol));
      set_residual_tol(trial.tol);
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
  /// estimate), asked to be a tenth of tol, or norm_bar itself below tol. The estimate needs
  /// a fresh Jacobian: a secant update is exact only along its last step, so what remains is
  /// about |J^-1 (J - J')| norm_bar (a warm start at x0 = (3.6, 0, 0.16, 0) stopped on it 3.4e-10
  /// from the solution at tol 1e-10, its secant Jacobian 10 % off). The defects must agree with
  /// the correction's size too: a secant-updated Jacobian could otherwise make a correction
  /// look smaller than the error it leaves.
  bool converged(const Trial& trial) const {
    const double tol = settings_.tol;
    const double theta = trial.norm_bar / norm_dx_;
    const bool small_correction =
        trial.norm_bar <= tol ||
        (fresh_ && theta <= 0.5 && theta / (1.0 - theta) * trial.norm_bar <= 0.1 * tol);
    return lambda_ == 1.0 && small_correction && trial.tol <= kConvergedTolFactor * base_tol_ &&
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
    if (!lu_.factorize(sys_, G_, trial.nodes, current_.ends)) {
      if (!refresh_jacobian(trial.S, trial.nodes, it)) return failure_;
    } else {
      fresh_ = false;
    }
    prev_norm_ = norm_dx_;
    prev_bar_ = trial.dx_bar;
    prev_bar_norm_ = trial.norm_bar;
    theta_ = trial.norm_bar / norm_dx_;
    return std::nullopt;
  }

  void set_residual_tol(double tol) {
    if (tol != residual_tol_) flows_.residual.set_tolerances(tol, tol);
    residual_tol_ = tol;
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
  double first_norm_dx_ = 0.0;
  double lambda_ = 1.0;
  /// The solve's integration tolerance, the residual flow's current one, and the contraction
  /// of the last accepted step (which predicts the next simplified correction).
  const double base_tol_ = integration_tol_for(settings_.tol);
  double residual_tol_ = 0.0;
  double theta_ = 1.0;
  bool fresh_ = true;
  int small_steps_ = 0;
  double prev_norm_ = 0.0, prev_bar_norm_ = 0.0;
  Vec prev_bar_;
};

}  // namespace

NewtonOutcome newton(const ShootingSystem& sys, Flows& flows, const Vec4& x0,
                     const std::vector<Vec8>& guess, const NewtonSettings& settings,
                     StopCondition& stop, const std::vector<Mat8>& approximate_G) {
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

}  // namespace ballbeam::shooting
