// The Jacobi test (second_order.hpp) on the paper's minimum and on the far state where
// shooting converges to a saddle, and the search for the minimum that follows (solve.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ballbeam/error.hpp"
#include "ballbeam/second_order.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/solve.hpp"

namespace bb = ballbeam;

namespace {

/// The paper's problem from x0 = (-3, 0, -1, 0): shooting from the LQ guess on the automatic
/// mesh of 4 segments converged (in 48 iterations) to an extremal with J = 138.136, a saddle;
/// collocation, the hybrid and COLNEW find J = 18.5558527 (issue 24).
bb::Problem far_state() {
  return bb::Problem(0.7143, 9.81, 6.0, bb::Vec4(-3.0, 0.0, -1.0, 0.0), bb::Vec4::Zero(),
                     bb::Vec4::Ones(), 1.0);
}

/// A start on 4 segments near that saddle: its nodes to 3 digits (at t = 0, 1.5, 3, 4.5, from
/// the LQ guess's 48 iterations on the automatic mesh before the CVODES passes' first step was
/// set, after which that path went on to the minimum). A user's start takes no seed.
bb::ShootingOptions near_saddle() {
  bb::ShootingOptions o;
  o.initial_nodes = {
      (bb::Vec8() << -3.0, 0.0, -1.0, 0.0, 47.2, 45.7, -105.0, -33.4).finished(),
      (bb::Vec8() << -0.78, 2.24, -0.299, 2.10, 3.97, 4.57, -3.63, 6.21).finished(),
      (bb::Vec8() << 0.678, -0.464, 0.140, -0.438, 0.723, -0.978, 3.13, -0.486).finished(),
      (bb::Vec8() << 0.0207, -0.121, -0.0547, 0.0855, -0.101, 0.112, -1.07, -0.0944).finished()};
  return o;
}

}  // namespace

TEST(SecondOrder, ThePapersOptimumIsAMinimum) {
  const bb::Solution sol = bb::solve_shooting(bb::Problem{});
  ASSERT_TRUE(sol.converged()) << sol.message;
  EXPECT_TRUE(sol.second_order.checked);
  EXPECT_TRUE(sol.second_order.minimum) << sol.second_order.message;
  EXPECT_TRUE(sol.second_order.conjugate_times.empty());
  EXPECT_GT(sol.second_order.margin, bb::kJacobiFloor);
}

TEST(SecondOrder, TheScreenedTestAgreesWithTheTestAtItsTolerance) {
  const bb::Solution sol = bb::solve_shooting(bb::Problem{});
  ASSERT_TRUE(sol.converged()) << sol.message;
  // Decided by the screen at 1e-7 (the paper's margin is far above its floor of 1e-5).
  const bb::SecondOrderCheck screened = sol.second_order;
  const bb::SecondOrderCheck full =
      bb::check_second_order(sol.problem, sol.node_times, sol.nodes, sol.z.back(), 1e-11);
  ASSERT_TRUE(full.minimum) << full.message;
  EXPECT_GT(screened.margin, 1e-5);
  // The margins agreed to 2.2e-7 relative over the 150 benchmark problems; 1e-5 leaves a
  // factor of 45 while catching a test that integrates the wrong system.
  EXPECT_NEAR(screened.margin, full.margin, 1e-5 * full.margin);
}

TEST(SecondOrder, AMinimumBelowTheScreensFloorIsDecidedAtTheFullTolerance) {
  // x0 = (5, 0, -0.75, 0) of the 13 x 9 map: a minimum whose X_Q at t = 0 has its smallest
  // singular value at 2.8e-6, below the screen's floor (1e-5) and above kJacobiFloor. The
  // screen alone would report t = 0 as conjugate; the test at 1e-10 finds the minimum.
  const bb::Problem p(0.7143, 9.81, 6.0, bb::Vec4(5.0, 0.0, -0.75, 0.0), bb::Vec4::Zero(),
                      bb::Vec4::Ones(), 1.0);
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  EXPECT_TRUE(sol.second_order.minimum) << sol.second_order.message;
  EXPECT_LT(sol.second_order.margin, 1e-5);
  EXPECT_GT(sol.second_order.margin, bb::kJacobiFloor);
}

TEST(SecondOrder, ShootingsSaddleAtAFarStateIsRejectedWithItsConjugatePoints) {
  const bb::Solution sol = bb::solve_shooting(far_state(), near_saddle());
  ASSERT_EQ(sol.status, bb::Status::NotAMinimum) << sol.message;
  // The rejected extremal is kept on the raw solution; its J is the 138.1361496088
  // (10 digits; tol 1e-10 leaves J good to about 1e-9 relative).
  EXPECT_NEAR(sol.cost, 138.1361496088, 1e-7);
  ASSERT_TRUE(sol.second_order.checked);
  EXPECT_FALSE(sol.second_order.minimum);
  // Forward, det Phi_x,lambda(t, 0) has two zeros (t = 1.027, 2.999; the Python tests check
  // them): by the Morse index theorem, two points conjugate to T as well.
  ASSERT_EQ(sol.second_order.conjugate_times.size(), 2u);
  for (double t : sol.second_order.conjugate_times) {
    EXPECT_GT(t, 0.0);
    EXPECT_LT(t, 6.0);
  }
  EXPECT_NE(sol.message.find("not a minimum"), std::string::npos) << sol.message;
}

TEST(SecondOrder, AfterASaddleTheSolveReportsTheMinimumFromTheCollocationSeed) {
  const bb::Result r = bb::solve(far_state(), bb::Method::Shooting, near_saddle(), {});
  ASSERT_TRUE(r.converged()) << r.message;
  // Shooting from the collocation seed finds it (the hybrid would be the next resort).
  EXPECT_EQ(r.method, bb::Method::Shooting);
  // The issue gives J = 18.5558527 (collocation, the hybrid and COLNEW agree to its 9 digits).
  EXPECT_NEAR(r.cost, 18.5558527, 5e-8);
  ASSERT_TRUE(r.shooting.has_value());
  EXPECT_TRUE(r.shooting->second_order.minimum);
  EXPECT_NE(r.message.find("J = 138.136"), std::string::npos) << r.message;
  // With the automatic mesh the LQ guess's probe (20 iterations) gives way to the seed before
  // it reaches the saddle.
  const bb::Result direct = bb::solve(far_state(), bb::Method::Shooting, {}, {});
  ASSERT_TRUE(direct.converged()) << direct.message;
  EXPECT_NEAR(direct.cost, 18.5558527, 5e-8);
  EXPECT_TRUE(direct.shooting->second_order.minimum);
}

TEST(SecondOrder, ARejectedExtremalIsNotAnAnswerInAResult) {
  const bb::Result r = bb::make_result(bb::solve_shooting(far_state(), near_saddle()));
  EXPECT_EQ(r.status, bb::Status::NotAMinimum);
  EXPECT_TRUE(std::isnan(r.cost));
  EXPECT_TRUE(r.z.empty());
}

TEST(SecondOrder, RefusesNodesThatDoNotMatchTheirTimes) {
  const std::vector<bb::Vec8> nodes(2, bb::Vec8::Zero());
  EXPECT_THROW(bb::check_second_order(bb::Problem{}, {0.0, 6.0}, nodes, bb::Vec8::Zero()),
               bb::InvalidArgument);
}
