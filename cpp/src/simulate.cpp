#include "ballbeam/simulate.hpp"

#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <exception>
#include <memory>
#include <string>
#include <utility>

#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "cvodes.hpp"

namespace ballbeam {
namespace {

using namespace ballbeam::sundials;  // Cvodes, check, flag_name, guarded, view

constexpr int kNx = 4;

/// State shared with the C callbacks of one simulation.
struct Callback {
  const Problem* problem = nullptr;
  const Controller* controller = nullptr;
  std::optional<double> umax;
  double bound = 1e3;
  std::exception_ptr error;
  /// Set when the controller returned a non-finite value: the time of that evaluation.
  std::optional<double> nonfinite_at;
  /// The last control computed by the RHS, reused by the quadrature at the same (t, x).
  double last_t = std::numeric_limits<double>::quiet_NaN();
  Vec4 last_x = Vec4::Constant(std::numeric_limits<double>::quiet_NaN());
  double last_u = 0.0;

  /// The saturated control, or nullopt (with nonfinite_at set) when the law gives NaN/inf.
  std::optional<double> control(double t, const Vec4& x) {
    const double raw = (*controller)(t, x);
    if (!std::isfinite(raw)) {
      if (!nonfinite_at) nonfinite_at = t;
      return std::nullopt;
    }
    return umax ? std::clamp(raw, -*umax, *umax) : raw;
  }
};

// The callbacks below never let an exception escape into C: guarded() stores it and returns
// -1 (unrecoverable), and simulate() rethrows it once CVODES has returned. This matters because
// controllers are user code (later Python callables) that may raise.

int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* user_data) {
  auto* cb = static_cast<Callback*>(user_data);
  return guarded(cb->error, [&] {
    const Vec4 x = view<kNx>(y);
    if (!x.allFinite()) return 1;  // recoverable: CVODES retries with a smaller step
    const std::optional<double> u = cb->control(t, x);
    if (!u) return -1;
    cb->last_t = t;
    cb->last_x = x;
    cb->last_u = *u;
    view_mut<kNx>(ydot) = dynamics(*cb->problem, x, *u);
    return 0;
  });
}

/// Closed-loop Jacobian A(x) + e4 grad_x sat(k(t, x)): A analytic, the controller's gradient
/// by forward differences (the controller is a black box). An approximate Jacobian only slows
/// the Newton corrector; it does not affect the accuracy of the solution.
int jac(sunrealtype t, N_Vector y, N_Vector /*fy*/, SUNMatrix J, void* user_data, N_Vector /*tmp1*/,
        N_Vector /*tmp2*/, N_Vector /*tmp3*/) {
  auto* cb = static_cast<Callback*>(user_data);
  return guarded(cb->error, [&] {
    const Vec4 x = view<kNx>(y);
    Mat4 A = dynamics_jacobian(*cb->problem, x);
    const std::optional<double> u0 = cb->control(t, x);
    if (!u0) return -1;
    for (int j = 0; j < kNx; ++j) {
      // sqrt(machine epsilon) relative step: the usual balance of truncation and round-off.
      const double h = 1.4901161193847656e-8 * std::max(1.0, std::abs(x[j]));
      Vec4 xh = x;
      xh[j] += h;
      const std::optional<double> uh = cb->control(t, xh);
      if (!uh) return -1;
      A(3, j) = (*uh - *u0) / h;
    }
    // SUNDIALS dense matrices are column-major, as Eigen's default.
    Eigen::Map<Mat4>(SUNDenseMatrix_Data(J)) = A;
    return 0;
  });
}

int cost_rhs(sunrealtype t, N_Vector y, N_Vector qdot, void* user_data) {
  auto* cb = static_cast<Callback*>(user_data);
  return guarded(cb->error, [&] {
    const Vec4 x = view<kNx>(y);
    if (!x.allFinite()) return 1;
    double u = cb->last_u;
    if (!(t == cb->last_t && x == cb->last_x)) {
      const std::optional<double> uc = cb->control(t, x);
      if (!uc) return -1;
      u = *uc;
    }
    N_VGetArrayPointer(qdot)[0] = running_cost(*cb->problem, x, u);
    return 0;
  });
}

/// Root functions g_i = bound - |x_i - xf_i|: a sign change is the state leaving the box.
int box(sunrealtype /*t*/, N_Vector y, sunrealtype* g, void* user_data) {
  auto* cb = static_cast<Callback*>(user_data);
  const auto x = view<kNx>(y);
  for (int i = 0; i < kNx; ++i) g[i] = cb->bound - std::abs(x[i] - cb->problem->xf()[i]);
  return 0;
}

void check_table(const std::vector<double>& t, std::size_t n_values, const char* values) {
  if (t.size() < 2) {
    throw InvalidArgument("t must have at least 2 entries, got " + std::to_string(t.size()));
  }
  if (n_values != t.size()) {
    throw InvalidArgument(std::string(values) + " must have as many entries as t (" +
                          std::to_string(t.size()) + "), got " + std::to_string(n_values));
  }
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) throw InvalidArgument("t must be finite");
    if (i > 0 && !(t[i] > t[i - 1])) {
      throw InvalidArgument("t must be strictly increasing (entry " + std::to_string(i) + ")");
    }
  }
}

