/**
 * @file status.hpp
 * @brief The algorithmic outcome of a solve, and the one table of its names.
 *
 * kStatusNames is the only place that spells a status's name: status_name() reads it, the
 * Python binding builds ballbeam_cpp._core.Status from it and the Python Status takes its
 * members from that enum, so a status added here reaches every layer.
 */
#ifndef BALLBEAM_STATUS_HPP
#define BALLBEAM_STATUS_HPP

#include "ballbeam/status_table.hpp"

namespace ballbeam {

/// Algorithmic outcome of a solve.
enum class Status {
  Converged,            ///< the Newton method met the tolerance
  MaxIterations,        ///< the iteration limit was reached first
  IntegrationFailure,   ///< CVODES could not integrate a segment (e.g. a diverged trajectory)
  SingularJacobian,     ///< the Newton matrix could not be factorised
  LineSearchFailure,    ///< no damped Newton step reduced the error
  ContinuationFailure,  ///< the homotopy in x0 stalled before reaching the problem's x0
  Infeasible,           ///< the constraints cannot be met (collocation with state bounds)
  TimeLimit,            ///< max_time ran out first (see stop.hpp)
  Interrupted,          ///< stopped by a cancel token or an interruption (Ctrl-C)
  NotAMinimum,          ///< an extremal that fails the second-order test (second_order.hpp)
};

/// The last Status value (pickled states store a status as its integer, at most this).
inline constexpr Status kLastStatus = Status::NotAMinimum;

/// A status and its name in the Python API and the JSON output.
using StatusName = NamedStatus<Status>;

/// Every status with its name, in the order of their values.
inline constexpr StatusTable<Status, kLastStatus> kStatusNames{{
    {Status::Converged, "converged"},
    {Status::MaxIterations, "max_iterations"},
    {Status::IntegrationFailure, "integration_failure"},
    {Status::SingularJacobian, "singular_jacobian"},
    {Status::LineSearchFailure, "line_search_failure"},
    {Status::ContinuationFailure, "continuation_failure"},
    {Status::Infeasible, "infeasible"},
    {Status::TimeLimit, "time_limit"},
    {Status::Interrupted, "interrupted"},
    {Status::NotAMinimum, "not_a_minimum"},
}};

static_assert(detail::in_order(kStatusNames),
              "kStatusNames must list every Status once, in the order of their values");

/// Name of a status, as used in the Python API and the JSON output ("converged", ...);
/// "unknown" for a value outside the enumeration.
constexpr const char* status_name(Status status) {
  return detail::name_in(kStatusNames, status);
}

}  // namespace ballbeam

#endif  // BALLBEAM_STATUS_HPP
