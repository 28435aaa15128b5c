#include "shooting_ladder.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

#include "ballbeam/bvp_collocation.hpp"
#include "ballbeam/grid.hpp"

namespace ballbeam::shooting {
namespace {

/// The automatic mesh is refined at most kMeshAttempts - 1 times, and to at most
/// kMaxRefinedSegments segments (shooting.hpp), before continuation is tried.
constexpr int kMeshAttempts = 5;
constexpr int kMaxContinuationSegments = 1000;
/// Newton iterations allowed per continuation step: a step that needs more is better halved.
constexpr int kContinuationNewtonIterations = 30;
/// On a mesh that can still be refined, an iteration whose trial steps fail to integrate this
/// many times in a row (the damped trajectories diverge) gives the mesh up. Such failures
/// each cost up to a step budget: in the far corner of the paper's grid (x0 = (4, 0, -0.3, 0))
/// the 4-segment mesh spent 3.4 s on them, 95% of the solve, before the 16-segment mesh
/// converged in 0.07 s.
constexpr int kDivergedTrialsPerMesh = 3;
/// Newton iterations from the LQ guess on the automatic mesh before the collocation seed is
/// tried: the paper's case takes 14; a guess that needs more is far from the solution, and
/// from the seed Newton takes 2-4 (docs/design-shooting.md, "The globalisation").
constexpr int kLqIterations = 20;
/// How much finer the seed's graded mesh is made when Newton fails from the first one: at
/// x0 = (6, 0, -0.75, 0) (costates near 1e6) the seed on 3114 intervals was 2.7 % off and Newton
/// needed 59 iterations or stalled, depending on rounding; from 6228 it converges in 12.
constexpr int kSeedRefinement = 2;
/// Newton iterations from the first seed before the finer one is made: from a seed Newton
/// converged in at most 10 over issue 24's map, bench_broad.py's and bench.py's cases (3-4 on
/// most), and the first seed at x0 = (6, 0, -0.75, 0) took 43-59 iterations, 1.5 s, to stall.
constexpr int kSeedIterations = 15;
/// Newton from the first seed also stops when a correction grows to this many times the first
/// one: at x0 = (+-6, 0, -+0.75, 0) the corrections grew from 31 to 335 by the third iteration
/// and to 1.5e4 by the fifteenth, five CVODES passes on 1038 segments (1.5 s in all, 0.9 s
/// now). Over the other 153 problems of the map, the broad list and bench.py's cases no
/// iteration count or answer changed (at 4 times, neither).
constexpr double kSeedCorrectionGrowth = 10.0;
/// The LQ guess's probe goes before the collocation seed where the terms its linearisation
/// neglects stay within this fraction of the linear one along it (lq_nonlinearity). Measured
/// on 156 problems (issue 24's map, tools/bench_broad.py's and tools/bench.py's cases; C++
/// driver, medians of 5), probe first against seed first on each: at most 0.15 (26 problems,
/// the paper's case at 0.10 among them) the probe first was faster on 22 (geometric mean 1.1x);
/// above it the seed first was faster on 114 of 124 (1.5x, up to 6x), where the probe took up
/// to its 20 iterations before giving up.
constexpr double kNearlyLinear = 0.15;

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

/// The LQ guess on one mesh, made once: a solve's first look at it decides whether its probe
/// or the collocation seed goes first, and the probe then starts from it.
struct LqStart {
  std::vector<Vec8> nodes;  ///< empty: not made (or already taken)
  std::vector<Mat8> blocks;
};

/// The LQ guess on the automatic mesh of n_seg segments where it stays near its linearisation
/// (lq_nonlinearity at most kNearlyLinear): its probe then goes first. Empty where it leaves it
/// or cannot be formed: the collocation seed goes first.
LqStart nearly_linear_lq(const Problem& problem, int n_seg) {
  LqStart lq;
  std::string why;
  const std::vector<double> t = uniform_grid(problem.T(), n_seg + 1);
  if (!try_lq_guess(problem, t, lq.nodes, why, &lq.blocks) ||
      lq_nonlinearity(problem, t, lq.nodes) > kNearlyLinear) {
    lq.nodes.clear();
  }
  return lq;
}

/// Newton from the LQ guess (or the user's nodes) on one mesh.
/// `probe`: the LQ guess's first try before the collocation seed, given up at its first
/// diverged trial, without a fresh CVODES pass for it. `lq`: the LQ guess on this mesh when it
/// was made already (taken from it), else null.
NewtonOutcome newton_on_mesh(const Problem& problem, const ShootingOptions& options, Flows& flows,
                             StopCondition& stop, const std::vector<double>& t, int max_diverged,
                             bool probe = false, LqStart* lq = nullptr) {
  std::vector<Vec8> guess;
  std::vector<Mat8> lq_blocks;
  std::string why;
  if (lq != nullptr && !lq->nodes.empty()) {
    guess = std::move(lq->nodes);
    lq_blocks = std::move(lq->blocks);
    lq->nodes.clear();
  } else if (!options.initial_nodes.empty()) {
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
/// A seed from which Newton fails is made again on a graded mesh kSeedRefinement times as fine.
NewtonOutcome from_collocation(const Problem& problem, const ShootingOptions& options, Flows& flows,
                               StopCondition& stop, MeshOutcome& out) {
  NewtonOutcome result;
  BvpResult coarse;  // the first seed's, for the finer one
  for (int refinement = 1; refinement <= kSeedRefinement; refinement *= kSeedRefinement) {
    ShootingSeed seed =
        collocation_seed(problem, kGrowthPerSegment, kMaxSegmentLength, &stop, refinement, &coarse);
    coarse = std::move(seed.coarse);
    if (options.verbose) std::fprintf(stderr, "seed: %s\n", seed.message.c_str());
    if (!seed.ok) {
      out.exhausted = seed.homotopy_failed;
      result.status = stop.stopped()         ? stop.status()
                      : seed.homotopy_failed ? Status::ContinuationFailure
                                             : Status::LineSearchFailure;
      result.message = stop.stopped() ? stop.describe() + " in the collocation seed" : seed.message;
      return result;
    }
    const ShootingSystem sys(problem, seed.node_times);
    NewtonSettings settings = newton_settings(options);
    if (refinement < kSeedRefinement) {
      settings.max_iter = std::min(settings.max_iter, kSeedIterations);
      settings.max_correction_growth = kSeedCorrectionGrowth;
    }
    result = newton(sys, flows, problem.x0(), seed.nodes, settings, stop, {});
    out.iterations += result.iterations;
    if (options.verbose) {
      std::fprintf(stderr, "mesh of %zu segments from the seed: %s\n", seed.nodes.size(),
                   result.message.c_str());
    }
    result.message += " from a " + seed.message;
    if (result.status == Status::Converged) {
      out.result = result;
      out.t = seed.node_times;
      return result;
    }
    if (stop.stopped()) return result;
  }
  return result;
}

}  // namespace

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
  LqStart lq = seeded ? LqStart{} : nearly_linear_lq(problem, n_seg);
  if (!seeded && lq.nodes.empty()) {
    seeded = true;
    NewtonOutcome from_seed = from_collocation(problem, options, flows, stop, out);
    if (from_seed.status == Status::Converged || stop.stopped() || out.exhausted) {
      if (from_seed.status != Status::Converged) out.result = std::move(from_seed);
      return out;
    }
  }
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
                                refinable ? kDivergedTrialsPerMesh : 0, !seeded, &lq);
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
      if (stop.stopped() || out.exhausted) {
        if (out.exhausted) {
          from_seed.message = "no solution found: " + out.result.message + " from the LQ guess; " +
                              from_seed.message;
        }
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

void continue_if_failed(const Problem& problem, const ShootingOptions& options, Flows& flows,
                        StopCondition& stop, MeshOutcome& mesh) {
  if (mesh.result.status == Status::Converged || stop.stopped() || !options.continuation ||
      mesh.exhausted || static_cast<int>(mesh.t.size()) - 1 > kMaxContinuationSegments) {
    return;
  }
  std::vector<Vec8> lq;
  std::string why;
  if (!try_lq_guess(problem, mesh.t, lq, why)) return;
  const ShootingSystem sys(problem, mesh.t);
  mesh.result = continuation(problem, sys, flows, lq, options, mesh.iterations,
                             mesh.continuation_steps, stop);
}

}  // namespace ballbeam::shooting