/// max |u| over the finite controls, max |x3| and max |x1| over the recorded trajectory.
void record_peaks(SimulationResult& res) {
  res.peak_u = res.peak_theta = res.peak_r = 0.0;
  for (double u : res.u) {
    if (std::isfinite(u)) res.peak_u = std::max(res.peak_u, std::abs(u));
  }
  for (const Vec4& x : res.x) {
    res.peak_theta = std::max(res.peak_theta, std::abs(x[2]));
    res.peak_r = std::max(res.peak_r, std::abs(x[0]));
  }
}

/// Append `from` to `to`, without its first `skip` entries (fewer if it is shorter).
template <typename T>
void append(std::vector<T>& to, const std::vector<T>& from, std::size_t skip) {
  to.insert(to.end(), from.begin() + static_cast<std::ptrdiff_t>(std::min(skip, from.size())),
            from.end());
}

/// One run of simulate(): the state of its callbacks, the result it fills, and its stages.
class Simulation {
 public:
  Simulation(const Problem& problem, const Controller& controller, const SimulationOptions& options)
      : problem_(problem), controller_(controller), options_(options) {
    cb_.problem = &problem;
    cb_.controller = &controller;
    cb_.umax = options.umax;
    cb_.bound = options.divergence_bound;
  }

  SimulationResult run();

 private:
  /// CVode's last flag and the time it returned.
  struct End {
    int flag = CV_SUCCESS;
    sunrealtype t = 0.0;
  };

  std::vector<double> output_grid() const;
  End integrate(const Cvodes& cv);
  void end_early(const Cvodes& cv, int flag);
  void finish(double t_end, const Vec4& x_end, double cost);

  const Problem& problem_;
  const Controller& controller_;
  const SimulationOptions& options_;
  Callback cb_;
  SimulationResult res_;
};

SimulationResult Simulation::run() {
  const Vec4 x0 = problem_.x0();
  if ((x0 - problem_.xf()).cwiseAbs().maxCoeff() > options_.divergence_bound) {
    res_.status = SimulationStatus::Diverged;
    res_.message = "x0 is already beyond divergence_bound from xf";
    finish(0.0, x0, 0.0);
    return res_;
  }
  // Adams with a Newton corrector: the closed loop is not stiff for reasonable gains, and the
  // Newton iteration keeps high-gain or saturated controllers from stalling the corrector.
  CvodesSetup setup;
  setup.n = kNx;
  setup.lmm = CV_ADAMS;
  setup.rhs = rhs;
  setup.user_data = &cb_;
  setup.y0 = x0.data();
  setup.rtol = options_.rtol;
  setup.atol = options_.atol;
  setup.max_steps = options_.max_steps;
  setup.jac = jac;
  setup.quadrature = cost_rhs;
  setup.roots = box;
  setup.n_roots = kNx;
  const Cvodes cv(setup);
  check(CVodeSetQuadErrCon(cv.mem(), SUNTRUE), "CVodeSetQuadErrCon");
  // The controller's tables end at T: never step past it.
  check(CVodeSetStopTime(cv.mem(), problem_.T()), "CVodeSetStopTime");

  End end = integrate(cv);
  // Only now, with CVODES returned, may the controller's exception continue.
  rethrow_stored(cb_.error);

  if (end.flag < 0) {
    end_early(cv, end.flag);
    return res_;
  }
  sunrealtype tq = end.t;
  check(CVodeGetQuad(cv.mem(), &tq, cv.q()), "CVodeGetQuad");
  const double cost = NV_Ith_S(cv.q(), 0);
  if (end.flag == CV_ROOT_RETURN) {
    res_.status = SimulationStatus::Diverged;
    res_.message = "the state left |x - xf| <= " + std::to_string(options_.divergence_bound) +
                   " at t = " + std::to_string(end.t);
    finish(end.t, view<kNx>(cv.y()), cost);
  } else {
    res_.status = SimulationStatus::Completed;
    res_.message = "reached T";
    // The problem's terminal cost phi (zero when every end is fixed) completes J_c.
    const Vec4 x_end = view<kNx>(cv.y());
    finish(problem_.T(), x_end, cost + terminal_cost(problem_, x_end, problem_.T()));
  }
  return res_;
}

