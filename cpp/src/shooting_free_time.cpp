#include "shooting_free_time.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"

namespace ballbeam::shooting {
namespace {

/// The problem with T fixed at its value (the free-T solve's starting problem).
Problem fixed_time(const Problem& p) {
  FinalConditions ends = p.final_conditions();
  ends.free_T = false;
  ends.time_weight = 0.0;
  return p.with_final_conditions(ends);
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

}  // namespace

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

}  // namespace ballbeam::shooting
