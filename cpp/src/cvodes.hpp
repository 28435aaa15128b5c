/**
 * @file cvodes.hpp
 * @brief The one CVODES wrapper of the core (private to cpp/src): a CVODES memory set up,
 *        owned and checked in one place, used by shooting's Integrator (integrator.cpp) and by
 *        the closed-loop simulation (simulate.cpp).
 *
 * A Cvodes owns every SUNDIALS object of one integration workspace: the context, the state
 * vector, an optional scalar quadrature and n forward sensitivities, the dense Newton linear
 * solver or the fixed-point nonlinear solvers, and the CVODES memory. CVODES's error messages
 * are captured as text (last_error) instead of printed, and every SUNDIALS call is checked
 * (sundials_support.hpp). The users keep what differs: their right-hand sides and the CVode
 * loop.
 *
 * Callbacks never let an exception into C: guarded() runs their body, stores what it throws
 * and returns -1 (unrecoverable, so CVode returns at once); the user rethrows it with
 * rethrow_stored() after CVode has returned.
 */
#ifndef BALLBEAM_SRC_CVODES_HPP
#define BALLBEAM_SRC_CVODES_HPP

#include <Eigen/Dense>
#include <exception>
#include <memory>
#include <string>

#include "sundials_support.hpp"

namespace ballbeam::sundials {

/// The N values of a serial vector as an Eigen vector (no copy).
template <int N>
Eigen::Map<const Eigen::Matrix<double, N, 1>> view(N_Vector v) {
  return Eigen::Map<const Eigen::Matrix<double, N, 1>>(N_VGetArrayPointer(v));
}
template <int N>
Eigen::Map<Eigen::Matrix<double, N, 1>> view_mut(N_Vector v) {
  return Eigen::Map<Eigen::Matrix<double, N, 1>>(N_VGetArrayPointer(v));
}

/// Run the body of a CVODES callback: its return value, or -1 (unrecoverable) with the
/// exception stored in `error` when it throws.
template <typename Body>
int guarded(std::exception_ptr& error, Body&& body) noexcept {
  try {
    return body();
  } catch (...) {
    error = std::current_exception();
    return -1;
  }
}

/// Rethrow what a callback stored, once CVODES has returned.
inline void rethrow_stored(const std::exception_ptr& error) {
  if (error) std::rethrow_exception(error);
}

/// What one CVODES memory is set up with.
struct CvodesSetup {
  int n = 0;                  ///< state dimension
  int lmm = CV_ADAMS;         ///< CV_ADAMS or CV_BDF
  CVRhsFn rhs = nullptr;      ///< y' = f(t, y)
  void* user_data = nullptr;  ///< handed to every callback
  double t0 = 0.0;
  const double* y0 = nullptr;  ///< n initial values, read by the constructor; null: zeros
  double rtol = 1e-6;  ///< of the state, the quadrature and the sensitivities (set_tolerances)
  double atol = 1e-6;
  long max_steps = 500;  ///< per CVode call (CVODES's default)
  /// Newton corrector with a dense linear solver and this Jacobian; null: fixed-point
  /// iteration (no linear solve; for the state and, staggered, the sensitivities).
  CVLsJacFn jac = nullptr;
  CVQuadRhsFn quadrature = nullptr;     ///< right-hand side of one quadrature; null: none
  CVSensRhsFn sensitivities = nullptr;  ///< of n sensitivities, staggered; null: none
  CVRootFn roots = nullptr;             ///< n_roots root functions; null: none
  int n_roots = 0;
  /// Fused vector kernels (N_VEnableFusedOps_Serial): with 8 sensitivity vectors of length 8
  /// (the Integrator), CVODES's time goes into the per-call overhead of vector operations,
  /// which the fused kernels cut.
  bool fused_ops = false;
};

class Cvodes {
 public:
  /// @throws Error naming the SUNDIALS call that failed.
  explicit Cvodes(const CvodesSetup& setup);
  Cvodes(const Cvodes&) = delete;
  Cvodes& operator=(const Cvodes&) = delete;

  /// The tolerances of the state, and of the quadrature and sensitivities when set up.
  void set_tolerances(double rtol, double atol);

  void* mem() const { return mem_.get(); }
  N_Vector y() const { return y_.get(); }
  N_Vector q() const { return q_.get(); }     ///< null without a quadrature
  N_Vector* yS() const { return yS_.get(); }  ///< null without sensitivities
  bool newton() const { return A_ != nullptr; }
  bool quadrature() const { return q_ != nullptr; }
  bool sensitivities() const { return yS_ != nullptr; }

  /// CVODES's last error message ("CVode: At t = ..."), empty when there was none since
  /// clear_error().
  const std::string& last_error() const { return last_error_; }
  void clear_error() { last_error_.clear(); }

  /// A counter since the last CVodeInit or CVodeReInit, e.g.
  /// counter(CVodeGetNumSteps, "CVodeGetNumSteps").
  long counter(int (*get)(void*, long*), const char* call) const;
  /// The time CVODES has reached (its last accepted step).
  double current_time() const;

 private:
  void set_corrector(const CvodesSetup& setup);

  int n_ = 0;
  std::string last_error_;
  // Destroyed in reverse order: the CVODES memory first, as in the SUNDIALS examples, then
  // the solvers, the vectors and last the context.
  std::unique_ptr<_SUNContext, ContextDeleter> ctx_;
  std::unique_ptr<_generic_N_Vector, VectorDeleter> y_;
  std::unique_ptr<_generic_N_Vector, VectorDeleter> q_;
  std::unique_ptr<N_Vector, VectorArrayDeleter> yS_;
  std::unique_ptr<_generic_SUNMatrix, MatrixDeleter> A_;
  std::unique_ptr<_generic_SUNLinearSolver, SolverDeleter> LS_;
  std::unique_ptr<_generic_SUNNonlinearSolver, NonlinearSolverDeleter> NLS_;
  std::unique_ptr<_generic_SUNNonlinearSolver, NonlinearSolverDeleter> NLS_sens_;
  std::unique_ptr<void, CvodeDeleter> mem_;
};

}  // namespace ballbeam::sundials

#endif  // BALLBEAM_SRC_CVODES_HPP
