#include "ballbeam/shooting.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include "ballbeam/error.hpp"
#include "ballbeam/flow.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/options.hpp"
#include "ballbeam/stop.hpp"
#include "shooting_free_time.hpp"
#include "shooting_ladder.hpp"
#include "shooting_newton.hpp"
#include "shooting_system.hpp"

namespace ballbeam {
namespace {

using shooting::Flows;
using shooting::integration_tol_for;
using shooting::MeshOutcome;
using Clock = std::chrono::steady_clock;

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
  const double by_growth =
      std::isnan(mu) ? 0.0 : std::ceil(p.T() * mu / shooting::kGrowthPerSegment);
  const double by_length = std::ceil(p.T() / shooting::kMaxSegmentLength);
  const double n = std::max({2.0, by_growth, by_length});
  return static_cast<int>(std::min(n, static_cast<double>(kMaxSegments)));
}

std::vector<Vec8> lq_guess(const Problem& p, const std::vector<double>& t) {
  return shooting::lq_solution(p, t).nodes;
}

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
    mesh = shooting::free_time_outcome(problem, options, flows, stop);
  } else {
    mesh = shooting::mesh_ladder(problem, options, flows, stop);
    shooting::continue_if_failed(problem, options, flows, stop, mesh);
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
