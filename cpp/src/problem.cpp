#include "ballbeam/problem.hpp"

#include <cmath>
#include <sstream>
#include <string>
#include <utility>

#include "ballbeam/error.hpp"

namespace ballbeam {
namespace {

std::string format(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

void require_positive(const char* name, double v) {
  if (!std::isfinite(v) || v <= 0.0) {
    throw InvalidArgument(std::string(name) + " must be a finite number > 0, got " + format(v));
  }
}

void require_finite(const char* name, const Vec4& v) {
  for (int i = 0; i < 4; ++i) {
    if (!std::isfinite(v[i])) {
      throw InvalidArgument(std::string(name) + " must have 4 finite entries, got " + format(v[i]) +
                            " at index " + std::to_string(i));
    }
  }
}

}  // namespace

Problem::Problem()
    : Problem(0.7143, 9.81, 6.0, Vec4(2.0, 0.0, 0.0, 0.0), Vec4::Zero(), Vec4::Ones(), 1.0) {}

Problem::Problem(double alpha, double beta, double T, const Vec4& x0, const Vec4& xf, const Vec4& Q,
                 double R, const Limits& limits)
    : alpha_(alpha), beta_(beta), T_(T), x0_(x0), xf_(xf), Q_(Q), R_(R), limits_(limits) {
  require_positive("alpha", alpha);
  require_positive("beta", beta);
  if (!std::isfinite(T) || T <= 0.0 || T > kMaxHorizon) {
    throw InvalidArgument("T must be in (0, " + format(kMaxHorizon) + "], got " + format(T));
  }
  require_finite("x0", x0);
  require_finite("xf", xf);
  for (int i = 0; i < 4; ++i) {
    if (!std::isfinite(Q[i]) || Q[i] <= 0.0) {
      throw InvalidArgument("Q must have 4 finite entries > 0, got " + format(Q[i]) + " at index " +
                            std::to_string(i));
    }
  }
  require_positive("R", R);
  for (const auto& [name, limit] :
       {std::pair{"umax", limits.umax}, std::pair{"theta_max", limits.theta_max},
        std::pair{"r_max", limits.r_max}}) {
    if (limit) require_positive(name, *limit);
  }
}

const char* method_name(Method method) {
  switch (method) {
    case Method::Shooting:
      return "shooting";
    case Method::Collocation:
      return "collocation";
    case Method::Hybrid:
      break;
  }
  return "hybrid";
}

bool models_limits(Method method) {
  return method == Method::Collocation;
}

void require_modelled_limits(const Problem& problem, Method method) {
  if (models_limits(method)) return;
  const Limits& limits = problem.limits();
  const std::string name = std::string("method '") + method_name(method) + "' ";
  if (limits.theta_max || limits.r_max) {
    throw InvalidArgument(name +
                          "does not model state limits theta_max/r_max; use method='collocation'");
  }
  if (limits.umax) {
    throw InvalidArgument(name +
                          "does not saturate the control (umax is set); use method='collocation'");
  }
}

}  // namespace ballbeam
