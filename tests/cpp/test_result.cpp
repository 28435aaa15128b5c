// One result type for every method: the same fields mean the same, each method's own
// diagnostics are there and the others' absent, and the dense output is the method's.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/result.hpp"
#include "ballbeam/shooting.hpp"

#include "paper.hpp"

namespace bb = ballbeam;

namespace {

/// The Result's common fields: one row of the trajectory per grid point, z(0) on the grid.
void expect_consistent(const bb::Result& r) {
  ASSERT_TRUE(r.converged()) << r.message;
  ASSERT_GE(r.t.size(), 2u);
  EXPECT_EQ(r.z.size(), r.t.size());
  EXPECT_EQ(r.u.size(), r.t.size());
  EXPECT_EQ(r.hamiltonian.size(), r.t.size());
  EXPECT_EQ(r.t.front(), 0.0);
  EXPECT_EQ(r.t.back(), r.problem.T());
  EXPECT_EQ(r.z.front(), r.z0);
  EXPECT_NO_THROW(r.check());
}

}  // namespace

TEST(Result, OfShootingHasNewtonsDiagnosticsOnly) {
  const bb::Solution solved = bb::solve_shooting(bb::Problem{});
  const bb::Result r = bb::make_result(solved);
  expect_consistent(r);
  EXPECT_EQ(r.method, bb::Method::Shooting);
  ASSERT_TRUE(r.shooting.has_value());
  EXPECT_FALSE(r.collocation.has_value());
  EXPECT_EQ(r.iterations(), solved.iterations);
  EXPECT_EQ(r.z0, solved.z0);
  EXPECT_EQ(r.t, solved.t);
  // The trajectory moved into the common fields; the nodes stay for the dense output.
  EXPECT_TRUE(r.shooting->t.empty());
  EXPECT_EQ(r.shooting->nodes.size(), solved.nodes.size());
  for (std::size_t i = 0; i < r.t.size(); ++i) {
    EXPECT_EQ(r.u[i], -solved.z[i][7] / (2.0 * solved.problem.R()));  // u = -lambda4 / (2R)
  }
  const std::vector<double> times{0.0, 1.234, 6.0};
  const std::vector<bb::Vec8> dense = r.evaluate(times), direct = solved.evaluate(times);
  for (std::size_t i = 0; i < times.size(); ++i) EXPECT_EQ(dense[i], direct[i]);
}

TEST(Result, OfCollocationHasIpoptsDiagnosticsAndItsHamiltonian) {
  bb::CollocationOptions options;
  options.intervals = 60;
  const bb::Problem problem;
  const bb::CollocationResult solved = bb::solve_collocation(problem, options);
  const bb::Result r = bb::make_result(solved, problem);
  expect_consistent(r);
  EXPECT_EQ(r.method, bb::Method::Collocation);
  EXPECT_FALSE(r.shooting.has_value());
  ASSERT_TRUE(r.collocation.has_value());
  EXPECT_EQ(r.iterations(), solved.ipopt_iterations);
  EXPECT_EQ(r.t, solved.t);
  double spread = 0.0;
  for (std::size_t k = 0; k < r.t.size(); ++k) {
    EXPECT_EQ(r.z[k].head<4>(), solved.x[k]);
    EXPECT_EQ(r.z[k].tail<4>(), solved.lambda[k]);
    EXPECT_EQ(r.hamiltonian[k], bb::hamiltonian(problem, r.z[k], solved.u[k]));
    spread = std::max(spread, std::abs(r.hamiltonian[k] - r.hamiltonian[0]));
  }
  EXPECT_EQ(r.hamiltonian_spread, spread);
  // Dense output is collocation's own, and refuses times outside [0, T] naming the range.
  const std::vector<double> times{0.0, 2.5, 6.0};
  const std::vector<bb::Vec8> dense = r.evaluate(times), direct = solved.evaluate(problem, times);
  for (std::size_t i = 0; i < times.size(); ++i) EXPECT_EQ(dense[i], direct[i]);
  EXPECT_THROW(r.evaluate({6.5}), bb::InvalidArgument);
  EXPECT_THROW(r.evaluate({std::nan("")}), bb::InvalidArgument);
}

