/**
 * @file simulate.hpp
 * @brief Closed-loop simulation of the nonlinear ball and beam under a controller, with the
 *        problem's cost as a CVODES quadrature.
 *
 * With a controller u = k(t, x), optionally saturated to |u| <= umax, CVODES integrates the
 * nonlinear model, paper eq. (1),
 *
 *     x1' = x2,  x2' = alpha (x1 x4^2 - beta sin x3),  x3' = x4,  x4' = sat(k(t, x)),
 *
 * from x(0) = x0 over [0, T], together with the running cost of paper eqs. (3)-(4) as an
 * error-controlled quadrature,
 *
 *     J_c = int_0^T  sum_i Q_i (x_i - xf_i)^2 + R u^2  dt,
 *
 * so that J_c is directly comparable with the optimum J* of the same Problem.
 *
 * The run ends early, with a status saying why, when the state leaves the box
 * |x_i - xf_i| <= divergence_bound (located by CVODES's root finding), when the controller
 * returns a non-finite value, or when CVODES fails (e.g. the step limit). An exception thrown
 * by the controller is carried across CVODES and rethrown unchanged from simulate().
 *
 * Every call creates its own SUNDIALS workspace, so simulations can run in parallel threads
 * as long as the controllers themselves are thread-safe.
 */
#ifndef BALLBEAM_SIMULATE_HPP
#define BALLBEAM_SIMULATE_HPP

#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "ballbeam/problem.hpp"
#include "ballbeam/status_table.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

/// A state-feedback (or open-loop) control law u = k(t, x).
using Controller = std::function<double(double t, const Vec4& x)>;

struct SimulationOptions {
  double rtol = 1e-10;  ///< CVODES relative tolerance, on the state and the cost; in (0, 1)
  double atol = 1e-10;  ///< CVODES absolute tolerance, on the state and the cost; > 0
  /// Points of the uniform output grid on [0, T]; 0: automatic, automatic_output_points(T)
  /// (50 per second, in [201, 20001], grid.hpp).
  int output_points = 0;
  /// Limit on the CVODES steps of the whole run (not per output interval), so that no
  /// controller can make a run last forever.
  long max_steps = 200000;
  /// |x_i - xf_i| beyond this for any i means the closed loop diverged.
  double divergence_bound = 1e3;
  /// Saturation |u| <= umax applied to every controller's output; none when empty.
  std::optional<double> umax;

  /// @throws InvalidArgument naming the field when a value is out of range.
  void validate() const;
};

/// How a simulation ended.
enum class SimulationStatus {
  Completed,           ///< reached T
  Diverged,            ///< the state left the box |x - xf| <= divergence_bound
  NonFiniteControl,    ///< the controller returned NaN or an infinity
  IntegrationFailure,  ///< CVODES stopped (step limit, step size too small, ...)
};

/// The last SimulationStatus value.
inline constexpr SimulationStatus kLastSimulationStatus = SimulationStatus::IntegrationFailure;

/// Every simulation status with its name in the Python API and the JSON output, in the order
/// of their values: the one place that spells them (simulation_status_name() and the binding
/// read it).
inline constexpr StatusTable<SimulationStatus, kLastSimulationStatus> kSimulationStatusNames{{
    {SimulationStatus::Completed, "completed"},
    {SimulationStatus::Diverged, "diverged"},
    {SimulationStatus::NonFiniteControl, "non_finite_control"},
    {SimulationStatus::IntegrationFailure, "integration_failure"},
}};

static_assert(detail::in_order(kSimulationStatusNames),
              "kSimulationStatusNames must list every SimulationStatus once, in the order of "
              "their values");

/// Name of a status ("completed", ...); "unknown" for a value outside the enumeration.
constexpr const char* simulation_status_name(SimulationStatus status) {
  return detail::name_in(kSimulationStatusNames, status);
}

