// The collocation globalisation (bvp_collocation.hpp): its Jacobian against finite
// differences, its convergence from COLNEW's straight-line start where shooting's LQ guess
// cannot be integrated, and the shooting it seeds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "ballbeam/bvp_collocation.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/shooting.hpp"

#include "paper.hpp"

namespace bb = ballbeam;

namespace {

/// bench.py's `large_x0_weights` case (hard = the same with T = 20): from the LQ guess
/// shooting needed 47 damped Newton iterations on 55 segments, its guess integrable for
/// 0.22 s only.
bb::Problem large_x0_weights(double T) {
  return bb::Problem(0.7143, 9.81, T, bb::Vec4(-3.0, 0.5, 0.3, -0.5), bb::Vec4::Zero(),
                     bb::Vec4(10.0, 1.0, 10.0, 1.0), 0.1);
}

}  // namespace

TEST(BvpCollocation, JacobianMatchesFiniteDifferences) {
  // At a point off the solution (the straight line, perturbed), so every block is exercised.
  const bb::Problem p = large_x0_weights(6.0);
  const std::vector<double> t = bb::uniform_grid(p.T(), 7);
  std::vector<bb::Vec8> z = bb::straight_line_guess(p, t);
  for (std::size_t k = 0; k < z.size(); ++k) {
    for (int i = 0; i < 8; ++i) z[k][i] += 0.3 * std::sin(1.0 + 7.0 * k + 3.0 * i);
  }
  const Eigen::MatrixXd J = bb::bvp_jacobian(p, t, z);
  // Central differences: error ~ h^2 |F'''| plus rounding ~ eps / h; h = eps^(1/3) ~ 6e-6
  // balances them near 1e-10 relative; 1e-6 relative to the largest entry leaves margin.
  const double h = 6e-6;
  Eigen::MatrixXd fd(J.rows(), J.cols());
  for (Eigen::Index c = 0; c < J.cols(); ++c) {
    std::vector<bb::Vec8> up = z, down = z;
    up[static_cast<std::size_t>(c / 8)][c % 8] += h;
    down[static_cast<std::size_t>(c / 8)][c % 8] -= h;
    fd.col(c) = (bb::bvp_residual(p, t, up) - bb::bvp_residual(p, t, down)) / (2.0 * h);
  }
  EXPECT_LT((J - fd).cwiseAbs().maxCoeff(), 1e-6 * J.cwiseAbs().maxCoeff());
}

