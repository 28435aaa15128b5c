#include "ballbeam/integrator.hpp"

#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/stop.hpp"
#include "cvodes.hpp"

namespace ballbeam {
namespace {

using namespace ballbeam::sundials;  // Cvodes, check, flag_name, guarded, view

constexpr int kNz = 8;
/// Each restart's first step, as a fraction of the span. CVODES's own estimate (cvHin) costs
/// evaluations of F and of the sensitivities at every segment's restart; after a small first
/// step CVODES grows the next one by up to 10^4 at once. Measured (callgrind): 4-5 % fewer
/// instructions on the paper's case, `large_x0_weights` and `hard`, 10 % on `long_horizon`;
/// 1e-3 to 1e-6 differ by under 1 %.
constexpr double kFirstStepFraction = 1e-4;

// The callbacks below never let an exception escape into C: guarded() stores it and returns
// -1 (unrecoverable), and Integrator::integrate rethrows it once CVODES has returned.

int rhs(sunrealtype /*t*/, N_Vector y, N_Vector ydot, void* user_data) {
  auto* cb = static_cast<Integrator::Callback*>(user_data);
  return guarded(cb->error, [&] {
    // A stop request ends the integration like a diverged trajectory (-1: CVode returns
    // CV_RHSFUNC_FAIL or CV_FIRST_RHSFUNC_ERR at once); integrate() then reports it as a stop.
    if (cb->stop != nullptr && ++cb->rhs_calls % kRhsCallsPerPoll == 0 && cb->stop->poll()) {
      return -1;
    }
    const auto z = view<kNz>(y);
    if (!z.allFinite()) return 1;  // recoverable: CVODES retries with a smaller step
    if (z.cwiseAbs().maxCoeff() > cb->blowup) return -1;
    view_mut<kNz>(ydot) = hamiltonian_rhs(*cb->problem, z);
    return 0;
  });
}

int jac(sunrealtype /*t*/, N_Vector y, N_Vector /*fy*/, SUNMatrix J, void* user_data,
        N_Vector /*tmp1*/, N_Vector /*tmp2*/, N_Vector /*tmp3*/) {
  auto* cb = static_cast<Integrator::Callback*>(user_data);
  return guarded(cb->error, [&] {
    // SUNDIALS dense matrices are column-major, as Eigen's default.
    Eigen::Map<Mat8>(SUNDenseMatrix_Data(J)) = hamiltonian_jacobian(*cb->problem, view<kNz>(y));
    return 0;
  });
}

int sens_rhs(int ns, sunrealtype /*t*/, N_Vector y, N_Vector /*ydot*/, N_Vector* yS,
             N_Vector* ySdot, void* user_data, N_Vector /*tmp1*/, N_Vector /*tmp2*/) {
  auto* cb = static_cast<Integrator::Callback*>(user_data);
  return guarded(cb->error, [&] {
    const Mat8 A = hamiltonian_jacobian(*cb->problem, view<kNz>(y));
    for (int i = 0; i < ns; ++i) view_mut<kNz>(ySdot[i]).noalias() = A * view<kNz>(yS[i]);
    return 0;
  });
}

int cost_rhs(sunrealtype /*t*/, N_Vector y, N_Vector qdot, void* user_data) {
  auto* cb = static_cast<Integrator::Callback*>(user_data);
  return guarded(cb->error, [&] {
    N_VGetArrayPointer(qdot)[0] = running_cost(*cb->problem, view<kNz>(y));
    return 0;
  });
}

/// Restart CVODES at (t0, z0) for one request: sensitivities seeded with G(t0) = I or
/// switched off, the cost quadrature reset and in the error test only when asked for.
void restart(const Cvodes& cv, const SegmentRequest& req) {
  void* mem = cv.mem();
  view_mut<kNz>(cv.y()) = req.z0;
  check(CVodeReInit(mem, req.t0, cv.y()), "CVodeReInit");
  if (req.sensitivities) {
    for (int i = 0; i < kNz; ++i) {
      N_VConst(0.0, cv.yS()[i]);
      NV_Ith_S(cv.yS()[i], i) = 1.0;
    }
    check(CVodeSensReInit(mem, CV_STAGGERED, cv.yS()), "CVodeSensReInit");
  } else if (cv.sensitivities()) {
    check(CVodeSensToggleOff(mem), "CVodeSensToggleOff");
  }
  if (cv.quadrature()) {
    N_VConst(0.0, cv.q());
    check(CVodeQuadReInit(mem, cv.q()), "CVodeQuadReInit");
    check(CVodeSetQuadErrCon(mem, req.cost ? SUNTRUE : SUNFALSE), "CVodeSetQuadErrCon");
  }
  check(CVodeSetStopTime(mem, req.t1), "CVodeSetStopTime");
  check(CVodeSetInitStep(mem, kFirstStepFraction * (req.t1 - req.t0)), "CVodeSetInitStep");
}

/// Add the counters of the last integration to `stats`; returns its steps.
long add_counters(const Cvodes& cv, bool sensitivities, IntegratorStats& stats) {
  const long steps = cv.counter(CVodeGetNumSteps, "CVodeGetNumSteps");
  stats.steps += steps;
  stats.rhs_evals += cv.counter(CVodeGetNumRhsEvals, "CVodeGetNumRhsEvals");
  if (cv.newton()) {
    stats.jac_evals += cv.counter(CVodeGetNumJacEvals, "CVodeGetNumJacEvals");
    stats.linear_setups += cv.counter(CVodeGetNumLinSolvSetups, "CVodeGetNumLinSolvSetups");
  }
  stats.nonlinear_iters += cv.counter(CVodeGetNumNonlinSolvIters, "CVodeGetNumNonlinSolvIters");
  stats.error_test_fails += cv.counter(CVodeGetNumErrTestFails, "CVodeGetNumErrTestFails");
  if (sensitivities) {
    stats.sens_rhs_evals += cv.counter(CVodeGetSensNumRhsEvals, "CVodeGetSensNumRhsEvals");
    stats.sens_nonlinear_iters +=
        cv.counter(CVodeGetSensNumNonlinSolvIters, "CVodeGetSensNumNonlinSolvIters");
    stats.sens_nonlinear_fails +=
        cv.counter(CVodeGetSensNumNonlinSolvConvFails, "CVodeGetSensNumNonlinSolvConvFails");
  }
  stats.integrations += 1;
  return steps;
}

}  // namespace

IntegratorStats IntegratorStats::operator+(const IntegratorStats& o) const {
  IntegratorStats r = *this;
  r.steps += o.steps;
  r.rhs_evals += o.rhs_evals;
  r.sens_rhs_evals += o.sens_rhs_evals;
  r.jac_evals += o.jac_evals;
  r.linear_setups += o.linear_setups;
  r.sens_nonlinear_iters += o.sens_nonlinear_iters;
  r.sens_nonlinear_fails += o.sens_nonlinear_fails;
  r.nonlinear_iters += o.nonlinear_iters;
  r.error_test_fails += o.error_test_fails;
  r.integrations += o.integrations;
  return r;
}

/// All SUNDIALS memory of the integrator: the core's one CVODES wrapper.
struct Integrator::Impl : Cvodes {
  using Cvodes::Cvodes;
};

Integrator::Integrator(const Problem& problem, const IntegratorSettings& settings)
    : problem_(problem), settings_(settings) {
  callback_.problem = &problem_;
  callback_.blowup = settings.blowup;
  CvodesSetup setup;
  setup.n = kNz;
  setup.lmm = settings.lmm == Lmm::Adams ? CV_ADAMS : CV_BDF;
  setup.rhs = rhs;
  setup.user_data = &callback_;
  setup.rtol = settings.rtol;
  setup.atol = settings.atol;
  setup.max_steps = settings.max_steps;
  setup.jac = settings.corrector == Corrector::Newton ? jac : nullptr;
  setup.quadrature = settings.quadrature ? cost_rhs : nullptr;
  setup.sensitivities = settings.sensitivities ? sens_rhs : nullptr;
  setup.fused_ops = true;  // 8 sensitivity vectors of length 8
  impl_ = std::make_unique<Impl>(setup);
}

Integrator::~Integrator() = default;

void Integrator::set_tolerances(double rtol, double atol) {
  settings_.rtol = rtol;
  settings_.atol = atol;
  impl_->set_tolerances(rtol, atol);
}

void Integrator::set_max_steps(long max_steps) {
  check(CVodeSetMaxNumSteps(impl_->mem(), std::min(max_steps, settings_.max_steps)),
        "CVodeSetMaxNumSteps");
}

SegmentResult Integrator::integrate(const SegmentRequest& req) {
  const Cvodes& cv = *impl_;
  SegmentResult res;
  callback_.error = nullptr;
  impl_->clear_error();

  if ((req.sensitivities && !settings_.sensitivities) || (req.cost && !settings_.quadrature)) {
    throw Error("Integrator: request asks for sensitivities or cost that were not set up");
  }
  if (callback_.stop != nullptr && callback_.stop->stopped()) {
    res.stopped = true;
    res.t_reached = req.t0;
    res.message = callback_.stop->describe();
    return res;
  }
  if (std::abs(req.t1 - req.t0) <= 1e-14 * std::max(1.0, std::abs(req.t1))) {
    // Nothing to integrate: the flow is the identity. CVODES rejects tout == t0, and a span
    // within rounding of t0 (found by the fuzz tests: dense output at t = 2.2e-311) makes it
    // fail with "tstop is behind current t"; output times that close to t0 are already taken
    // as t0 below.
    res.z1 = req.z0;
    res.t_reached = req.t1;
    res.outputs.assign(static_cast<std::size_t>(std::max(0, req.n_output)), req.z0);
    res.ok = true;
    return res;
  }
  restart(cv, req);

  void* mem = cv.mem();
  const double span = req.t1 - req.t0;
  const double eps = 1e-14 * std::max(1.0, std::abs(req.t1));
  res.outputs.reserve(static_cast<std::size_t>(std::max(0, req.n_output)));
  int flag = CV_SUCCESS;
  sunrealtype t = req.t0;
  int k = 0;
  // Output times at the segment's start are the initial value itself.
  for (; k < req.n_output && req.output_times[k] <= req.t0 + eps; ++k)
    res.outputs.push_back(req.z0);
  for (; k < req.n_output && req.output_times[k] < req.t1 - eps && flag >= 0; ++k) {
    flag = CVode(mem, req.output_times[k], cv.y(), &t, CV_NORMAL);
    if (flag >= 0) res.outputs.push_back(view<kNz>(cv.y()));
  }
  if (flag >= 0 && span > 0.0) flag = CVode(mem, req.t1, cv.y(), &t, CV_NORMAL);
  res.steps = add_counters(cv, req.sensitivities, stats_);

  rethrow_stored(callback_.error);
  res.t_reached = t;
  if (flag < 0 && callback_.stop != nullptr && callback_.stop->stopped()) {
    res.stopped = true;
    res.message = callback_.stop->describe();
    return res;
  }
  if (flag < 0) {
    res.message = std::string("CVODES ") + flag_name(flag) + " on [" + std::to_string(req.t0) +
                  ", " + std::to_string(req.t1) + "]";
    if (flag == CV_RHSFUNC_FAIL) res.message += ": the trajectory diverged";
    if (!cv.last_error().empty()) res.message += " (" + cv.last_error() + ")";
    return res;
  }
  res.z1 = view<kNz>(cv.y());
  for (; k < req.n_output; ++k) res.outputs.push_back(res.z1);
  if (req.sensitivities) {
    check(CVodeGetSens(mem, &t, cv.yS()), "CVodeGetSens");
    for (int i = 0; i < kNz; ++i) res.G.col(i) = view<kNz>(cv.yS()[i]);
  }
  if (req.cost) {
    check(CVodeGetQuad(mem, &t, cv.q()), "CVodeGetQuad");
    res.cost = NV_Ith_S(cv.q(), 0);
  }
  res.ok = true;
  return res;
}

}  // namespace ballbeam
