/**
 * @file shooting_free_time.hpp
 * @brief Multiple shooting with a free final time (private to cpp/src): the outer iteration of
 *        fixed-T solves on H(T) = -w, then the Newton method with T as an unknown.
 */
#ifndef BALLBEAM_SRC_SHOOTING_FREE_TIME_HPP
#define BALLBEAM_SRC_SHOOTING_FREE_TIME_HPP

#include "ballbeam/problem.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/stop.hpp"
#include "shooting_ladder.hpp"

namespace ballbeam::shooting {

/**
 * A free final time. The fixed-T optimum J*(T) has the derivative H, so the optimal T solves
 * H(T) = -w. An outer iteration of fixed-T solves (each warm-started from the last) finds a T
 * whose H is within kFreeTimeClose of -w, by a safeguarded secant method on ln(-H), which is
 * nearly linear in T (H decays like exp(-2 mu T) with the system's slowest stable rate mu);
 * then the Newton method with T as an unknown (time scaled onto [0, 1]) converges from its
 * nodes. Its Jacobian is taken at the integration tolerance: dT/dlambda(0) is a small
 * difference of the sensitivities, which jacobian_tol's looser passes blur.
 */
MeshOutcome free_time_outcome(const Problem& problem, const ShootingOptions& options, Flows& flows,
                              StopCondition& stop);

}  // namespace ballbeam::shooting

#endif  // BALLBEAM_SRC_SHOOTING_FREE_TIME_HPP
