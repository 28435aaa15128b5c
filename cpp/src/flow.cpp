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

SegmentResult Flow::integrate(const SegmentRequest& req) {
  if (req.sensitivities) throw Error("Flow: sensitivities are CVODES's (Integrator)");
  if (!(req.t1 >= req.t0)) throw Error("Flow: t1 must not precede t0");
  return req.cost ? run<9>(req) : run<8>(req);
}

template <int N>
SegmentResult Flow::run(const SegmentRequest& req) {
  using State = std::array<double, N>;
  SegmentResult res;
  res.t_reached = req.t0;
  ++stats_.integrations;
  if (stop_ != nullptr && stop_->stopped()) {
    res.stopped = true;
    res.message = stop_->describe();
    return res;
  }
  auto rhs = [this](const State& y, State& dy, double /*t*/) {
    ++rhs_calls_;
    const Eigen::Map<const Vec8> z(y.data());
    Eigen::Map<Vec8>(dy.data()) = hamiltonian_rhs(problem_, z);
    if constexpr (N == 9) dy[8] = running_cost(problem_, z);
  };
  // odeint copies the stepper into its controller, std::array work space and all, before the
  // work space is first written; GCC takes the copy for a use of uninitialised values.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
  auto stepper = odeint::make_controlled(settings_.atol, settings_.rtol,
                                         odeint::runge_kutta_fehlberg78<State>());
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
  State x{}, trial{};
  Eigen::Map<Vec8>(x.data()) = req.z0;
  const auto z_of = [](const State& y) { return Eigen::Map<const Vec8>(y.data()); };
  const unsigned calls_before = rhs_calls_;
  res.outputs.reserve(static_cast<std::size_t>(std::max(0, req.n_output)));

  double t = req.t0;
  double dt = last_step_ > 0.0 ? last_step_ : 1e-2;
  long accepted = 0, attempts = 0;
  int k = 0;
  std::string failure;
  auto finish_counts = [&]() {
    stats_.steps += accepted;
    stats_.rhs_evals += static_cast<long>(rhs_calls_ - calls_before);
    stats_.error_test_fails += attempts - accepted;
    res.steps = accepted;
    res.t_reached = t;
  };
  while (true) {
    // The next time to land on exactly: an output time inside the span, or t1.
    const bool output = k < req.n_output;
    const double target = output ? std::clamp(req.output_times[k], req.t0, req.t1) : req.t1;
    if (target - t <= kSmallestRelativeStep * std::max(1.0, std::abs(target))) {
      t = std::max(t, target);
      if (!output) break;
      res.outputs.push_back(z_of(x));
      ++k;
      continue;
    }
    if (accepted >= max_steps_) {
      failure = "too many steps (" + std::to_string(max_steps_) + ")";
      break;
    }
    if (stop_ != nullptr && attempts % kStepsPerPoll == 0 && stop_->poll()) {
      res.stopped = true;
      finish_counts();
      res.message = stop_->describe();
      return res;
    }
    const double natural = dt;
    const bool clipped = t + dt >= target;
    double step = clipped ? target - t : dt;
    const double t_before = t;
    ++attempts;
    if (stepper.try_step(rhs, x, t, trial, step) == odeint::fail) {
      dt = step;
    } else if (!z_of(trial).allFinite()) {
      // A step into overflow: odeint's error estimate is NaN and passes its test. Reject it.
      t = t_before;
      dt = 0.5 * (clipped ? target - t : natural);
    } else {
      ++accepted;
      x = trial;
      if (clipped) t = target;
      dt = clipped ? std::max(step, natural) : step;
      if (z_of(x).cwiseAbs().maxCoeff() > settings_.blowup) {
        failure = "the trajectory diverged (|z| > " + std::to_string(settings_.blowup) + ")";
        break;
      }
      last_step_ = dt;
    }
    if (dt < kSmallestRelativeStep * std::max(1.0, std::abs(t))) {
      failure = "the step size underflowed at t = " + std::to_string(t);
      break;
    }
  }
  finish_counts();
  if (!failure.empty()) {
    res.message = "RKF78 " + failure + " on " + span_text(req.t0, req.t1);
    return res;
  }
  res.z1 = z_of(x);
  for (; k < req.n_output; ++k) res.outputs.push_back(res.z1);
  if constexpr (N == 9) res.cost = x[8];
  res.ok = true;
  return res;
}

}  // namespace ballbeam