TEST(Result, OfTheHybridHasBothAndShootingsAnswer) {
  const bb::Result r = bb::make_result(bb::solve_hybrid(bb::Problem{}));
  expect_consistent(r);
  EXPECT_EQ(r.method, bb::Method::Hybrid);
  ASSERT_TRUE(r.shooting.has_value());
  ASSERT_TRUE(r.collocation.has_value());
  EXPECT_EQ(r.iterations(), r.shooting->iterations);
  // The same tolerance as the shooting tests: the paper's digits are good to ~5e-12.
  EXPECT_LT((r.z0 - paper_z0()).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Result, OfAFailedSolveHasNoTrajectoryAndNanNumbers) {
  bb::ShootingOptions options;
  options.max_iter = 1;
  options.continuation = false;
  // A mesh of the user's: no collocation seed, from which one iteration can converge.
  options.segments = 4;
  const bb::Result r = bb::make_result(bb::solve_shooting(bb::Problem{}, options));
  EXPECT_FALSE(r.converged());
  EXPECT_TRUE(r.t.empty() && r.z.empty() && r.u.empty() && r.hamiltonian.empty());
  EXPECT_TRUE(std::isnan(r.cost) && std::isnan(r.hamiltonian_spread) && std::isnan(r.z0[4]));
  EXPECT_THROW(r.evaluate({1.0}), bb::InvalidArgument);
}

TEST(Result, CheckRefusesInconsistentFields) {
  bb::Result r = bb::make_result(bb::solve_shooting(bb::Problem{}));
  r.u.pop_back();
  EXPECT_THROW(r.check(), bb::InvalidArgument);
  r = bb::make_result(bb::solve_shooting(bb::Problem{}));
  r.method = bb::Method::Collocation;  // has shooting's diagnostics, not collocation's
  EXPECT_THROW(r.check(), bb::InvalidArgument);
}

// A warm start from a result: its dense output at its own nodes, or at uniform ones when
// another count is asked for (or the guess is collocation's); x(0) is the new problem's.
TEST(Result, WarmStartNodesComeFromTheDenseOutput) {
  const bb::Result paper = bb::make_result(bb::solve_shooting(bb::Problem{}));
  const bb::Problem neighbour(0.7143, 9.81, 6.0, bb::Vec4(2.1, 0.0, 0.0, 0.0), bb::Vec4::Zero(),
                              bb::Vec4::Ones(), 1.0);
  std::vector<double> times = paper.shooting->node_times;
  times.pop_back();
  std::vector<bb::Vec8> expected = paper.evaluate(times);
  expected.front().head<4>() = neighbour.x0();
  EXPECT_EQ(bb::warm_start_nodes(paper, neighbour, 0), expected);
  EXPECT_EQ(bb::warm_start_nodes(paper, neighbour, paper.shooting->segments()), expected);

  const std::vector<bb::Vec8> other = bb::warm_start_nodes(paper, neighbour, 5);
  ASSERT_EQ(other.size(), 5u);
  EXPECT_EQ(other[3], paper.evaluate({3.0 * 6.0 / 5.0}).front());  // t_3 = 3 T / 5
  EXPECT_EQ(other.front().head<4>(), neighbour.x0());
}

TEST(Result, WarmStartRefusesAFailedOrForeignGuess) {
  const bb::Result paper = bb::make_result(bb::solve_shooting(bb::Problem{}));
  const bb::Problem shorter(0.7143, 9.81, 5.0, bb::Vec4(2.0, 0.0, 0.0, 0.0), bb::Vec4::Zero(),
                            bb::Vec4::Ones(), 1.0);
  EXPECT_THROW(bb::warm_start_nodes(paper, shorter, 0), bb::InvalidArgument);
  bb::ShootingOptions starved;
  starved.max_iter = 1;
  starved.continuation = false;
  starved.segments = 2;
  const bb::Result failed = bb::make_result(bb::solve_shooting(bb::Problem{}, starved));
  ASSERT_FALSE(failed.converged());
  EXPECT_THROW(bb::warm_start_nodes(failed, bb::Problem{}, 0), bb::InvalidArgument);
}