std::vector<double> Simulation::output_grid() const {
  const double T = problem_.T();
  return uniform_grid(
      T, options_.output_points > 0 ? options_.output_points : automatic_output_points(T));
}

/// Integrate over the output grid, recording the state at its points, until T, a root (the
/// state left the box) or a failure.
Simulation::End Simulation::integrate(const Cvodes& cv) {
  const std::vector<double> grid = output_grid();
  res_.t.reserve(grid.size());
  res_.x.reserve(grid.size());
  res_.t.push_back(0.0);
  res_.x.push_back(problem_.x0());
  End end;
  long steps = 0;
  for (std::size_t k = 1; k < grid.size(); ++k) {
    // CVODES's step limit is per call; give each call what is left of the run's budget.
    check(CVodeSetMaxNumSteps(cv.mem(), std::max(1L, options_.max_steps - steps)),
          "CVodeSetMaxNumSteps");
    end.flag = CVode(cv.mem(), grid[k], cv.y(), &end.t, CV_NORMAL);
    steps = cv.counter(CVodeGetNumSteps, "CVodeGetNumSteps");
    if (end.flag < 0 || end.flag == CV_ROOT_RETURN) break;
    res_.t.push_back(grid[k]);
    res_.x.push_back(view<kNx>(cv.y()));
  }
  res_.steps = steps;
  return end;
}

/// A run that CVODES stopped (flag < 0): the controller's non-finite value or the failure.
void Simulation::end_early(const Cvodes& cv, int flag) {
  // The last accepted state and the cost up to it, for the record; nothing was accepted
  // when CVODES failed on its first step.
  const double t_last = cv.current_time();
  double cost = std::numeric_limits<double>::quiet_NaN();
  Vec4 x_last = res_.x.back();
  if (t_last > 0.0) {
    check(CVodeGetQuadDky(cv.mem(), t_last, 0, cv.q()), "CVodeGetQuadDky");
    cost = NV_Ith_S(cv.q(), 0);
    check(CVodeGetDky(cv.mem(), t_last, 0, cv.y()), "CVodeGetDky");
    x_last = view<kNx>(cv.y());
  }
  if (cb_.nonfinite_at) {
    res_.status = SimulationStatus::NonFiniteControl;
    res_.message =
        "the controller returned a non-finite value at t = " + std::to_string(*cb_.nonfinite_at);
  } else {
    res_.status = SimulationStatus::IntegrationFailure;
    res_.message = std::string("CVODES ") + flag_name(flag) + " at t = " + std::to_string(t_last) +
                   ": the closed loop diverged or is too stiff";
    if (!cv.last_error().empty()) res_.message += " (" + cv.last_error() + ")";
  }
  finish(std::max(t_last, res_.t.back()), x_last, cost);
  if (cb_.nonfinite_at) res_.diverged_at = *cb_.nonfinite_at;
}

/// Append the end point, and fill in the cost, the terminal error, the controls and the peaks.
void Simulation::finish(double t_end, const Vec4& x_end, double cost) {
  if (res_.t.empty() || res_.t.back() < t_end) {
    res_.t.push_back(t_end);
    res_.x.push_back(x_end);
  }
  res_.cost = cost;
  res_.terminal_error = (x_end - problem_.xf()).cwiseAbs().maxCoeff();
  // The control on the recorded points, from the controller itself (outside CVODES, so an
  // exception here propagates directly).
  res_.u.reserve(res_.t.size());
  for (std::size_t i = 0; i < res_.t.size(); ++i) {
    double u = controller_(res_.t[i], res_.x[i]);
    if (std::isfinite(u) && options_.umax) u = std::clamp(u, -*options_.umax, *options_.umax);
    res_.u.push_back(u);
  }
  record_peaks(res_);
  if (!res_.completed()) res_.diverged_at = t_end;
}

}  // namespace

void SimulationOptions::validate() const {
  if (!(rtol > 0.0 && rtol < 1.0)) {
    throw InvalidArgument("rtol must be in (0, 1), got " + std::to_string(rtol));
  }
  if (!(atol > 0.0 && std::isfinite(atol))) {
    throw InvalidArgument("atol must be positive and finite, got " + std::to_string(atol));
  }
  if (output_points != 0 && output_points < 2) {
    throw InvalidArgument("output_points must be 0 (automatic) or >= 2, got " +
                          std::to_string(output_points));
  }
  if (max_steps < 1) {
    throw InvalidArgument("max_steps must be >= 1, got " + std::to_string(max_steps));
  }
  if (!(divergence_bound > 0.0 && std::isfinite(divergence_bound))) {
    throw InvalidArgument("divergence_bound must be positive and finite, got " +
                          std::to_string(divergence_bound));
  }
  if (umax && !(*umax > 0.0 && std::isfinite(*umax))) {
    throw InvalidArgument("umax must be positive and finite, got " + std::to_string(*umax));
  }
}

