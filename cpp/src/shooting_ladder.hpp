/**
 * @file shooting_ladder.hpp
 * @brief Multiple shooting's globalisation (private to cpp/src): the LQ guess's probe, the
 *        collocation seed (bvp_collocation.hpp), the ladder of finer meshes and the
 *        continuation in x0, in that order, until one converges.
 */
#ifndef BALLBEAM_SRC_SHOOTING_LADDER_HPP
#define BALLBEAM_SRC_SHOOTING_LADDER_HPP

#include <vector>

#include "ballbeam/problem.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/stop.hpp"
#include "shooting_newton.hpp"

namespace ballbeam::shooting {

/// Where the mesh ladder (and the continuation) ended: the outcome and its mesh.
struct MeshOutcome {
  NewtonOutcome result;
  std::vector<double> t;
  int iterations = 0;
  int continuation_steps = 0;
  /// The collocation seed's own continuation in x0 failed: the later stages (finer meshes from
  /// the LQ guess, shooting's continuation) are skipped, to fail fast. On issue 24's 13 x 9
  /// map they solved none of the 6 points where it failed, and took 2.4 s + 9 s on each.
  bool exhausted = false;
};

/**
 * Meshes to try, finer each time: shorter segments make the shooting system more nearly
 * linear in its unknowns, which widens Newton's region of convergence (in the limit it is a
 * collocation method's). The mesh doubles after a failed Newton iteration; when the guess
 * itself cannot be integrated over a segment (it spins the beam ever faster), the next mesh
 * has segments of half the time it lasted. A user's mesh (or initial guess) is tried alone.
 */
MeshOutcome mesh_ladder(const Problem& problem, const ShootingOptions& options, Flows& flows,
                        StopCondition& stop);

/// The continuation in x0 on the ladder's last mesh, when the ladder failed. Continuation
/// costs tens of Newton solves: on meshes beyond kMaxContinuationSegments (very long horizons
/// with very fast modes) the failure is reported instead of taking minutes.
void continue_if_failed(const Problem& problem, const ShootingOptions& options, Flows& flows,
                        StopCondition& stop, MeshOutcome& mesh);

}  // namespace ballbeam::shooting

#endif  // BALLBEAM_SRC_SHOOTING_LADDER_HPP