TEST(BvpCollocation, ConvergesFromTheStraightLineWhereTheLqGuessDiverges) {
  const bb::Problem p = large_x0_weights(6.0);
  const std::vector<double> t = bb::uniform_grid(p.T(), 25);
  const bb::BvpResult r = bb::solve_bvp_collocation(p, t, bb::straight_line_guess(p, t));
  ASSERT_TRUE(r.converged) << r.message;
  // Counted: 9 iterations measured; a regression of the damping shows as many more.
  EXPECT_LE(r.iterations, 15);
  EXPECT_LT(bb::bvp_residual(p, t, r.z).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_EQ(r.z.front().head<4>(), p.x0());
}

TEST(BvpCollocation, ApproachesThePapersSolutionAtFourthOrder) {
  // Hermite-Simpson is O(h^4): z(0)'s error against COLNEW's was 1.73e-5, 1.09e-6 and 6.79e-8
  // on 120, 240 and 480 intervals (ratios 15.9 and 16.0). Checked: the error on 480 and its
  // ratio to 240's, within 20% of 16.
  const bb::Problem p;
  double error[2] = {0.0, 0.0};
  for (int i = 0; i < 2; ++i) {
    const std::vector<double> t = bb::uniform_grid(p.T(), 240 * (i + 1) + 1);
    const bb::BvpResult r = bb::solve_bvp_collocation(p, t, bb::straight_line_guess(p, t));
    ASSERT_TRUE(r.converged) << r.message;
    error[i] = (r.z.front() - paper_z0()).cwiseAbs().maxCoeff();
  }
  EXPECT_LT(error[1], 1e-7);
  EXPECT_NEAR(error[0] / error[1], 16.0, 3.2);
}

TEST(BvpCollocation, SeedsShootingOnTheHardCasesInAFewIterations) {
  for (double T : {6.0, 20.0}) {
    const bb::Problem p = large_x0_weights(T);
    const bb::ShootingSeed seed = bb::collocation_seed(p, 3.0, 1.5, nullptr);
    ASSERT_TRUE(seed.ok) << seed.message;
    EXPECT_EQ(seed.node_times.size(), seed.nodes.size() + 1);
    EXPECT_EQ(seed.node_times.front(), 0.0);
    EXPECT_EQ(seed.node_times.back(), T);
    EXPECT_TRUE(std::is_sorted(seed.node_times.begin(), seed.node_times.end()));
    const bb::Solution sol = bb::solve_shooting(p);
    ASSERT_TRUE(sol.converged()) << sol.message;
    EXPECT_NE(sol.message.find("from a collocation"), std::string::npos) << sol.message;
    // Counted: 3 Newton iterations measured on both (47 and 46 from the LQ guess before).
    EXPECT_LE(sol.iterations, 6) << T;
    EXPECT_TRUE(sol.second_order.minimum);
  }
}

/// The paper's problem from x0 = (x1, 0, x3, 0): issue 24's map of far initial states.
bb::Problem paper_from(double x1, double x3) {
  return bb::Problem{}.with_x0(bb::Vec4(x1, 0.0, x3, 0.0));
}

TEST(BvpCollocation, ReachesAFarStateByContinuationInX0WhereTheStraightLineFails) {
  // x0 = (6, 0, -0.75, 0): the straight line fails on 12, 24 and 48 intervals; COLNEW converges
  // (tol 1e-8, 693 mesh points) to lambda(0) = (75001.0549, 91010.7185, -959390.442, -1536.467).
  const bb::Problem p = paper_from(6.0, -0.75);
  const bb::ShootingSeed seed = bb::collocation_seed(p, 3.0, 1.5, nullptr);
  ASSERT_TRUE(seed.ok) << seed.message;
  EXPECT_FALSE(seed.homotopy_failed);
  // Hermite-Simpson's graded solution is O(h^4) off: measured 2.7 % off COLNEW's lambda_3.
  EXPECT_NEAR(seed.nodes[0][6], -959390.442, 0.1 * 959390.442);
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  EXPECT_TRUE(sol.second_order.minimum);
  // Newton from that seed is given up once its corrections have grown tenfold (3 iterations,
  // where it took the 15 allowed before), then converges from the finer seed (12): measured 15.
  EXPECT_LE(sol.iterations, 20) << sol.message;
  // COLNEW's digits as printed (JSON of colnew_peer.py), relative to max(|z|, 1); ours agreed
  // to 1.3e-12 at tol 1e-10.
  const bb::Vec8 colnew = (bb::Vec8() << 6.0, 0.0, -0.75, 0.0, 75001.05490586167, 91010.71847512375,
                           -959390.4422355061, -1536.4671513759995)
                              .finished();
  const bb::Vec8 scale = colnew.cwiseAbs().cwiseMax(1.0);
  EXPECT_LT(((sol.z0 - colnew).array().abs() / scale.array()).maxCoeff(), 1e-9);
}

TEST(BvpCollocation, RefinesACoarseSolutionTooFarFromTheAnswerToPlaceTheGradedMesh) {
  // Box 6 of tools/bench_broad.py: the coarse solution on 168 intervals has costates 4x too
  // large, the mesh graded by its growth (1972 intervals) defeats Newton, and shooting then took
  // 93 damped iterations on 1054 segments from the LQ guess. Refined to 672 intervals the growth
  // settles (Phi(T) 1972, 924, 858) and the graded mesh of 859 intervals converges.
  const bb::Problem paper;
  const bb::Problem p(paper.alpha(), paper.beta(), 20.72, bb::Vec4(-3.98, -0.81, 0.35, 0.65),
                      paper.xf(), bb::Vec4(35.4, 0.537, 0.586, 9.69), 0.0568);
  const bb::ShootingSeed seed = bb::collocation_seed(p, 3.0, 1.5, nullptr);
  ASSERT_TRUE(seed.ok) << seed.message;
  EXPECT_NE(seed.message.find("the coarse mesh refined"), std::string::npos) << seed.message;
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  EXPECT_TRUE(sol.second_order.minimum);
  EXPECT_LE(sol.iterations, 8);  // measured 5
  // COLNEW's z(0) at tol 1e-8 (colnew_peer.py, 641 mesh points), relative to max(|z|, 1).
  const bb::Vec8 colnew = (bb::Vec8() << -3.98, -0.81, 0.35, 0.65, -2146.3057279243303,
                           -2438.5748835425393, 15097.777738682606, 68.91868347072213)
                              .finished();
  const bb::Vec8 scale = colnew.cwiseAbs().cwiseMax(1.0);
  EXPECT_LT(((sol.z0 - colnew).array().abs() / scale.array()).maxCoeff(), 1e-9);
}

TEST(BvpCollocation, AFinerSeedStartsFromTheFirstSeedsCoarseSolution) {
  // x0 = (6, 0, -0.75, 0): the coarse stage (the continuation in x0, 279 of the first seed's 286
  // iterations) is not repeated for the finer seed, which is the same bit for bit.
  const bb::Problem p = paper_from(6.0, -0.75);
  const bb::ShootingSeed first = bb::collocation_seed(p, 3.0, 1.5, nullptr);
  ASSERT_TRUE(first.ok) << first.message;
  ASSERT_TRUE(first.coarse.converged);
  const bb::ShootingSeed reused = bb::collocation_seed(p, 3.0, 1.5, nullptr, 2, &first.coarse);
  const bb::ShootingSeed fresh = bb::collocation_seed(p, 3.0, 1.5, nullptr, 2);
  ASSERT_TRUE(reused.ok && fresh.ok) << reused.message << "; " << fresh.message;
  EXPECT_EQ(reused.node_times, fresh.node_times);
  ASSERT_EQ(reused.nodes.size(), fresh.nodes.size());
  for (std::size_t k = 0; k < fresh.nodes.size(); ++k) EXPECT_EQ(reused.nodes[k], fresh.nodes[k]);
  EXPECT_LT(reused.iterations, fresh.iterations / 10);  // measured 7 against 286
}

TEST(BvpCollocation, AFarStateWithoutAPathFailsWithoutShootingsLaterStages) {
  // x0 = (6, 0, -1, 0): the continuation in x0 folds near s = 0.82 (COLNEW fails there too).
  const bb::Problem p = paper_from(6.0, -1.0);
  const bb::ShootingSeed seed = bb::collocation_seed(p, 3.0, 1.5, nullptr);
  EXPECT_FALSE(seed.ok);
  EXPECT_TRUE(seed.homotopy_failed) << seed.message;
  const bb::Solution sol = bb::solve_shooting(p);
  EXPECT_EQ(sol.status, bb::Status::ContinuationFailure) << sol.message;
  // Counted, not timed: no shooting continuation step, and only the LQ probe's iterations
  // (at most 20) before the seed; the finer meshes' 4 x 100 iterations are skipped.
  EXPECT_EQ(sol.continuation_steps, 0);
  EXPECT_LE(sol.iterations, 20);
}

TEST(BvpCollocation, RefusesAGuessThatDoesNotMatchTheMesh) {
  const bb::Problem p;
  const std::vector<double> t = bb::uniform_grid(p.T(), 5);
  EXPECT_THROW(bb::solve_bvp_collocation(p, t, std::vector<bb::Vec8>(3, bb::Vec8::Zero())),
               bb::InvalidArgument);
}
