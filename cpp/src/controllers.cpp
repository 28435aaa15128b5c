#include "ballbeam/controllers.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "ballbeam/error.hpp"

namespace ballbeam {
namespace {

/// Each gain must be finite: "<controller> gain <name> must be a finite number, got <v>".
void check_gains(const char* controller, const GainTable& table, const Vec4& gains) {
  for (int i = 0; i < 4; ++i) {
    if (!std::isfinite(gains[i])) {
      throw InvalidArgument(std::string(controller) + " gain " + table[i].name +
                            " must be a finite number, got " + format_number(gains[i]));
    }
  }
}

}  // namespace

void HauserSettings::validate() const {
  check_gains("hauser", kHauserGains, gains);
  if (!(cos_min > 0.0 && cos_min <= 1.0)) {
    throw InvalidArgument("hauser cos_min must be a finite number in (0, 1], got " +
                          format_number(cos_min));
  }
}

void CascadePdSettings::validate() const {
  check_gains("cascade-pd", kCascadePdGains, gains);
  if (!(std::isfinite(theta_ref_max) && theta_ref_max > 0.0)) {
    throw InvalidArgument("cascade-pd theta_ref_max must be a finite number > 0, got " +
                          format_number(theta_ref_max));
  }
}

Vec4 hauser_coordinates(const Problem& problem, const Vec4& x) {
  const double c = problem.alpha() * problem.beta();
  return Vec4(x[0], x[1], -c * std::sin(x[2]), -c * std::cos(x[2]) * x[3]);
}

Controller hauser(const Problem& problem, const HauserSettings& settings) {
  settings.validate();
  const double c = problem.alpha() * problem.beta();
  const Vec4 psi_f = hauser_coordinates(problem, problem.xf());
  const Vec4 k = settings.gains;
  const double cos_min = settings.cos_min;
  return [c, psi_f, k, cos_min](double /*t*/, const Vec4& x) {
    const double sin3 = std::sin(x[2]);
    const double cos3 = std::cos(x[2]);
    const Vec4 psi(x[0], x[1], -c * sin3, -c * cos3 * x[3]);
    const double v = -k.dot(psi - psi_f);
    // Divide by a cosine at least cos_min in size: the law's singularity at a vertical beam.
    const double divisor = std::abs(cos3) >= cos_min ? cos3 : std::copysign(cos_min, cos3);
    return (c * sin3 * x[3] * x[3] - v) / (c * divisor);
  };
}

Controller cascade_pd(const Problem& problem, const CascadePdSettings& settings) {
  settings.validate();
  const double c = problem.alpha() * problem.beta();
  const Vec4 xf = problem.xf();
  const Vec4 k = settings.gains;
  const double theta_max = settings.theta_ref_max;
  return [c, xf, k, theta_max](double /*t*/, const Vec4& x) {
    const Vec4 e = x - xf;
    // r'' ~ -c theta: a ball beyond the target (e1 > 0) needs theta > 0 to roll back.
    const double theta_ref = std::clamp((k[0] * e[0] + k[1] * e[1]) / c, -theta_max, theta_max);
    return k[2] * (theta_ref - e[2]) - k[3] * e[3];
  };
}

}  // namespace ballbeam
