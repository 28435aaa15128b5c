#include "ballbeam/flow.hpp"

#include <algorithm>
#include <array>
#include <boost/numeric/odeint/stepper/controlled_runge_kutta.hpp>
#include <boost/numeric/odeint/stepper/generation.hpp>
#include <boost/numeric/odeint/stepper/runge_kutta_fehlberg78.hpp>
#include <cmath>
#include <string>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/stop.hpp"

namespace ballbeam {
namespace {

namespace odeint = boost::numeric::odeint;

/// Accepted steps between two polls of the stop condition: 13 evaluations of F a step, so at
/// most kRhsCallsPerPoll evaluations between polls, as inside CVODES.
constexpr long kStepsPerPoll = kRhsCallsPerPoll / 13;
static_assert(kStepsPerPoll >= 1);
/// A step below this fraction of max(1, |t|) cannot advance t in double precision.
constexpr double kSmallestRelativeStep = 1e-14;

std::string span_text(double t0, double t1) {
  return "[" + std::to_string(t0) + ", " + std::to_string(t1) + "]";
}

}  // namespace

Flow::Flow(const Problem& problem, const FlowSettings& settings)
    : problem_(problem), settings_(settings), max_steps_(settings.max_steps) {}

void Flow::set_tolerances(double rtol, double atol) {
  settings_.rtol = rtol;
  settings_.atol = atol;
}

void Flow::set_max_steps(long max_steps) {
  max_steps_ = std::min(max_steps, settings_.max_steps);
}

/// One integration of Flow::integrate, on states of N numbers (z, and the cost as a 9th when
/// requested): its stages, and where the integration stands between them.
template <int N>
class Flow::Run {
 public:
  Run(Flow& flow, const SegmentRequest& req) : flow_(flow), req_(req) {}

  SegmentResult integrate();

 private:
  using State = std::array<double, N>;

  /// How march() ended: at t1, with a failure (in failure_), or by the stop condition.
  enum class End { Reached, Failed, Stopped };

  /// F (and the running cost when N == 9) for odeint, counting the evaluations.
  struct Rhs {
    Flow* flow;
    void operator()(const State& y, State& dy, double /*t*/) const {
      ++flow->rhs_calls_;
      const Eigen::Map<const Vec8> z(y.data());
      Eigen::Map<Vec8>(dy.data()) = hamiltonian_rhs(flow->problem_, z);
      if constexpr (N == 9) dy[8] = running_cost(flow->problem_, z);
    }
  };

  static Eigen::Map<const Vec8> z_of(const State& y) { return Eigen::Map<const Vec8>(y.data()); }

  template <class Stepper>
  End march(Stepper& stepper);
  template <class Stepper>
  bool attempt(Stepper& stepper, double target);
  void count();
  SegmentResult finish(End end);