struct SimulationResult {
  /// How the run ended: the one record of it (completed() is derived from it).
  SimulationStatus status = SimulationStatus::IntegrationFailure;
  /// Time at which the run ended early (NaN when it completed), whatever the reason in status.
  /// For a non-finite control it is the time of the offending evaluation, which may be a
  /// CVODES trial time slightly past the last step.
  double diverged_at = std::numeric_limits<double>::quiet_NaN();
  std::string message;
  /// J_c over [0, t_end] where t_end = t.back() (= T when completed), with the problem's
  /// terminal cost phi(x(T), T) when completed.
  double cost = std::numeric_limits<double>::quiet_NaN();
  /// max_i |x_i(t_end) - xf_i|.
  double terminal_error = std::numeric_limits<double>::quiet_NaN();
  /// max |u|, max |theta| = max |x3|, max |r| = max |x1| over the recorded trajectory.
  double peak_u = 0.0;
  double peak_theta = 0.0;
  double peak_r = 0.0;
  /// Trajectory: the output grid up to t_end, with the point where the run ended appended
  /// when it ended early. u is the (saturated) control at those points (NaN where the
  /// controller returned a non-finite value).
  std::vector<double> t;
  std::vector<Vec4> x;
  std::vector<double> u;
  long steps = 0;  ///< CVODES steps taken

  /// Whether the run reached T (status == Completed); false for every early end.
  bool completed() const { return status == SimulationStatus::Completed; }
};

/**
 * @brief Simulate the closed loop from the problem's x0 over [0, T].
 * @param problem     model, weights, horizon, x0 and xf (the cost is the problem's)
 * @param controller  the control law; it may throw, and the exception is rethrown unchanged
 * @param options     tolerances, output grid, limits, saturation
 * @return the result; early termination is reported through its status, never thrown.
 * @throws InvalidArgument for invalid options or an empty controller; Error when a SUNDIALS
 *         call fails outside the integration; whatever the controller throws.
 */
SimulationResult simulate(const Problem& problem, const Controller& controller,
                          const SimulationOptions& options = {});

/**
 * @brief Join the simulations of consecutive intervals into one result over their union, e.g.
 *        those of a sampled controller, each interval simulated on its own (its time from 0)
 *        from the state at which the one before ended.
 *
 * Part k's times are offset by starts[k], and its first point is dropped for k > 0 (it repeats
 * the last point of part k - 1). The cost and the steps are the parts' sums; the status, the
 * message and the terminal error are the last part's (only the last part may have ended early),
 * and diverged_at is the last part's offset by its start (NaN when it completed). The peaks
 * are those of the joined trajectory, computed as simulate() computes them.
 * @param parts   the simulations, in order; not empty
 * @param starts  the start time of each part, as many as parts
 * @throws InvalidArgument if parts is empty or starts has another length.
 */
SimulationResult join_simulations(const std::vector<SimulationResult>& parts,
                                  const std::vector<double>& starts);

/**
 * @brief Constant-gain state feedback u = -K . (x - xf).
 * @throws InvalidArgument if K or xf is not finite.
 */
Controller linear_feedback(const Vec4& K, const Vec4& xf);

/**
 * @brief Time-varying state feedback u = -K(t) . (x - xf), with K(t) linearly interpolated
 *        in the table (t_k, K_k) and held constant outside it (e.g. a TVLQR gain).
 * @param t  strictly increasing, finite, at least two times
 * @param K  gains at those times, same length
 * @throws InvalidArgument naming the argument when the table is invalid.
 */
Controller time_varying_feedback(std::vector<double> t, std::vector<Vec4> K, const Vec4& xf);

/**
 * @brief Open-loop control u(t), linearly interpolated in the table (t_k, u_k) and held
 *        constant outside it. The interpolant has kinks at every t_k; to reproduce a smooth
 *        control to O(h^2 max|u''| / 8), the table must be fine.
 * @throws InvalidArgument naming the argument when the table is invalid.
 */
Controller open_loop(std::vector<double> t, std::vector<double> u);

/**
 * @brief Open-loop control u(t) by cubic Hermite interpolation of u and du/dt at t_k (held
 *        constant outside the table). C^1, with error O(h^4 max|u''''| / 384): the choice for
 *        replaying a smooth optimal control, e.g. u = -lambda4 / (2R) and
 *        du/dt = -lambda4' / (2R) from the Hamiltonian system.
 * @throws InvalidArgument naming the argument when the table is invalid.
 */
Controller open_loop_cubic(std::vector<double> t, std::vector<double> u, std::vector<double> dudt);

}  // namespace ballbeam

#endif  // BALLBEAM_SIMULATE_HPP
