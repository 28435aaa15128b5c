/**
 * @file controllers.hpp
 * @brief Two controllers of the literature, to rate against the optimum: Hauser, Sastry &
 *        Kokotovic's approximate input-output linearisation and a teaching lab's cascade PD.
 *
 * Both are state feedbacks u = k(x) on the model of paper eq. (1),
 *
 *     x1' = x2,  x2' = alpha (x1 x4^2 - beta sin x3),  x3' = x4,  x4' = u,
 *
 * written in C++ so that a simulation (simulate.hpp) runs them without a callback into Python.
 * They return the unsaturated law: the saturation |u| <= umax is the simulation's, as for
 * every controller (SimulationOptions::umax). With c = alpha beta:
 *
 * **hauser** (J. Hauser, S. Sastry & P. Kokotovic, "Nonlinear control via approximate
 * input-output linearization: the ball and beam example", IEEE Trans. Automatic Control
 * 37(3), 1992). For the output y = x1, y'' = alpha (x1 x4^2 - beta sin x3) and the input first
 * appears in y''' through 2 alpha x1 x4 u, whose coefficient vanishes at x4 = 0: the relative
 * degree is not defined at rest. Neglecting the centrifugal term alpha x1 x4^2 gives relative
 * degree 4 where cos x3 != 0, with the approximate coordinates
 *
 *     psi1 = x1,  psi2 = x2,  psi3 = -c sin x3,  psi4 = -c cos x3 x4,
 *
 * in which the approximate system is the chain psi1' = psi2, psi2' = psi3, psi3' = psi4,
 *
 *     psi4' = c sin x3 x4^2 - c cos x3 u.
 *
 * The law makes psi4' = v, with the linear outer loop v = -k . (psi(x) - psi(xf)):
 *
 *     u = (c sin x3 x4^2 - v) / (c cos_c x3),
 *
 * where cos_c x3 is cos x3 moved away from 0 to |cos_c x3| >= cos_min with its sign kept
 * (+cos_min at cos x3 = +0), so u is finite at every finite state. The approximate system's
 * error then obeys e'''' + k4 e''' + k3 e'' + k2 e' + k1 e = 0.
 *
 * **cascade_pd** (the cascade of teaching labs): an outer ball-position PD asks for a beam
 * angle, since r'' ~ -c theta near rest, and an inner beam-angle PD follows it, in the
 * deviations e = x - xf:
 *
 *     theta_ref = clip((kp_r e1 + kd_r e2) / c, -theta_ref_max, theta_ref_max),
 *     u = kp_t (theta_ref - e3) - kd_t e4.
 *
 * Unclipped and linearised, the closed loop's characteristic polynomial is
 * s^4 + kd_t s^3 + kp_t s^2 + kp_t kd_r s + kp_t kp_r; the sign of the outer loop assumes a
 * level target beam (cos xf3 > 0).
 *
 * The default gains and the reasons for them are in docs/design-compare.md.
 */
#ifndef BALLBEAM_CONTROLLERS_HPP
#define BALLBEAM_CONTROLLERS_HPP

#include <array>

#include "ballbeam/problem.hpp"
#include "ballbeam/simulate.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

/// A controller's gain, declared once: its name, default value and a one-line doc. The
/// bindings expose the tables, and the Python face takes its defaults and names from them.
struct GainSpec {
  const char* name;
  double default_value;
  const char* doc;
};

/// The gains of a four-gain controller, in the order of its law.
using GainTable = std::array<GainSpec, 4>;

/// hauser's gains: the LQR gain of the paper's problem (Q = I, R = 1, c = 0.7143 * 9.81) in the
/// psi coordinates, to 4 significant figures, so that near xf = 0 the law's linearisation is
/// that LQR law (closed-loop poles about -0.977 +- 1.653i, -1.011, -1.880).
inline constexpr GainTable kHauserGains = {{
    {"k1", 7.007, "weight of psi1 - psi1(xf) = x1 - xf1 in the outer loop v"},
    {"k2", 14.37, "weight of psi2 - psi2(xf) = x2 - xf2 in v"},
    {"k3", 11.24, "weight of psi3 - psi3(xf) = -c (sin x3 - sin xf3) in v"},
    {"k4", 4.845, "weight of psi4 - psi4(xf) = -c (cos x3 x4 - cos xf3 xf4) in v"},
}};

/// Smallest |cos x3| hauser divides by (|x3| within about 84 degrees of level keeps cos x3).
inline constexpr double kHauserCosMin = 0.1;

/// cascade_pd's gains: both loops damped at 0.7, the inner one 5 times as fast as the outer
/// (omega_r = 0.7 rad/s, omega_t = 3.5 rad/s).
inline constexpr GainTable kCascadePdGains = {{
    {"kp_r", 0.49, "outer loop's proportional gain on x1 - xf1 (omega_r^2), 1/s^2"},
    {"kd_r", 0.98, "outer loop's derivative gain on x2 - xf2 (2 zeta omega_r), 1/s"},
    {"kp_t", 12.25, "inner loop's proportional gain on theta_ref - (x3 - xf3) (omega_t^2), 1/s^2"},
    {"kd_t", 4.9, "inner loop's derivative gain on x4 - xf4 (2 zeta omega_t), 1/s"},
}};

/// Largest beam-angle reference |theta_ref| of cascade_pd, rad (about 29 degrees).
inline constexpr double kCascadePdThetaRefMax = 0.5;

/// The default values of a gain table, in its order.
inline Vec4 default_gains(const GainTable& table) {
  return Vec4(table[0].default_value, table[1].default_value, table[2].default_value,
              table[3].default_value);
}

struct HauserSettings {
  Vec4 gains = default_gains(kHauserGains);  ///< (k1, k2, k3, k4); finite
  double cos_min = kHauserCosMin;            ///< in (0, 1]

  /// @throws InvalidArgument naming the field ("hauser gain k3 must be a finite number, ...").
  void validate() const;
};

struct CascadePdSettings {
  Vec4 gains = default_gains(kCascadePdGains);   ///< (kp_r, kd_r, kp_t, kd_t); finite
  double theta_ref_max = kCascadePdThetaRefMax;  ///< rad; finite, > 0

  /// @throws InvalidArgument naming the field.
  void validate() const;
};

/**
 * @brief hauser's approximate coordinates psi(x) = (x1, x2, -c sin x3, -c cos x3 x4).
 */
Vec4 hauser_coordinates(const Problem& problem, const Vec4& x);

/**
 * @brief Hauser, Sastry & Kokotovic's approximate input-output linearisation (see the file's
 *        comment), with the problem's alpha, beta and target xf.
 * @throws InvalidArgument if the settings are invalid.
 */
Controller hauser(const Problem& problem, const HauserSettings& settings = {});

/**
 * @brief The cascade PD (see the file's comment), with the problem's alpha, beta and target xf.
 * @throws InvalidArgument if the settings are invalid.
 */
Controller cascade_pd(const Problem& problem, const CascadePdSettings& settings = {});

}  // namespace ballbeam

#endif  // BALLBEAM_CONTROLLERS_HPP
