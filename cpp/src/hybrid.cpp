#include "ballbeam/hybrid.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "ballbeam/error.hpp"

namespace ballbeam {
namespace {

/// Coarse mesh density of the collocation step (intervals per unit of time): its costates are
/// then good to ~1e-3 relative (h^4 with h = 0.05), far inside shooting's region of
/// convergence, at a fraction of a fine collocation's cost.
constexpr double kCoarseIntervalsPerSecond = 20.0;
/// Finer shooting meshes tried from the collocation's guess, each kRefinement times the last.
constexpr int kFinerMeshes = 2;
constexpr int kRefinement = 4;

/// The shooting meshes to try, coarsest first: the given one, or the automatic one and
/// kFinerMeshes refinements of it by kRefinement (the costates of this problem can be so
/// large that even the collocation's guess, accurate to ~1e-3, diverges over a segment of the
/// automatic mesh).
std::vector<int> shooting_meshes(const Problem& problem, const ShootingOptions& shooting) {
  const int segments = shooting.segments > 0 ? shooting.segments : automatic_segments(problem);
  std::vector<int> meshes = {segments};
  if (shooting.segments == 0) {
    for (int i = 0, m = segments * kRefinement; i < kFinerMeshes && m <= kMaxRefinedSegments;
         ++i, m *= kRefinement) {
      meshes.push_back(m);
    }
  }
  return meshes;
}

/// The coarse collocation: a uniform mesh whose number of intervals is a multiple of
/// `finest`, so that the shooting nodes of every mesh tried are collocation mesh points.
CollocationOptions coarse_options(const Problem& problem, const CollocationOptions& collocation,
                                  int finest) {
  CollocationOptions coarse = collocation;
  coarse.mesh_tol = 0.0;  // a uniform mesh keeps every shooting node on it
  const int wanted = collocation.intervals > 0
                         ? collocation.intervals
                         : static_cast<int>(std::ceil(kCoarseIntervalsPerSecond * problem.T()));
  coarse.intervals = std::max(1, (wanted + finest - 1) / finest) * finest;
  return coarse;
}

/// Shooting on `segments` segments from the collocation's states and costates at every
/// `stride`-th point of its mesh.
ShootingOptions polish_options(const ShootingOptions& shooting, const CollocationResult& guess,
                               int segments, int stride) {
  ShootingOptions polish = shooting;
  // From a good guess Newton converges or fails fast; the homotopy belongs to the fallback.
  polish.continuation = false;
  polish.initial_nodes.resize(static_cast<std::size_t>(segments));
  for (int k = 0; k < segments; ++k) {
    const std::size_t i = static_cast<std::size_t>(k * stride);
    polish.initial_nodes[static_cast<std::size_t>(k)] << guess.x[i], guess.lambda[i];
  }
  return polish;
}

/// The hybrid result keeps the coarse collocation's summary, not its trajectory.
void drop_trajectory(CollocationResult& collocation) {
  collocation.t.clear();
  collocation.x.clear();
  collocation.u.clear();
  collocation.t_mid.clear();
  collocation.x_mid.clear();
  collocation.u_mid.clear();
  collocation.lambda.clear();
}

}  // namespace

HybridResult solve_hybrid(const Problem& problem, const ShootingOptions& shooting,
                          const CollocationOptions& collocation) {
  shooting.validate();
  collocation.validate();
  StopCondition stop(shooting.max_time, shooting.cancel, shooting.interrupted);
  return solve_hybrid(problem, shooting, collocation, stop);
}

HybridResult solve_hybrid(const Problem& problem, const ShootingOptions& shooting,
                          const CollocationOptions& collocation, StopCondition& stop) {
  shooting.validate();
  collocation.validate();
  // The polish solves the unconstrained Hamiltonian system: a limit shaping the coarse step
  // only would be dropped silently from the answer.
  require_modelled_limits(problem, Method::Hybrid);
  const auto start = std::chrono::steady_clock::now();
  HybridResult out;

  // Shooting nodes are collocation mesh points, so the collocation mesh is a multiple of every
  // shooting mesh tried.
  const std::vector<int> meshes = shooting_meshes(problem, shooting);
  const CollocationOptions coarse = coarse_options(problem, collocation, meshes.back());
  std::string how;
  if (coarse.intervals > kMaxCollocationIntervals) {
    how = "no coarse collocation (the mesh would exceed " +
          std::to_string(kMaxCollocationIntervals) + " intervals)";
  } else {
    out.collocation = solve_collocation(problem, coarse, stop);
    if (!out.collocation.converged()) how = "collocation failed (" + out.collocation.message + ")";
  }

  if (stop.stopped()) {
    // Stopped in the collocation: no shooting stage runs.
    out.solution.problem = problem;
    out.solution.status = stop.status();
    out.solution.message = out.collocation.message;
    how = "stopped in the coarse collocation";
    out.solution.discard_answer();
  } else if (out.collocation.converged()) {
    // A free T starts the polish at the collocation's T_opt, where its nodes are.
    const Problem polished = problem.free_T() ? problem.with_T(out.collocation.T_opt) : problem;
    for (int m : meshes) {
      out.solution = solve_shooting(
          polished, polish_options(shooting, out.collocation, m, coarse.intervals / m), stop);
      how = "shooting on " + std::to_string(m) + " segments from a " +
            std::to_string(coarse.intervals) + "-interval collocation";
      if (out.solution.converged() || stop.stopped()) break;
      how += " failed (" + out.solution.message + ")";
    }
  }
  if (!out.solution.converged() && !stop.stopped()) {
    // The collocation's guess did not do it: shooting's own path (LQ guess, finer meshes,
    // continuation) is the last resort, as for method "shooting".
    ShootingOptions fallback = shooting;
    fallback.initial_nodes.clear();
    out.solution = solve_shooting(problem, fallback, stop);
    how += "; then shooting from the LQ guess";
  }
  out.solution.message = out.solution.message + " (hybrid: " + how + ")";
  drop_trajectory(out.collocation);
  out.solution.solve_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace ballbeam
