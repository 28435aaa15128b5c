/**
 * @file stop.hpp
 * @brief Stopping a solve from outside it: a wall-clock limit, a cancellation token that any
 *        thread may set, and an "interrupted" hook (the Python binding's Ctrl-C check).
 *
 * Every solver polls one StopCondition per solve:
 * - shooting before each mesh, continuation step and Newton iteration, and inside CVODES:
 *   the right-hand side polls every kRhsCallsPerPoll evaluations and, once the condition
 *   has fired, returns an unrecoverable error so that CVode returns at once;
 * - collocation in Ipopt's intermediate_callback (once per iteration; returning false makes
 *   Ipopt stop with User_Requested_Stop) and before each mesh-refinement solve;
 * - the hybrid shares one condition between its collocation and shooting stages, so that
 *   max_time bounds the whole call.
 * A stopped solve reports Status::TimeLimit or Status::Interrupted, with NaN numbers and no
 * trajectory like any other failure, and a message saying where it stopped and after how
 * long. The work between two polls is at most kRhsCallsPerPoll right-hand-side evaluations
 * or one Newton step's sparse LU (shooting; the longest measured 2-11 ms), or one Ipopt
 * iteration, i.e. one KKT factorisation by MUMPS, or Ipopt's set-up before its first
 * iteration (collocation: 0.12-0.19 s on 1600 intervals), which cannot be cut short. Once a
 * poll has fired the solver returns without polling again (tests/cpp/test_stop.cpp).
 */
#ifndef BALLBEAM_STOP_HPP
#define BALLBEAM_STOP_HPP

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "ballbeam/status.hpp"

namespace ballbeam {

/// Right-hand-side evaluations between two polls inside CVODES. A shooting solve spends about
/// 4 us of work per evaluation (all of CVODES's and the Newton method's work divided by the
/// evaluations: 203 784 in 0.88 s for the hard case of tests/cpp/test_stop.cpp), so a poll,
/// an atomic load and a clock read of some 20 ns, comes every ~0.1 ms of work and costs
/// nothing measurable.
inline constexpr unsigned kRhsCallsPerPoll = 32;

/// A flag that any thread may set to ask the solves holding it to stop; never reset.
class CancelToken {
 public:
  void set() noexcept { flag_.store(true, std::memory_order_relaxed); }
  bool is_set() const noexcept { return flag_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> flag_{false};
};

/// @throws InvalidArgument unless max_time >= 0 (0 or +inf: no limit; NaN is refused).
void validate_max_time(double max_time);

/**
 * What may stop one solve early. Not thread-safe: one condition belongs to one solve (the
 * token it holds may be set from any thread). Once fired it stays fired.
 */
class StopCondition {
 public:
  /// A condition that never fires.
  StopCondition();
  /**
   * @param max_time     wall-clock seconds from now; 0 or +inf: no limit
   * @param cancel       fires when set (may be null)
   * @param interrupted  fires when it returns true (may be empty); it is called at every
   *                     poll, so an expensive hook must rate-limit itself. What it throws
   *                     propagates out of poll() (the solvers carry it across C callbacks).
   */
  StopCondition(double max_time, std::shared_ptr<const CancelToken> cancel,
                std::function<bool()> interrupted);

  /// Check the token, the hook and the deadline; true once any of them has fired.
  bool poll();
  /// How many times poll() has been called, before and after firing: a solver that stops at
  /// once does not poll again on its way out (tests/cpp/test_stop.cpp counts).
  long polls() const noexcept { return polls_; }
  /// Whether it has fired, without checking again.
  bool stopped() const noexcept { return status_.has_value(); }
  /// Status::TimeLimit or Status::Interrupted; Status::Converged while not stopped().
  Status status() const noexcept { return status_.value_or(Status::Converged); }
  /// E.g. "time limit of 0.05 s reached after 0.0503 s", "interrupted after 1.2 s".
  std::string describe() const;

 private:
  using Clock = std::chrono::steady_clock;
  Clock::time_point start_;
  std::optional<Clock::time_point> deadline_;
  double max_time_ = 0.0;
  std::shared_ptr<const CancelToken> cancel_;
  std::function<bool()> interrupted_;
  std::optional<Status> status_;
  std::string why_;
  double fired_after_ = 0.0;
  long polls_ = 0;
};

/// The stop condition an options struct asks for (its max_time, cancel and interrupted),
/// once the options are validated.
template <class Options>
StopCondition stop_condition_of(const Options& options) {
  options.validate();
  return StopCondition(options.max_time, options.cancel, options.interrupted);
}

/// `solve(stop)` under the stop condition of `options`: the solvers' overloads without a
/// StopCondition argument.
template <class Options, class Solve>
auto with_stop_of(const Options& options, Solve&& solve) {
  StopCondition stop = stop_condition_of(options);
  return solve(stop);
}

}  // namespace ballbeam

#endif  // BALLBEAM_STOP_HPP