SimulationResult simulate(const Problem& problem, const Controller& controller,
                          const SimulationOptions& options) {
  options.validate();
  if (!controller) throw InvalidArgument("controller must not be empty");
  return Simulation(problem, controller, options).run();
}

SimulationResult join_simulations(const std::vector<SimulationResult>& parts,
                                  const std::vector<double>& starts) {
  if (parts.empty()) throw InvalidArgument("parts must not be empty");
  if (starts.size() != parts.size()) {
    throw InvalidArgument("starts must have as many entries as parts (" +
                          std::to_string(parts.size()) + "), got " + std::to_string(starts.size()));
  }
  SimulationResult joined;
  joined.cost = 0.0;
  for (std::size_t k = 0; k < parts.size(); ++k) {
    const SimulationResult& part = parts[k];
    // Each later part starts from the point at which the one before ended.
    const std::size_t skip = k == 0 ? 0 : 1;
    for (std::size_t i = std::min(skip, part.t.size()); i < part.t.size(); ++i) {
      joined.t.push_back(starts[k] + part.t[i]);
    }
    append(joined.x, part.x, skip);
    append(joined.u, part.u, skip);
    joined.cost += part.cost;
    joined.steps += part.steps;
  }
  const SimulationResult& last = parts.back();
  joined.status = last.status;
  joined.message = last.message;
  joined.diverged_at = starts.back() + last.diverged_at;
  joined.terminal_error = last.terminal_error;
  record_peaks(joined);
  return joined;
}

Controller linear_feedback(const Vec4& K, const Vec4& xf) {
  if (!K.allFinite()) throw InvalidArgument("K must have 4 finite entries");
  if (!xf.allFinite()) throw InvalidArgument("xf must have 4 finite entries");
  return [K, xf](double /*t*/, const Vec4& x) { return -K.dot(x - xf); };
}

Controller time_varying_feedback(std::vector<double> t, std::vector<Vec4> K, const Vec4& xf) {
  check_table(t, K.size(), "K");
  for (const Vec4& k : K) {
    if (!k.allFinite()) throw InvalidArgument("K must have finite entries");
  }
  if (!xf.allFinite()) throw InvalidArgument("xf must have 4 finite entries");
  struct Table {
    std::vector<double> t;
    std::vector<Vec4> K;
  };
  // Shared, immutable: copies of the std::function do not copy the table.
  auto table = std::make_shared<const Table>(Table{std::move(t), std::move(K)});
  return [table, xf](double s, const Vec4& x) {
    const GridPosition at = locate(table->t, s);
    const Vec4 gain = (1.0 - at.s) * table->K[at.k] + at.s * table->K[at.k + 1];
    return -gain.dot(x - xf);
  };
}

Controller open_loop(std::vector<double> t, std::vector<double> u) {
  check_table(t, u.size(), "u");
  for (double v : u) {
    if (!std::isfinite(v)) throw InvalidArgument("u must be finite");
  }
  struct Table {
    std::vector<double> t, u;
  };
  auto table = std::make_shared<const Table>(Table{std::move(t), std::move(u)});
  return [table](double s, const Vec4& /*x*/) {
    const GridPosition at = locate(table->t, s);
    return (1.0 - at.s) * table->u[at.k] + at.s * table->u[at.k + 1];
  };
}

Controller open_loop_cubic(std::vector<double> t, std::vector<double> u, std::vector<double> dudt) {
  check_table(t, u.size(), "u");
  check_table(t, dudt.size(), "dudt");
  for (std::size_t i = 0; i < u.size(); ++i) {
    if (!std::isfinite(u[i]) || !std::isfinite(dudt[i])) {
      throw InvalidArgument("u and dudt must be finite");
    }
  }
  struct Table {
    std::vector<double> t, u, dudt;
  };
  auto table = std::make_shared<const Table>(Table{std::move(t), std::move(u), std::move(dudt)});
  return [table](double s, const Vec4& /*x*/) {
    const GridPosition at = locate(table->t, s);
    return hermite_cubic(at.s, at.h, table->u[at.k], table->dudt[at.k], table->u[at.k + 1],
                         table->dudt[at.k + 1]);
  };
}

}  // namespace ballbeam