  Flow& flow_;
  const SegmentRequest& req_;
  SegmentResult res_;
  State x_{}, trial_{};
  double t_ = 0.0;
  double dt_ = 0.0;  ///< size of the next step
  long accepted_ = 0, attempts_ = 0;
  int k_ = 0;  ///< index of the next output time
  unsigned calls_before_ = 0;
  std::string failure_;
};

template <int N>
SegmentResult Flow::Run<N>::integrate() {
  res_.t_reached = req_.t0;
  ++flow_.stats_.integrations;
  if (flow_.stop_ != nullptr && flow_.stop_->stopped()) {
    res_.stopped = true;
    res_.message = flow_.stop_->describe();
    return res_;
  }
  // odeint copies the stepper into its controller, std::array work space and all, before the
  // work space is first written; GCC takes the copy for a use of uninitialised values.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
  auto stepper = odeint::make_controlled(flow_.settings_.atol, flow_.settings_.rtol,
                                         odeint::runge_kutta_fehlberg78<State>());
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
  Eigen::Map<Vec8>(x_.data()) = req_.z0;
  calls_before_ = flow_.rhs_calls_;
  res_.outputs.reserve(static_cast<std::size_t>(std::max(0, req_.n_output)));
  t_ = req_.t0;
  dt_ = flow_.last_step_ > 0.0 ? flow_.last_step_ : 1e-2;
  return finish(march(stepper));
}

/// Step from t0 to t1, landing exactly on every output time inside the span on the way and
/// recording z there, until t1, a failure or the stop condition.
template <int N>
template <class Stepper>
typename Flow::Run<N>::End Flow::Run<N>::march(Stepper& stepper) {
  while (true) {
    // The next time to land on exactly: an output time inside the span, or t1.
    const bool output = k_ < req_.n_output;
    const double target = output ? std::clamp(req_.output_times[k_], req_.t0, req_.t1) : req_.t1;
    if (target - t_ <= kSmallestRelativeStep * std::max(1.0, std::abs(target))) {
      t_ = std::max(t_, target);
      if (!output) return End::Reached;
      res_.outputs.push_back(z_of(x_));
      ++k_;
      continue;
    }
    if (accepted_ >= flow_.max_steps_) {
      failure_ = "too many steps (" + std::to_string(flow_.max_steps_) + ")";
      return End::Failed;
    }
    if (flow_.stop_ != nullptr && attempts_ % kStepsPerPoll == 0 && flow_.stop_->poll()) {
      return End::Stopped;
    }
    if (attempt(stepper, target)) {
      if (z_of(x_).cwiseAbs().maxCoeff() > flow_.settings_.blowup) {
        failure_ = "the trajectory diverged (|z| > " + std::to_string(flow_.settings_.blowup) + ")";
        return End::Failed;
      }
      flow_.last_step_ = dt_;
    }
    if (dt_ < kSmallestRelativeStep * std::max(1.0, std::abs(t_))) {
      failure_ = "the step size underflowed at t = " + std::to_string(t_);
      return End::Failed;
    }
  }
}

/// One attempt at a step of dt_, cut short to land on `target` exactly when it would reach
/// it; odeint's error test decides, and a step into overflow is rejected too.
/// @return whether the step was accepted (x_ and t_ have then moved on); dt_ is the next size.
template <int N>
template <class Stepper>
bool Flow::Run<N>::attempt(Stepper& stepper, double target) {
  const double natural = dt_;
  const bool clipped = t_ + dt_ >= target;
  double step = clipped ? target - t_ : dt_;
  const double t_before = t_;
  ++attempts_;
  if (stepper.try_step(Rhs{&flow_}, x_, t_, trial_, step) == odeint::fail) {
    dt_ = step;
    return false;
  }
  if (!z_of(trial_).allFinite()) {
    // A step into overflow: odeint's error estimate is NaN and passes its test. Reject it.
    t_ = t_before;
    dt_ = 0.5 * (clipped ? target - t_ : natural);
    return false;
  }
  ++accepted_;
  x_ = trial_;
  if (clipped) t_ = target;
  dt_ = clipped ? std::max(step, natural) : step;
  return true;
}

/// Add this integration's steps, evaluations and rejected steps to the counters.
template <int N>
void Flow::Run<N>::count() {
  flow_.stats_.steps += accepted_;
  flow_.stats_.rhs_evals += static_cast<long>(flow_.rhs_calls_ - calls_before_);
  flow_.stats_.error_test_fails += attempts_ - accepted_;
  res_.steps = accepted_;
  res_.t_reached = t_;
}

template <int N>
SegmentResult Flow::Run<N>::finish(End end) {
  count();
  if (end == End::Stopped) {
    res_.stopped = true;
    res_.message = flow_.stop_->describe();
    return res_;
  }
  if (end == End::Failed) {
    res_.message = "RKF78 " + failure_ + " on " + span_text(req_.t0, req_.t1);
    return res_;
  }
  res_.z1 = z_of(x_);
  for (; k_ < req_.n_output; ++k_) res_.outputs.push_back(res_.z1);
  if constexpr (N == 9) res_.cost = x_[8];
  res_.ok = true;
  return res_;
}

SegmentResult Flow::integrate(const SegmentRequest& req) {
  if (req.sensitivities) throw Error("Flow: sensitivities are CVODES's (Integrator)");
  if (!(req.t1 >= req.t0)) throw Error("Flow: t1 must not precede t0");
  return req.cost ? Run<9>(*this, req).integrate() : Run<8>(*this, req).integrate();
}

}  // namespace ballbeam
