// Analytic derivatives of the model against finite differences, and the general-form system
// against the paper's eq. (11) for its weights.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/problem.hpp"

namespace bb = ballbeam;

namespace {

bb::Problem general_problem() {
  return bb::Problem(0.55, 12.0, 4.0, bb::Vec4(1.0, -0.3, 0.2, 0.4), bb::Vec4(0.5, 0.0, 0.0, 0.0),
                     bb::Vec4(2.0, 0.5, 7.0, 0.3), 0.2);
}

bb::Vec8 random_z(std::mt19937& gen) {
  std::uniform_real_distribution<double> d(-2.0, 2.0);
  bb::Vec8 z;
  for (int i = 0; i < 8; ++i) z[i] = d(gen);
  return z;
}

}  // namespace

TEST(Hamiltonian, RhsMatchesPaperEquation11) {
  // Paper's eq. (11), written out for Q = 1, R = 1, xf = 0.
  const bb::Problem p;
  const double a = p.alpha(), b = p.beta();
  std::mt19937 gen(1);
  for (int trial = 0; trial < 20; ++trial) {
    const bb::Vec8 z = random_z(gen);
    bb::Vec8 ref;
    ref << z[1], a * z[0] * z[3] * z[3] - a * b * std::sin(z[2]), z[3], -0.5 * z[7],
        -a * z[3] * z[3] * z[5] - 2 * z[0], -z[4] - 2 * z[1],
        a * b * std::cos(z[2]) * z[5] - 2 * z[2], -2 * a * z[0] * z[3] * z[5] - z[6] - 2 * z[3];
    // Same arithmetic up to reassociation: a few ulps of the largest term.
    EXPECT_LT((bb::hamiltonian_rhs(p, z) - ref).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(Hamiltonian, JacobianMatchesCentralDifferences) {
  const bb::Problem p = general_problem();
  std::mt19937 gen(2);
  // Central differences: truncation O(h^2) and round-off O(eps/h); h = eps^(1/3) ~ 6e-6
  // balances them at about eps^(2/3) ~ 4e-11 times the size of F's third derivatives, which
  // are O(10) here, so 1e-7 leaves a wide margin while catching any wrong entry (O(1)).
  const double h = std::cbrt(std::numeric_limits<double>::epsilon());
  for (int trial = 0; trial < 20; ++trial) {
    const bb::Vec8 z = random_z(gen);
    const bb::Mat8 J = bb::hamiltonian_jacobian(p, z);
    for (int j = 0; j < 8; ++j) {
      bb::Vec8 e = bb::Vec8::Zero();
      e[j] = h;
      const bb::Vec8 fd = (bb::hamiltonian_rhs(p, z + e) - bb::hamiltonian_rhs(p, z - e)) / (2 * h);
      EXPECT_LT((J.col(j) - fd).cwiseAbs().maxCoeff(), 1e-7) << "column " << j;
    }
  }
}

TEST(Hamiltonian, CostateEquationIsMinusGradientOfH) {
  // lambda' = -dH/dx and x' = dH/dlambda (with u eliminated, since dH/du = 0 there):
  // the system is Hamiltonian, which is what makes H a first integral.
  const bb::Problem p = general_problem();
  std::mt19937 gen(3);
  const double h = std::cbrt(std::numeric_limits<double>::epsilon());
  for (int trial = 0; trial < 20; ++trial) {
    const bb::Vec8 z = random_z(gen);
    const bb::Vec8 F = bb::hamiltonian_rhs(p, z);
    for (int j = 0; j < 8; ++j) {
      bb::Vec8 e = bb::Vec8::Zero();
      e[j] = h;
      const double dH = (bb::hamiltonian(p, z + e) - bb::hamiltonian(p, z - e)) / (2 * h);
      const double expected = j < 4 ? -F[j + 4] : F[j - 4];
      // Same finite-difference error budget as above.
      EXPECT_NEAR(dH, expected, 1e-7) << "component " << j;
    }
  }
}

TEST(Hamiltonian, LinearisationIsJacobianAtTarget) {
  const bb::Problem p = general_problem();
  const bb::Linearisation lin = bb::linearise_at_target(p);
  bb::Vec8 zf = bb::Vec8::Zero();
  zf.head<4>() = p.xf();
  EXPECT_EQ(lin.M, bb::hamiltonian_jacobian(p, zf));
  // xf = [0.5, 0, 0, 0] is an equilibrium: no affine term.
  EXPECT_EQ(lin.c, bb::Vec8::Zero());
}

TEST(Hamiltonian, OptimalControlMakesHStationaryInU) {
  // H(z, u) = L(x, u) + lambda^T f(x, u) is a quadratic in u with dH/du = 2 R u + lambda4, so
  // the central difference is exact up to rounding: of size eps |H| / h with h = 1e-3 and
  // |H| < 1e2 here, about 1e-11.
  const bb::Problem p = general_problem();
  std::mt19937 gen(4);
  for (int trial = 0; trial < 20; ++trial) {
    const bb::Vec8 z = random_z(gen);
    const double u = bb::optimal_control(p, z), h = 1e-3;
    EXPECT_EQ(bb::hamiltonian(p, z, u), bb::hamiltonian(p, z));
    EXPECT_EQ(bb::running_cost(p, bb::Vec4(z.head<4>()), u), bb::running_cost(p, z));
    const double dHdu = (bb::hamiltonian(p, z, u + h) - bb::hamiltonian(p, z, u - h)) / (2 * h);
    EXPECT_NEAR(dHdu, 0.0, 1e-9);
  }
}

TEST(Hamiltonian, LinearisationHoldsTheModelsAAndB) {
  const bb::Problem p = general_problem();
  const bb::Linearisation lin = bb::linearise_at_target(p);
  EXPECT_EQ(lin.A, bb::dynamics_jacobian(p, p.xf()));
  EXPECT_EQ(lin.B, bb::Vec4(0, 0, 0, 1));
  // M = [[A, -B B^T / (2R)], [-2 diag(Q), -A^T]].
  const bb::Mat4 A = lin.M.topLeftCorner(4, 4), control = lin.M.topRightCorner(4, 4);
  const bb::Mat4 minus_At = lin.M.bottomRightCorner(4, 4);
  EXPECT_EQ(A, lin.A);
  EXPECT_EQ(control, bb::Mat4(-lin.B * lin.B.transpose() / (2.0 * p.R())));
  EXPECT_EQ(minus_At, bb::Mat4(-lin.A.transpose()));
}

TEST(Problem, DefaultsAreThePapers) {
  const bb::Problem p;
  EXPECT_EQ(p.alpha(), 0.7143);
  EXPECT_EQ(p.beta(), 9.81);
  EXPECT_EQ(p.T(), 6.0);
  EXPECT_EQ(p.x0(), bb::Vec4(2, 0, 0, 0));
  EXPECT_EQ(p.xf(), bb::Vec4::Zero());
  EXPECT_EQ(p.Q(), bb::Vec4::Ones());
  EXPECT_EQ(p.R(), 1.0);
}

TEST(Problem, RejectsInvalidFieldsByName) {
  const bb::Vec4 ok(1, 0, 0, 0), one = bb::Vec4::Ones();
  const double nan = std::nan("");
  auto message = [](auto make) {
    try {
      make();
    } catch (const bb::InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_EQ(message([&] { bb::Problem(0.0, 1, 1, ok, ok, one, 1); }).rfind("alpha", 0), 0u);
  EXPECT_EQ(message([&] { bb::Problem(1, -1, 1, ok, ok, one, 1); }).rfind("beta", 0), 0u);
  EXPECT_EQ(message([&] { bb::Problem(1, 1, 0, ok, ok, one, 1); }).rfind("T", 0), 0u);
  EXPECT_EQ(message([&] { bb::Problem(1, 1, 2e4, ok, ok, one, 1); }).rfind("T", 0), 0u);
  EXPECT_EQ(
      message([&] { bb::Problem(1, 1, 1, bb::Vec4(nan, 0, 0, 0), ok, one, 1); }).rfind("x0", 0),
      0u);
  EXPECT_EQ(message([&] {
              bb::Problem(1, 1, 1, ok, bb::Vec4(0, 0, INFINITY, 0), one, 1);
            }).rfind("xf", 0),
            0u);
  EXPECT_EQ(message([&] { bb::Problem(1, 1, 1, ok, ok, bb::Vec4(1, 0, 1, 1), 1); }).rfind("Q", 0),
            0u);
  EXPECT_EQ(message([&] { bb::Problem(1, 1, 1, ok, ok, one, nan); }).rfind("R", 0), 0u);
}
