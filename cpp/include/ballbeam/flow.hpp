/**
 * @file flow.hpp
 * @brief The flow of the state/costate system z' = F(z) by a fixed-size explicit
 *        Runge-Kutta method: Boost.Odeint's Runge-Kutta-Fehlberg 7(8) with step-size
 *        control, on std::array states of 8 numbers (9 with the running cost).
 *
 * Shooting's residual passes and its final pass need only z(t1) (and the cost and z at output
 * times), never sensitivities. For an 8-dimensional system CVODES's per-step bookkeeping
 * (N_Vector calls, Nordsieck history, its restart at every segment boundary) costs about
 * 2 us a step against some 20 ns for one evaluation of F; this integrator has none of it, so
 * a whole horizon of the paper's problem costs 12-24 us instead of about 1 ms
 * (docs/design-shooting.md). CVODES stays the integrator of the sensitivity passes, which
 * give the Newton matrix (integrator.hpp).
 *
 * The error test is odeint's: per component, |err_i| <= atol + rtol |z_i| (the cost in the
 * test too). The last accepted step size of one integration starts the next one, so
 * consecutive segments of a shooting pass continue where the previous one ended instead of
 * restarting from a small step as a multistep method must.
 */
#ifndef BALLBEAM_FLOW_HPP
#define BALLBEAM_FLOW_HPP

#include "ballbeam/integrator.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

class StopCondition;

struct FlowSettings {
  double rtol = 1e-12;
  double atol = 1e-12;
  long max_steps = 100000;  ///< accepted steps per segment
  /// States beyond this magnitude mean the trajectory has diverged (as IntegratorSettings).
  double blowup = 1e10;
};

/**
 * One integrator of the flow. A request may ask for the cost and output times but not for
 * sensitivities. Not shared between threads; holds no resources beyond itself.
 */
class Flow {
 public:
  Flow(const Problem& problem, const FlowSettings& settings);

  void set_tolerances(double rtol, double atol);
  /// Change the step limit per segment (at most the settings' max_steps).
  void set_max_steps(long max_steps);
  /// Poll `stop` every kRhsCallsPerPoll evaluations of F (as Integrator::set_stop).
  void set_stop(StopCondition* stop) { stop_ = stop; }

  /**
   * @brief Integrate one segment.
   * @return ok = false with a message when the step limit is reached, the step size
   *         underflows or the trajectory diverges; `stopped` when the stop condition fired.
   * @throws Error when the request asks for sensitivities.
   */
  SegmentResult integrate(const SegmentRequest& request);

  /// Counters: steps (accepted), rhs_evals, error_test_fails (rejected steps), integrations.
  const IntegratorStats& stats() const { return stats_; }

 private:
  /// One integration on states of N numbers (flow.cpp).
  template <int N>
  class Run;

  Problem problem_;
  FlowSettings settings_;
  long max_steps_;
  double last_step_ = 0.0;  ///< last accepted step size: the next integration starts with it
  StopCondition* stop_ = nullptr;
  unsigned rhs_calls_ = 0;
  IntegratorStats stats_;
};

}  // namespace ballbeam

#endif  // BALLBEAM_FLOW_HPP
