/**
 * @file shooting_newton.hpp
 * @brief Multiple shooting's damped Newton method on one mesh (private to cpp/src): residual
 *        passes on the RKF78 flow, Jacobians from CVODES sensitivity passes updated by secant
 *        steps between them, Deuflhard's natural monotonicity test for the damping.
 */
#ifndef BALLBEAM_SRC_SHOOTING_NEWTON_HPP
#define BALLBEAM_SRC_SHOOTING_NEWTON_HPP

#include <string>
#include <vector>

#include "ballbeam/flow.hpp"
#include "ballbeam/integrator.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/status.hpp"
#include "ballbeam/stop.hpp"
#include "shooting_system.hpp"

namespace ballbeam::shooting {

struct NewtonOutcome {
  Status status = Status::MaxIterations;
  std::string message;
  int iterations = 0;
  int jacobians = 0;
  std::vector<Vec8> nodes;
  double T = 0.0;  ///< the final time of `nodes` (the free one's value when T is free)
  /// When the guess itself could not be integrated: how long its failing segment lasted.
  double guess_survived = -1.0;
  /// The mesh was given up after NewtonSettings::max_diverged diverged trials in a row.
  bool trials_diverged = false;
};

/// The integrators of one solve: the RKF78 flow for residual passes (flow.hpp), CVODES for
/// the sensitivity passes that give the Newton matrix.
struct Flows {
  Flow residual;
  Integrator sensitivity;
};

struct NewtonSettings {
  double tol = 1e-10;          ///< on the scaled correction
  int max_iter = 100;          ///< Newton iterations
  double jacobian_tol = 1e-4;  ///< CVODES tolerance of the sensitivity passes
  bool verbose = false;
  /// Consecutive failed trial integrations in one iteration after which the mesh is given
  /// up (0: never; the damping goes on down to kMinDamping).
  int max_diverged = 0;
  /// Whether a trial that diverges with a secant-updated or linearised Jacobian takes a fresh
  /// CVODES pass; the LQ guess's probe before the collocation seed does not (on far states
  /// such passes along spinning trajectories were two thirds of a solve).
  bool retry_fresh = true;
  /// The iteration is given up when a Newton correction exceeds this many times the first one
  /// (0: never): the iterates are leaving the guess's neighbourhood.
  double max_correction_growth = 0.0;
};

/// The Newton method on the system `sys` with x(0) = x0 from `guess`. `approximate_G`: blocks
/// to start the secant updates from instead of a CVODES pass (the LQ guess's linearised flow);
/// empty: a CVODES pass at the guess.
NewtonOutcome newton(const ShootingSystem& sys, Flows& flows, const Vec4& x0,
                     const std::vector<Vec8>& guess, const NewtonSettings& settings,
                     StopCondition& stop, const std::vector<Mat8>& approximate_G = {});

/// The Newton settings of a solve's options.
NewtonSettings newton_settings(const ShootingOptions& options);

}  // namespace ballbeam::shooting

#endif  // BALLBEAM_SRC_SHOOTING_NEWTON_HPP
