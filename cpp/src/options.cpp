#include "ballbeam/options.hpp"

#include <cmath>
#include <cstdio>

#include "ballbeam/error.hpp"

namespace ballbeam {
namespace {

/// A bound as the messages show it: integers in full, reals in %g form (0.01, 1e-10).
std::string bound(double v, OptionKind kind) {
  char buf[32];
  if (kind == OptionKind::Integer) {
    std::snprintf(buf, sizeof buf, "%.0f", v);
  } else {
    std::snprintf(buf, sizeof buf, "%g", v);
  }
  return buf;
}

std::string value_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

}  // namespace

std::string OptionSpec::range_text() const {
  if (kind == OptionKind::Flag) return "True or False";
  std::string noun = kind == OptionKind::Integer ? "an integer" : "a finite number";
  if (unit != nullptr) noun += std::string(" of ") + unit;
  const std::string lo = bound(lowest, kind);
  if (std::isinf(highest)) return noun + (lowest_open ? " > " : " >= ") + lo;
  return noun + " in " + (lowest_open ? "(" : "[") + lo + ", " + bound(highest, kind) + "]";
}

std::string OptionSpec::rule() const {
  const std::string prefix = unset != nullptr ? std::string("0 (") + unset + ") or " : "";
  return "must be " + prefix + range_text();
}

bool OptionSpec::allows(double value) const {
  if (unset != nullptr && value == 0.0) return true;
  if (kind == OptionKind::Flag) return value == 0.0 || value == 1.0;
  if (kind == OptionKind::Real && !std::isfinite(value)) return false;
  if (kind == OptionKind::Integer && value != std::floor(value)) return false;
  const bool above = lowest_open ? value > lowest : value >= lowest;
  return above && value <= highest;
}

void check_option(OptionScope scope, const std::string& name, double value) {
  for (const OptionSpec& spec : kOptionTable) {
    if (spec.scope != scope || name != spec.name) continue;
    if (!spec.allows(value)) {
      throw InvalidArgument(name + " " + spec.rule() + ", got " + value_text(value));
    }
    return;
  }
  throw InvalidArgument("unknown option " + name);
}

void check_options(OptionScope scope,
                   std::initializer_list<std::pair<const char*, double>> named_values) {
  for (const auto& [name, value] : named_values) check_option(scope, name, value);
}

}  // namespace ballbeam
