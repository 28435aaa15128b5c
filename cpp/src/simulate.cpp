#include "ballbeam/simulate.hpp"

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <memory>
#include <string>
#include <utility>

#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "sundials_support.hpp"

namespace ballbeam {
namespace {

using namespace ballbeam::sundials;  // check, check_ptr, flag_name, capture_error, deleters

constexpr int kNx = 4;

Eigen::Map<const Vec4> view(N_Vector v) {
  return Eigen::Map<const Vec4>(N_VGetArrayPointer(v));
}
Eigen::Map<Vec4> view_mut(N_Vector v) {
  return Eigen::Map<Vec4>(N_VGetArrayPointer(v));
}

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

// The callbacks below never let an exception escape into C: they store it and return -1
// (unrecoverable), and simulate() rethrows it once CVODES has returned. This matters because
// controllers are user code (later Python callables) that may raise.

int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* user_data) {
  auto* cb = static_cast<Callback*>(user_data);
  try {
    const Vec4 x = view(y);
    if (!x.allFinite()) return 1;  // recoverable: CVODES retries with a smaller step
    const std::optional<double> u = cb->control(t, x);
    if (!u) return -1;
    cb->last_t = t;
    cb->last_x = x;
    cb->last_u = *u;
    view_mut(ydot) = dynamics(*cb->problem, x, *u);
    return 0;
  } catch (...) {
    cb->error = std::current_exception();
    return -1;
  }
}

/// Closed-loop Jacobian A(x) + e4 grad_x sat(k(t, x)): A analytic, the controller's gradient
/// by forward differences (the controller is a black box). An approximate Jacobian only slows
/// the Newton corrector; it does not affect the accuracy of the solution.
int jac(sunrealtype t, N_Vector y, N_Vector /*fy*/, SUNMatrix J, void* user_data, N_Vector /*tmp1*/,
        N_Vector /*tmp2*/, N_Vector /*tmp3*/) {
  auto* cb = static_cast<Callback*>(user_data);
  try {
    const Vec4 x = view(y);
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
  } catch (...) {
    cb->error = std::current_exception();
    return -1;
  }
}

int cost_rhs(sunrealtype t, N_Vector y, N_Vector qdot, void* user_data) {
  auto* cb = static_cast<Callback*>(user_data);
  try {
    const Vec4 x = view(y);
    if (!x.allFinite()) return 1;
    double u = cb->last_u;
    if (!(t == cb->last_t && x == cb->last_x)) {
      const std::optional<double> uc = cb->control(t, x);
      if (!uc) return -1;
      u = *uc;
    }
    N_VGetArrayPointer(qdot)[0] = running_cost(*cb->problem, x, u);
    return 0;
  } catch (...) {
    cb->error = std::current_exception();
    return -1;
  }
}

/// Root functions g_i = bound - |x_i - xf_i|: a sign change is the state leaving the box.
int box(sunrealtype /*t*/, N_Vector y, sunrealtype* g, void* user_data) {
  auto* cb = static_cast<Callback*>(user_data);
  const auto x = view(y);
  for (int i = 0; i < kNx; ++i) g[i] = cb->bound - std::abs(x[i] - cb->problem->xf()[i]);
  return 0;
}

/// The SUNDIALS memory of one simulation, released in reverse order of creation.
struct Workspace {
  std::unique_ptr<_SUNContext, ContextDeleter> ctx;
  std::unique_ptr<_generic_N_Vector, VectorDeleter> y;
  std::unique_ptr<_generic_N_Vector, VectorDeleter> q;
  std::unique_ptr<void, CvodeDeleter> mem;
  std::unique_ptr<_generic_SUNMatrix, MatrixDeleter> A;
  std::unique_ptr<_generic_SUNLinearSolver, SolverDeleter> LS;
  std::string last_error;
};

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

const char* simulation_status_name(SimulationStatus status) {
  switch (status) {
    case SimulationStatus::Completed:
      return "completed";
    case SimulationStatus::Diverged:
      return "diverged";
    case SimulationStatus::NonFiniteControl:
      return "non_finite_control";
    case SimulationStatus::IntegrationFailure:
      return "integration_failure";
  }
  return "unknown";
}

SimulationResult simulate(const Problem& problem, const Controller& controller,
                          const SimulationOptions& options) {
  options.validate();
  if (!controller) throw InvalidArgument("controller must not be empty");

  const double T = problem.T();
  const std::vector<double> grid = uniform_grid(
      T, options.output_points > 0 ? options.output_points : automatic_output_points(T));

  Callback cb;
  cb.problem = &problem;
  cb.controller = &controller;
  cb.umax = options.umax;
  cb.bound = options.divergence_bound;

  SimulationResult res;
  const Vec4 x0 = problem.x0();
  const Vec4& xf = problem.xf();
  auto finish = [&](double t_end, const Vec4& x_end, double cost) {
    if (res.t.empty() || res.t.back() < t_end) {
      res.t.push_back(t_end);
      res.x.push_back(x_end);
    }
    res.cost = cost;
    res.terminal_error = (x_end - xf).cwiseAbs().maxCoeff();
    // The control on the recorded points, from the controller itself (outside CVODES, so an
    // exception here propagates directly).
    res.u.reserve(res.t.size());
    for (std::size_t i = 0; i < res.t.size(); ++i) {
      double u = controller(res.t[i], res.x[i]);
      if (std::isfinite(u) && options.umax) u = std::clamp(u, -*options.umax, *options.umax);
      res.u.push_back(u);
      if (std::isfinite(u)) res.peak_u = std::max(res.peak_u, std::abs(u));
      res.peak_theta = std::max(res.peak_theta, std::abs(res.x[i][2]));
      res.peak_r = std::max(res.peak_r, std::abs(res.x[i][0]));
    }
    res.ok = res.status == SimulationStatus::Completed;
    res.diverged = !res.ok;
    if (res.diverged) res.diverged_at = t_end;
  };

  if ((x0 - xf).cwiseAbs().maxCoeff() > options.divergence_bound) {
    res.status = SimulationStatus::Diverged;
    res.message = "x0 is already beyond divergence_bound from xf";
    finish(0.0, x0, 0.0);
    return res;
  }

  Workspace w;
  SUNContext ctx = nullptr;
  check(SUNContext_Create(nullptr, &ctx), "SUNContext_Create");
  w.ctx.reset(ctx);
  w.y.reset(check_ptr(N_VNew_Serial(kNx, ctx), "N_VNew_Serial"));
  w.q.reset(check_ptr(N_VNew_Serial(1, ctx), "N_VNew_Serial"));
  view_mut(w.y.get()) = x0;
  N_VConst(0.0, w.q.get());

  // Adams with a Newton corrector: the closed loop is not stiff for reasonable gains, and the
  // Newton iteration keeps high-gain or saturated controllers from stalling the corrector.
  w.mem.reset(check_ptr(CVodeCreate(CV_ADAMS, ctx), "CVodeCreate"));
  void* mem = w.mem.get();
  check(CVodeSetErrHandlerFn(mem, capture_error, &w.last_error), "CVodeSetErrHandlerFn");
  check(CVodeInit(mem, rhs, 0.0, w.y.get()), "CVodeInit");
  check(CVodeSetUserData(mem, &cb), "CVodeSetUserData");
  check(CVodeSStolerances(mem, options.rtol, options.atol), "CVodeSStolerances");
  w.A.reset(check_ptr(SUNDenseMatrix(kNx, kNx, ctx), "SUNDenseMatrix"));
  w.LS.reset(check_ptr(SUNLinSol_Dense(w.y.get(), w.A.get(), ctx), "SUNLinSol_Dense"));
  check(CVodeSetLinearSolver(mem, w.LS.get(), w.A.get()), "CVodeSetLinearSolver");
  check(CVodeSetJacFn(mem, jac), "CVodeSetJacFn");
  check(CVodeQuadInit(mem, cost_rhs, w.q.get()), "CVodeQuadInit");
  check(CVodeQuadSStolerances(mem, options.rtol, options.atol), "CVodeQuadSStolerances");
  check(CVodeSetQuadErrCon(mem, SUNTRUE), "CVodeSetQuadErrCon");
  check(CVodeRootInit(mem, kNx, box), "CVodeRootInit");
  // The controller's tables end at T: never step past it.
  check(CVodeSetStopTime(mem, T), "CVodeSetStopTime");

  res.t.reserve(grid.size());
  res.x.reserve(grid.size());
  res.t.push_back(0.0);
  res.x.push_back(x0);

  int flag = CV_SUCCESS;
  sunrealtype t = 0.0;
  long steps = 0;
  for (std::size_t k = 1; k < grid.size(); ++k) {
    // CVODES's step limit is per call; give each call what is left of the run's budget.
    check(CVodeSetMaxNumSteps(mem, std::max(1L, options.max_steps - steps)), "CVodeSetMaxNumSteps");
    flag = CVode(mem, grid[k], w.y.get(), &t, CV_NORMAL);
    check(CVodeGetNumSteps(mem, &steps), "CVodeGetNumSteps");
    if (flag < 0 || flag == CV_ROOT_RETURN) break;
    res.t.push_back(grid[k]);
    res.x.push_back(view(w.y.get()));
  }
  res.steps = steps;

  // Only now, with CVODES returned, may the controller's exception continue.
  if (cb.error) std::rethrow_exception(cb.error);

  double cost = std::numeric_limits<double>::quiet_NaN();
  if (flag >= 0) {
    sunrealtype tq = t;
    check(CVodeGetQuad(mem, &tq, w.q.get()), "CVodeGetQuad");
    cost = NV_Ith_S(w.q.get(), 0);
  }

  if (flag == CV_ROOT_RETURN) {
    res.status = SimulationStatus::Diverged;
    res.message = "the state left |x - xf| <= " + std::to_string(options.divergence_bound) +
                  " at t = " + std::to_string(t);
    finish(t, view(w.y.get()), cost);
  } else if (flag < 0) {
    // The last accepted state and the cost up to it, for the record.
    sunrealtype t_last = 0.0;
    CVodeGetCurrentTime(mem, &t_last);
    N_Vector q = w.q.get();
    if (t_last > 0.0 && CVodeGetQuadDky(mem, t_last, 0, q) == CV_SUCCESS) {
      cost = NV_Ith_S(q, 0);
    }
    Vec4 x_last = res.x.back();
    if (t_last > 0.0 && CVodeGetDky(mem, t_last, 0, w.y.get()) == CV_SUCCESS) {
      x_last = view(w.y.get());
    }
    if (cb.nonfinite_at) {
      res.status = SimulationStatus::NonFiniteControl;
      res.message =
          "the controller returned a non-finite value at t = " + std::to_string(*cb.nonfinite_at);
    } else {
      res.status = SimulationStatus::IntegrationFailure;
      res.message = std::string("CVODES ") + flag_name(flag) + " at t = " + std::to_string(t_last) +
                    ": the closed loop diverged or is too stiff";
      if (!w.last_error.empty()) res.message += " (" + w.last_error + ")";
    }
    finish(std::max(t_last, res.t.back()), x_last, cost);
    if (cb.nonfinite_at) res.diverged_at = *cb.nonfinite_at;
  } else {
    res.status = SimulationStatus::Completed;
    res.message = "reached T";
    finish(T, view(w.y.get()), cost);
  }
  return res;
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
