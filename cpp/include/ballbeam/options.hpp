/**
 * @file options.hpp
 * @brief The solvers' numeric options, each declared once: name, kind, default, allowed range
 *        and a one-line doc.
 *
 * ShootingOptions::validate and CollocationOptions::validate read this table, the bindings
 * expose it (`ballbeam_cpp._core.option_table()`), and the Python API, the CLI flags and the
 * reference documentation take their defaults, ranges and messages from it (in the manner of
 * CasADi's addOption(name, type, default, description)).
 *
 * An option with an `unset` meaning also takes the value 0 for it ("automatic", "no limit",
 * ...); Python spells that value None.
 */
#ifndef BALLBEAM_OPTIONS_HPP
#define BALLBEAM_OPTIONS_HPP

#include <initializer_list>
#include <limits>
#include <string>
#include <string_view>
#include <utility>

namespace ballbeam {

/// Most shooting segments, whether chosen or automatic.
inline constexpr int kMaxSegments = 20000;
/// Most collocation intervals, whether chosen, automatic or reached by mesh refinement
/// (5 (2N + 1) unknowns).
inline constexpr int kMaxCollocationIntervals = 200000;
/// Loosest tolerance of every solver.
inline constexpr double kMaxTol = 1e-2;

enum class OptionKind { Real, Integer, Flag };

/// Which options struct an option belongs to.
enum class OptionScope { Shooting, Collocation };

struct OptionSpec {
  const char* name;
  OptionScope scope;
  OptionKind kind;
  double default_value;
  double lowest;
  double highest;  ///< inf: no upper bound
  /// (lowest, highest] rather than [lowest, highest]; Real options must also be finite.
  bool lowest_open;
  /// What the value 0 means when it is outside the range (e.g. "automatic"); nullptr: none.
  const char* unset;
  const char* unit;  ///< e.g. "seconds", or nullptr
  const char* doc;   ///< one line

  /// What the option must be apart from `unset`: "a finite number in (0, 0.01]",
  /// "an integer in [1, 20000]", "a finite number of seconds > 0", "True or False".
  std::string range_text() const;
  /// The core's rule: "must be 0 (automatic) or an integer in [1, 20000]".
  std::string rule() const;
  bool allows(double value) const;
};

inline constexpr double kNoBound = std::numeric_limits<double>::infinity();

// clang-format off
/// Every option, shooting's first. Columns: name, scope, kind, default, lowest, highest,
/// lowest_open, unset, unit, doc.
inline constexpr OptionSpec kOptionTable[] = {
    {"tol", OptionScope::Shooting, OptionKind::Real, 1e-10, 0.0, kMaxTol, true, nullptr, nullptr,
     "Newton tolerance on the scaled correction of the shooting unknowns"},
    {"max_iter", OptionScope::Shooting, OptionKind::Integer, 100, 1, 100000, false, nullptr,
     nullptr, "Newton iterations per mesh and per continuation step"},
    {"segments", OptionScope::Shooting, OptionKind::Integer, 0, 1, kMaxSegments, false,
     "automatic", nullptr, "number of shooting segments"},
    {"max_steps", OptionScope::Shooting, OptionKind::Integer, 100000, 10, kNoBound, false, nullptr,
     nullptr, "integration steps allowed per segment"},
    {"output_points", OptionScope::Shooting, OptionKind::Integer, 0, 2, 10000000, false,
     "automatic", nullptr, "size of the output grid"},
    {"continuation", OptionScope::Shooting, OptionKind::Flag, 1, 0, 1, false, nullptr, nullptr,
     "fall back to a homotopy in x0 when Newton fails from the linear-quadratic guess"},
    {"max_continuation_steps", OptionScope::Shooting, OptionKind::Integer, 40, 1, kNoBound, false,
     nullptr, nullptr, "steps of that homotopy"},
    {"jacobian_tol", OptionScope::Shooting, OptionKind::Real, 1e-3, 0.0, 1.0, true, nullptr,
     nullptr, "tolerance of the CVODES sensitivity passes that give the Newton matrix"},
    {"verbose", OptionScope::Shooting, OptionKind::Flag, 0, 0, 1, false, nullptr, nullptr,
     "log each mesh, continuation step and Newton iteration to stderr"},
    {"max_time", OptionScope::Shooting, OptionKind::Real, 0, 0.0, kNoBound, true, "no limit",
     "seconds", "wall-clock limit of the whole solve"},
    {"intervals", OptionScope::Collocation, OptionKind::Integer, 0, 1, kMaxCollocationIntervals,
     false, "automatic", nullptr, "mesh intervals"},
    {"tol", OptionScope::Collocation, OptionKind::Real, 1e-10, 0.0, kMaxTol, true, nullptr,
     nullptr, "Ipopt's tol"},
    {"max_iter", OptionScope::Collocation, OptionKind::Integer, 3000, 1, 100000, false, nullptr,
     nullptr, "Ipopt iterations of each collocation solve"},
    {"print_level", OptionScope::Collocation, OptionKind::Integer, 0, 0, 12, false, nullptr,
     nullptr, "Ipopt's print_level; 0 prints nothing"},
    {"mesh_tol", OptionScope::Collocation, OptionKind::Real, 0, 0.0, kMaxTol, true,
     "no refinement", nullptr,
     "refine the mesh until every interval's error estimate is at most this"},
    {"max_mesh_iterations", OptionScope::Collocation, OptionKind::Integer, 10, 0, 100, false,
     nullptr, nullptr, "re-solves allowed by mesh refinement"},
    {"max_time", OptionScope::Collocation, OptionKind::Real, 0, 0.0, kNoBound, true, "no limit",
     "seconds", "wall-clock limit of the whole solve"},
};
// clang-format on

/// The table's entry; an unknown name does not compile where the result is constexpr.
constexpr const OptionSpec& option_spec(OptionScope scope, std::string_view name) {
  for (const OptionSpec& spec : kOptionTable) {
    if (spec.scope == scope && name == spec.name) return spec;
  }
  throw "unknown option";  // NOLINT: reached only for a misspelt name, at compile time
}

/// The default of an option, for the options structs' member initialisers.
constexpr double option_default(OptionScope scope, std::string_view name) {
  return option_spec(scope, name).default_value;
}

/// @throws InvalidArgument "<name> <rule>, got <value>" when `value` is not allowed.
void check_option(OptionScope scope, const std::string& name, double value);

/// check_option for each (name, value), in order: the first value not allowed throws.
void check_options(OptionScope scope,
                   std::initializer_list<std::pair<const char*, double>> named_values);

}  // namespace ballbeam

#endif  // BALLBEAM_OPTIONS_HPP
