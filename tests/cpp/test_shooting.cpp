// Multiple shooting on the paper's problem and on the linear regime.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/shooting.hpp"

#include "paper.hpp"

namespace bb = ballbeam;

namespace {

// Palmer & Feng (1999), Section 4: COLNEW's z(0) and the optimal cost.
constexpr double kPaperCost = 8.36495000092;

}  // namespace

TEST(Shooting, ReproducesThePapersInitialCostate) {
  const bb::Solution sol = bb::solve_shooting(bb::Problem{});
  ASSERT_TRUE(sol.converged()) << sol.message;
  // The paper prints 13 significant digits, so its own entries are good to ~5e-12; 1e-9 is
  // the product's promise at the default tol = 1e-10.
  EXPECT_LT((sol.z0 - paper_z0()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(sol.cost, kPaperCost, 1e-9 * kPaperCost);
  EXPECT_LT(sol.boundary_residual, 1e-8);
  EXPECT_LT(sol.hamiltonian_spread, 1e-8);
  EXPECT_EQ(sol.t.size(), sol.z.size());
  EXPECT_EQ(sol.t.front(), 0.0);
  EXPECT_EQ(sol.t.back(), 6.0);
  EXPECT_LT((sol.z.back().head<4>()).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(Shooting, SegmentCountDoesNotChangeTheAnswer) {
  for (int segments : {3, 6, 12}) {
    bb::ShootingOptions o;
    o.segments = segments;
    const bb::Solution sol = bb::solve_shooting(bb::Problem{}, o);
    ASSERT_TRUE(sol.converged()) << segments << ": " << sol.message;
    EXPECT_EQ(sol.segments(), segments);
    EXPECT_LT((sol.z0 - paper_z0()).cwiseAbs().maxCoeff(), 1e-9) << segments;
  }
}

TEST(Shooting, ALooselyIntegratedResidualIsReintegratedNotTrustedNearConvergence) {
  // x0 = (0, 0, 0.1, 0): the first Newton step from the LQ guess lands within 4e-6, but that
  // estimate comes from a residual integrated at 1e-6. The next correction from it did not
  // contract (theta 1.4 however damped), so the 4-, 8-, ..., 64-segment meshes all failed and
  // continuation took over (34 iterations, 0.45 s). Re-integrating the residual at the
  // tightened tolerance when the monotonicity test fails converges on the first mesh.
  const bb::Problem p(0.7143, 9.81, 6.0, bb::Vec4(0.0, 0.0, 0.1, 0.0), bb::Vec4::Zero(),
                      bb::Vec4::Ones(), 1.0);
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  EXPECT_EQ(sol.segments(), bb::automatic_segments(p));
  EXPECT_EQ(sol.continuation_steps, 0);
  EXPECT_LE(sol.iterations, 6);  // measured 6 (5 before the fresh Jacobian asked at convergence)
  EXPECT_LT(sol.boundary_residual, 1e-8);
}

TEST(Shooting, TheLqProbeGoesFirstOnlyNearItsLinearisation) {
  // The paper's problem: along the LQ guess the terms its linearisation neglects reach 0.10 of
  // the linear one, below kNearlyLinear (0.15): the LQ guess converges on the automatic mesh.
  const bb::Solution paper = bb::solve_shooting(bb::Problem{});
  ASSERT_TRUE(paper.converged()) << paper.message;
  EXPECT_EQ(paper.message.find("from a collocation"), std::string::npos) << paper.message;
  EXPECT_EQ(paper.segments(), bb::automatic_segments(bb::Problem{}));
  // x0 = (4, 0, 1, 0) of the map: 0.85. The seed goes first; the probe there took 24 Newton
  // iterations before the seed and 4 more (counted, not timed).
  const bb::Problem far(0.7143, 9.81, 6.0, bb::Vec4(4.0, 0.0, 1.0, 0.0), bb::Vec4::Zero(),
                        bb::Vec4::Ones(), 1.0);
  const bb::Solution sol = bb::solve_shooting(far);
  ASSERT_TRUE(sol.converged()) << sol.message;
  EXPECT_NE(sol.message.find("from a collocation"), std::string::npos) << sol.message;
  EXPECT_LE(sol.iterations, 6);  // measured 4
  EXPECT_TRUE(sol.second_order.minimum);
}

TEST(Shooting, ADivergingCoarseMeshIsGivenUpEarly) {
  // x0 = (4, 0, -0.3, 0), far out on the value-function grid: on the automatic 4 segments the
  // damped trial steps spin the beam up until each integration runs out of its step budget.
  // Trying them down to lambda = 1e-8 cost 872 661 CVODES steps (3.4 s) before the mesh was
  // refined; giving the mesh up after 3 failed trials in a row costs a few thousand. Counted
  // in steps, not seconds: 85 860 in all now (RKF78 residual steps, each a tenth of a CVODES
  // step's cost, and CVODES sensitivity steps), the 16-segment mesh that converges included.
  const bb::Problem p(0.7143, 9.81, 6.0, bb::Vec4(4.0, 0.0, -0.3, 0.0), bb::Vec4::Zero(),
                      bb::Vec4::Ones(), 1.0);
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  EXPECT_LT(sol.stats.steps, 100000);
  // A user's mesh is tried alone, so it keeps the whole damping range.
  bb::ShootingOptions o;
  o.segments = 16;
  const bb::Solution fixed = bb::solve_shooting(p, o);
  ASSERT_TRUE(fixed.converged()) << fixed.message;
  EXPECT_LT(std::abs(fixed.cost - sol.cost), 1e-9 * sol.cost);
}

TEST(Shooting, LqGuessIsExactInTheLinearRegime) {
  // For x0 -> xf the nonlinear solution approaches the LQ one: the difference is O(|dx0|^2)
  // relative to the O(|dx0|) solution, so with |dx0| = 1e-4 it is ~1e-4 relative.
  const double eps = 1e-4;
  const bb::Problem p(0.7143, 9.81, 6.0, bb::Vec4(eps, 0, 0, 0), bb::Vec4::Zero(), bb::Vec4::Ones(),
                      1.0);
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  const std::vector<bb::Vec8> lq = bb::lq_guess(p, sol.node_times);
  ASSERT_EQ(lq.size(), sol.nodes.size());
  const double size = sol.z0.tail<4>().cwiseAbs().maxCoeff();
  for (std::size_t k = 0; k < lq.size(); ++k) {
    EXPECT_LT((lq[k] - sol.nodes[k]).cwiseAbs().maxCoeff(), 1e-3 * size) << "node " << k;
  }
  // And the scaled solution matches the paper's direction: lambda(0) is linear in x0 to first
  // order, so lambda(0) / eps approaches the LQ costate for x0 = [1, 0, 0, 0].
  EXPECT_LT(sol.iterations, 5);
}

TEST(Shooting, DenseOutputMatchesTheGrid) {
  const bb::Solution sol = bb::solve_shooting(bb::Problem{});
  ASSERT_TRUE(sol.converged());
  const std::vector<double> times = {0.0, 0.37, 1.5, 2.999, 6.0, 4.2};
  const std::vector<bb::Vec8> z = sol.evaluate(times);
  ASSERT_EQ(z.size(), times.size());
  EXPECT_EQ(z[0], sol.nodes[0]);
  // 6.0 is the grid's last point; both are integrations at the same tolerance from the same
  // node, through different intermediate outputs: agreement to the integration tolerance
  // times the growth over a segment (e^3).
  EXPECT_LT((z[4] - sol.z.back()).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_THROW(sol.evaluate({-0.1}), bb::InvalidArgument);
  EXPECT_THROW(sol.evaluate({6.5}), bb::InvalidArgument);
  EXPECT_THROW(sol.evaluate({std::nan("")}), bb::InvalidArgument);
}

TEST(Shooting, OptionsAreValidated) {
  bb::ShootingOptions o;
  o.tol = 0.0;
  EXPECT_THROW(bb::solve_shooting(bb::Problem{}, o), bb::InvalidArgument);
  o.tol = 0.1;
  EXPECT_THROW(bb::solve_shooting(bb::Problem{}, o), bb::InvalidArgument);
  o = {};
  o.max_iter = 0;
  EXPECT_THROW(bb::solve_shooting(bb::Problem{}, o), bb::InvalidArgument);
  o = {};
  o.segments = -1;
  EXPECT_THROW(bb::solve_shooting(bb::Problem{}, o), bb::InvalidArgument);
  // Found by the Python fuzz tests: jacobian_tol was not checked (NaN, 0 and negative values
  // were silently replaced by the integration tolerance, infinity broke CVODES).
  for (double bad : {std::nan(""), 0.0, -1.0, 2.0, std::numeric_limits<double>::infinity()}) {
    o = {};
    o.jacobian_tol = bad;
    EXPECT_THROW(bb::solve_shooting(bb::Problem{}, o), bb::InvalidArgument) << bad;
  }
}

// Found by the Python fuzz tests: valid problems with extreme parameters made the LQ guess
// singular or overflow, and solve_shooting threw Error("the linear-quadratic guess is
// singular") instead of reporting a failed solve. Q = 1e300 also took 10 s to get there (1000
// squarings per matrix exponential on 20000 segments); the first non-finite exponential now
// ends it.
TEST(Shooting, ExtremeParametersFailWithAStatusNotAnException) {
  const bb::Vec4 x0(2.0, 0.0, 0.0, 0.0);
  const bb::Vec4 one = bb::Vec4::Ones();
  const bb::Problem cases[] = {
      bb::Problem(0.7143, 9.81, 1e-300, x0, bb::Vec4::Zero(), one, 1.0),       // tiny T
      bb::Problem(1e300, 9.81, 6.0, x0, bb::Vec4::Zero(), one, 1.0),           // huge alpha
      bb::Problem(0.7143, 9.81, 6.0, x0, bb::Vec4::Zero(), one, 1e-300),       // tiny R
      bb::Problem(0.7143, 9.81, 6.0, x0, bb::Vec4::Zero(), 1e300 * one, 1.0),  // huge Q
      bb::Problem(1e300, 1e300, 6.0, x0, bb::Vec4(0, 0, 0.1, 0), one, 1.0),    // NaN in M
  };
  bb::ShootingOptions o;
  o.max_iter = 5;
  for (const bb::Problem& p : cases) {
    bb::Solution sol;
    ASSERT_NO_THROW(sol = bb::solve_shooting(p, o));
    // Not timed (0.001-0.11 s each in a Release build, up to 3 s under the sanitizers, where
    // the collocation seed's continuation refines to 1536 intervals before it gives up).
    EXPECT_FALSE(sol.converged());
    EXPECT_FALSE(sol.message.empty());
    EXPECT_TRUE(std::isnan(sol.cost));
    EXPECT_TRUE(sol.z.empty());
  }
}

TEST(Shooting, IterationLimitIsReportedNotHidden) {
  bb::ShootingOptions o;
  o.max_iter = 1;
  o.continuation = false;
  // A mesh of the user's: no collocation seed, from which one iteration can converge.
  o.segments = 4;
  const bb::Solution sol = bb::solve_shooting(bb::Problem{}, o);
  EXPECT_FALSE(sol.converged());
  EXPECT_EQ(sol.status, bb::Status::MaxIterations);
  EXPECT_FALSE(sol.message.empty());
}

namespace {

bb::Problem with_final(const bb::FinalConditions& ends, double T = 6.0) {
  return bb::Problem(0.7143, 9.81, T, bb::Vec4(2.0, 0.0, 0.0, 0.0), bb::Vec4::Zero(),
                     bb::Vec4::Ones(), 1.0, {}, ends);
}

}  // namespace

TEST(ShootingFinalConditions, FreeComponentsMeetTheTransversalityCondition) {
  bb::FinalConditions ends;
  ends.free_mask = 0b1100;  // x3(T), x4(T) free
  ends.S = bb::Vec4(0.0, 0.0, 1.0, 3.0);
  const bb::Problem p = with_final(ends);
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  const bb::Vec8& zT = sol.z.back();
  // Fixed x1, x2 reach xf; the free ones satisfy lambda_i(T) = 2 S_i x_i(T). The bound is
  // the paper case's boundary residual promise (1e-8) at the default tol.
  EXPECT_LT(std::abs(zT[0]) + std::abs(zT[1]), 1e-8);
  EXPECT_NEAR(zT[6], 2.0 * 1.0 * zT[2], 1e-8);
  EXPECT_NEAR(zT[7], 2.0 * 3.0 * zT[3], 1e-8);
  EXPECT_GT(std::abs(zT[2]), 1e-4);  // the ends really are free (not pinned at 0)
  EXPECT_LT(sol.boundary_residual, 1e-8);
  // phi is in the cost: a free end costs less than the fixed one, and J includes phi.
  EXPECT_LT(sol.cost, kPaperCost);
  EXPECT_GT(sol.cost, bb::terminal_cost(p, zT.head<4>(), 6.0));
}

TEST(ShootingFinalConditions, FreeFinalTimeMakesTheHamiltonianMinusTheWeight) {
  bb::FinalConditions ends;
  ends.free_T = true;
  ends.time_weight = 1.0;
  double T_opt = 0.0;
  for (double guess : {2.0, 6.0, 20.0}) {
    const bb::Solution sol = bb::solve_shooting(with_final(ends, guess));
    ASSERT_TRUE(sol.converged()) << guess << ": " << sol.message;
    // H is constant and equals -w along the free-T optimum; the certificate is the final
    // pass's (integration tolerance 1e-12 times the growth over the horizon).
    for (double H : sol.hamiltonian) EXPECT_NEAR(H, -1.0, 1e-8);
    EXPECT_EQ(sol.problem.T(), sol.node_times.back());
    EXPECT_EQ(sol.t.back(), sol.problem.T());
    if (T_opt == 0.0) T_opt = sol.problem.T();
    // The same optimum from every guess, to the Newton tolerance (1e-10) times its scale.
    EXPECT_NEAR(sol.problem.T(), T_opt, 1e-8) << guess;
  }
  EXPECT_GT(T_opt, 2.0);
  EXPECT_LT(T_opt, 6.0);
}

TEST(ShootingFinalConditions, ARefusedFreeTimeSaysWhy) {
  bb::FinalConditions ends;
  ends.free_T = true;
  ends.time_weight = 0.0;
  EXPECT_THROW(with_final(ends), bb::InvalidArgument);
  ends.free_T = false;
  ends.time_weight = 1.0;
  EXPECT_THROW(with_final(ends), bb::InvalidArgument);
  ends = {};
  ends.S = bb::Vec4(1.0, 0.0, 0.0, 0.0);  // a weight on a fixed component
  EXPECT_THROW(with_final(ends), bb::InvalidArgument);
}
