// The controllers of the literature (controllers.hpp): each law's value at hand-picked states
// equals its formula written out here, its linearisation at rest is the linear gain the header
// states, hauser's clipped cosine never gives a non-finite control, and invalid settings are
// refused with messages naming the field.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "ballbeam/controllers.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/problem.hpp"

namespace bb = ballbeam;

namespace {

const double kPi = std::acos(-1.0);

bb::Problem with_target(const bb::Vec4& xf) {
  const bb::Problem p;
  return bb::Problem(p.alpha(), p.beta(), p.T(), p.x0(), xf, p.Q(), p.R());
}

/// Central-difference gradient of u = k(0, x) at x; error O(h^2) times the law's third
/// derivatives.
bb::Vec4 gradient(const bb::Controller& k, const bb::Vec4& x, double h) {
  bb::Vec4 g;
  for (int j = 0; j < 4; ++j) {
    bb::Vec4 up = x, down = x;
    up[j] += h;
    down[j] -= h;
    g[j] = (k(0.0, up) - k(0.0, down)) / (2.0 * h);
  }
  return g;
}

/// Message of the InvalidArgument that `make` throws ("" if none).
template <class F>
std::string message_of(F&& make) {
  try {
    make();
  } catch (const bb::InvalidArgument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Hauser, LawAtAHandPickedStateIsTheFormula) {
  // x3 = pi/6: sin x3 = 1/2, cos x3 = sqrt(3)/2; gains 1..4, target xf = (0.5, 0, 0, 0).
  const bb::Problem p = with_target(bb::Vec4(0.5, 0.0, 0.0, 0.0));
  const double c = p.alpha() * p.beta();
  bb::HauserSettings s;
  s.gains = bb::Vec4(1.0, 2.0, 3.0, 4.0);
  const bb::Vec4 x(1.5, -0.2, kPi / 6.0, 0.4);
  const double cos3 = std::sqrt(3.0) / 2.0;
  // psi - psi(xf) = (1.5 - 0.5, -0.2, -c/2, -c cos3 0.4); v = -k . (psi - psi(xf)).
  const double v = -(1.0 * 1.0 + 2.0 * -0.2 + 3.0 * (-c / 2.0) + 4.0 * (-c * cos3 * 0.4));
  const double expected = (c * 0.5 * 0.4 * 0.4 - v) / (c * cos3);
  // The same operations up to rounding in a different order (sin(pi/6) is 0.5 to 1 ulp).
  EXPECT_NEAR(bb::hauser(p, s)(0.0, x), expected, 1e-14 * std::abs(expected));
  EXPECT_EQ(bb::hauser(p, s)(0.0, p.xf()), 0.0);  // the target is an equilibrium of the law
  const bb::Vec4 psi = bb::hauser_coordinates(p, x);
  EXPECT_EQ(psi[0], x[0]);
  EXPECT_EQ(psi[1], x[1]);
  EXPECT_NEAR(psi[2], -c * 0.5, 1e-15 * c);
  EXPECT_NEAR(psi[3], -c * cos3 * 0.4, 1e-15 * c);
}

TEST(Hauser, LinearisationAtRestIsTheStatedLinearGain) {
  // At xf = 0: u ~ -v / c = (k1 x1 + k2 x2) / c - k3 x3 - k4 x4, i.e. u = -K x with
  // K = (-k1 / c, -k2 / c, k3, k4): with the default gains, the paper's LQR gain to the 4 digits
  // of the table, K ~ (-1, -2.051, 11.24, 4.845).
  const bb::Problem p;
  const double c = p.alpha() * p.beta();
  const bb::Vec4 k = bb::default_gains(bb::kHauserGains);
  // h = 1e-5: central differences, error ~ h^2 |u'''| ~ 1e-10 times gains of order 10.
  const bb::Vec4 g = gradient(bb::hauser(p), bb::Vec4::Zero(), 1e-5);
  const bb::Vec4 expected(k[0] / c, k[1] / c, -k[2], -k[3]);
  for (int j = 0; j < 4; ++j) EXPECT_NEAR(g[j], expected[j], 1e-8) << j;
  // K = -g: the LQR gain's K1 = -sqrt(Q1 / R) = -1 and K2 = -2.051, to the table's 4 digits.
  EXPECT_NEAR(g[0], 1.0, 1e-3);
  EXPECT_NEAR(g[1], 2.051, 1e-3);
}

TEST(Hauser, ClippedCosineNeverGivesANonFiniteControl) {
  const bb::Problem p;
  const double c = p.alpha() * p.beta();
  const bb::HauserSettings s;
  const bb::Controller k = bb::hauser(p, s);
  const bb::Vec4 gains = s.gains;
  // Beam angles across several turns, the vertical ones among them exactly as doubles give
  // them (cos(pi/2) = 6e-17), their neighbours, and a signed zero cosine's neighbourhood.
  std::vector<double> angles;
  for (int i = -4000; i <= 4000; ++i) angles.push_back(i * 1e-3 * kPi);
  for (double a : {kPi / 2.0, -kPi / 2.0, 3.0 * kPi / 2.0}) {
    angles.push_back(a);
    angles.push_back(std::nextafter(a, 10.0));
    angles.push_back(std::nextafter(a, -10.0));
  }
  for (double x3 : angles) {
    for (double x4 : {-30.0, 0.0, 1e-3, 30.0}) {
      const bb::Vec4 x(2.0, -1.0, x3, x4);
      const double u = k(0.0, x);
      ASSERT_TRUE(std::isfinite(u)) << "x3 = " << x3 << ", x4 = " << x4;
      // |u| <= (c x4^2 + |v|) / (c cos_min), |v| <= |k| . |psi| with |psi3|, |psi4/x4| <= c.
      const double v_bound = gains.cwiseAbs().dot(bb::Vec4(2.0, 1.0, c, c * std::abs(x4)));
      EXPECT_LE(std::abs(u), (c * x4 * x4 + v_bound) / (c * s.cos_min) * (1.0 + 1e-12));
    }
  }
  // At a vertical beam the divisor is cos_min itself, with the sign of cos x3 (+ at pi/2).
  const bb::Vec4 x(2.0, -1.0, kPi / 2.0, 0.5);
  const bb::Vec4 psi = bb::hauser_coordinates(p, x);
  const double v = -gains.dot(psi);
  EXPECT_NEAR(k(0.0, x), (c * std::sin(x[2]) * 0.25 - v) / (c * s.cos_min), 1e-12 * c);
  const bb::Vec4 y(2.0, -1.0, -kPi / 2.0 + 1e-9, 0.5);  // cos > 0 there too
  const double vy = -gains.dot(bb::hauser_coordinates(p, y));
  EXPECT_NEAR(k(0.0, y), (c * std::sin(y[2]) * 0.25 - vy) / (c * s.cos_min), 1e-12 * c);
  const bb::Vec4 z(2.0, -1.0, kPi / 2.0 + 1e-3, 0.5);  // cos < 0: the divisor is -cos_min
  const double vz = -gains.dot(bb::hauser_coordinates(p, z));
  EXPECT_NEAR(k(0.0, z), (c * std::sin(z[2]) * 0.25 - vz) / (-c * s.cos_min), 1e-12 * c);
}

TEST(CascadePd, LawAtHandPickedStatesIsTheFormula) {
  const bb::Problem p = with_target(bb::Vec4(0.5, 0.0, 0.1, 0.0));
  const double c = p.alpha() * p.beta();
  bb::CascadePdSettings s;
  s.gains = bb::Vec4(1.0, 2.0, 30.0, 8.0);
  s.theta_ref_max = 0.3;
  const bb::Controller k = bb::cascade_pd(p, s);
  // e = x - xf = (0.5, -0.2, 0.2, 0.4): theta_ref = (1 * 0.5 + 2 * -0.2) / c, inside the clip.
  const bb::Vec4 x(1.0, -0.2, 0.3, 0.4);
  const double theta_ref = (0.5 - 0.4) / c;
  EXPECT_NEAR(k(0.0, x), 30.0 * (theta_ref - 0.2) - 8.0 * 0.4, 1e-14 * 30.0);
  // e1 = 5: theta_ref = 5 / c > 0.3, clipped to 0.3; e1 = -5 to -0.3.
  EXPECT_NEAR(k(0.0, bb::Vec4(5.5, 0.0, 0.1, 0.0)), 30.0 * 0.3, 1e-14 * 30.0);
  EXPECT_NEAR(k(0.0, bb::Vec4(-4.5, 0.0, 0.1, 0.0)), -30.0 * 0.3, 1e-14 * 30.0);
  EXPECT_EQ(k(0.0, p.xf()), 0.0);
}

TEST(CascadePd, LinearisationAtRestIsTheStatedLinearGain) {
  // u = kp_t ((kp_r x1 + kd_r x2) / c - x3) - kd_t x4: linear where the clip is inactive, so
  // differences of size 1e-5 reproduce it to rounding (1e-16 / 1e-5 times the gains).
  const bb::Problem p;
  const double c = p.alpha() * p.beta();
  const bb::Vec4 k = bb::default_gains(bb::kCascadePdGains);
  const bb::Vec4 g = gradient(bb::cascade_pd(p), bb::Vec4::Zero(), 1e-5);
  const bb::Vec4 expected(k[2] * k[0] / c, k[2] * k[1] / c, -k[2], -k[3]);
  for (int j = 0; j < 4; ++j) EXPECT_NEAR(g[j], expected[j], 1e-9) << j;
}

TEST(LiteratureControllers, InvalidSettingsAreRefusedNamingTheField) {
  const bb::Problem p;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  bb::HauserSettings h;
  h.gains[2] = nan;
  EXPECT_EQ(message_of([&] { bb::hauser(p, h); }),
            "hauser gain k3 must be a finite number, got nan");
  h = {};
  h.cos_min = 0.0;
  EXPECT_EQ(message_of([&] { bb::hauser(p, h); }),
            "hauser cos_min must be a finite number in (0, 1], got 0.0");
  h.cos_min = nan;
  EXPECT_NE(message_of([&] { bb::hauser(p, h); }), "");
  bb::CascadePdSettings s;
  s.gains[3] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(message_of([&] { bb::cascade_pd(p, s); }),
            "cascade-pd gain kd_t must be a finite number, got inf");
  s = {};
  s.theta_ref_max = -0.1;
  EXPECT_EQ(message_of([&] { bb::cascade_pd(p, s); }),
            "cascade-pd theta_ref_max must be a finite number > 0, got -0.1");
  s.theta_ref_max = std::numeric_limits<double>::infinity();
  EXPECT_NE(message_of([&] { bb::cascade_pd(p, s); }), "");
}
