/**
 * @file hybrid.hpp
 * @brief The hybrid method: Hermite-Simpson collocation on a coarse mesh, whose states and
 *        costate estimates are the initial guess of multiple shooting, which polishes the
 *        answer to the shooting tolerance.
 *
 * Collocation converges from a straight-line guess where shooting's LQ guess is far from the
 * nonlinear solution (long horizons, far initial states); shooting then gives the accuracy of
 * CVODES at tol. The shooting nodes are mesh points of the collocation mesh.
 */
#ifndef BALLBEAM_HYBRID_HPP
#define BALLBEAM_HYBRID_HPP

#include "ballbeam/collocation.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/solution.hpp"
#include "ballbeam/stop.hpp"

namespace ballbeam {

/// Outcome of the hybrid method: the shooting solution and the collocation that seeded it.
struct HybridResult {
  Solution solution;              ///< the polished shooting solution (its status is final)
  CollocationResult collocation;  ///< the coarse collocation solve (trajectory not kept)
};

/**
 * @brief Solve by coarse collocation, then multiple shooting from its states and costates.
 * @param shooting     options of the polishing step; initial_nodes is ignored (set here);
 *                     its max_time, cancel and interrupted bound the whole call
 * @param collocation  options of the coarse step; intervals = 0 picks a coarse mesh
 *                     (about 20 T intervals, a multiple of the shooting segments)
 * @throws InvalidArgument for invalid options, or a problem with limits (the shooting polish
 *         does not model them; require_modelled_limits)
 * @return the shooting solution; when collocation fails, shooting still runs from its own
 *         default guess and the message says so.
 */
HybridResult solve_hybrid(const Problem& problem, const ShootingOptions& shooting = {},
                          const CollocationOptions& collocation = {});

/**
 * @brief As above, with one stop condition for the whole call (both stages). The public
 *        overload builds it from `shooting`'s max_time, cancel and interrupted; those of
 *        `collocation` are ignored by both. A stop ends the call: no later stage runs.
 */
HybridResult solve_hybrid(const Problem& problem, const ShootingOptions& shooting,
                          const CollocationOptions& collocation, StopCondition& stop);

}  // namespace ballbeam

#endif  // BALLBEAM_HYBRID_HPP
