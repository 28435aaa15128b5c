// The hybrid method: coarse collocation seeding multiple shooting.
#include <gtest/gtest.h>

#include <algorithm>

#include "ballbeam/error.hpp"
#include "ballbeam/hybrid.hpp"

#include "paper.hpp"

namespace bb = ballbeam;

TEST(Hybrid, ReproducesThePapersInitialCostate) {
  const bb::HybridResult res = bb::solve_hybrid(bb::Problem{});
  ASSERT_TRUE(res.collocation.converged()) << res.collocation.message;
  ASSERT_TRUE(res.solution.converged()) << res.solution.message;
  // As for shooting alone: the product's promise at tol 1e-10 (the paper's digits are good to
  // ~5e-12).
  EXPECT_LT((res.solution.z0 - paper_z0()).cwiseAbs().maxCoeff(), 1e-9);
  // The polish started from the collocation's nodes, not from the LQ guess.
  EXPECT_EQ(res.solution.message.find("then shooting from the LQ guess"), std::string::npos)
      << res.solution.message;
}

TEST(Hybrid, ConvergesWhereTheLqGuessCannotBeIntegrated) {
  // Far initial state with heavy weights over a long horizon: the LQ guess spins the beam ever
  // faster and cannot be integrated for more than 0.22 s, so plain shooting needs a 732-segment
  // mesh; collocation's guess lets shooting converge on its automatic mesh.
  const bb::Problem p(0.7143, 9.81, 20.0, bb::Vec4(-3.0, 0.5, 0.3, -0.5), bb::Vec4::Zero(),
                      bb::Vec4(10.0, 1.0, 10.0, 1.0), 0.1);
  const bb::HybridResult res = bb::solve_hybrid(p);
  ASSERT_TRUE(res.collocation.converged()) << res.collocation.message;
  ASSERT_TRUE(res.solution.converged()) << res.solution.message;
  EXPECT_EQ(res.solution.message.find("then shooting from the LQ guess"), std::string::npos)
      << res.solution.message;
  const bb::Solution direct = bb::solve_shooting(p);
  ASSERT_TRUE(direct.converged());
  // Two converged shooting solves of the same problem at tol 1e-10 (relative to max(|z|, 1),
  // with costates in the thousands here): they agree to the tolerance times that scale.
  const double scale = std::max(1.0, direct.z0.cwiseAbs().maxCoeff());
  EXPECT_LT((res.solution.z0 - direct.z0).cwiseAbs().maxCoeff(), 1e-8 * scale);
}

TEST(Hybrid, InvalidOptionsThrow) {
  bb::ShootingOptions s;
  s.tol = -1.0;
  EXPECT_THROW(bb::solve_hybrid(bb::Problem{}, s), bb::InvalidArgument);
}

// Found by the Python fuzz tests: limits in the collocation options shaped the coarse step
// only, and the polished shooting answer (unconstrained) broke them without a word. The
// limits are now the problem's, and the hybrid and shooting refuse them alike.
TEST(Hybrid, LimitsAreRefused) {
  const bb::Problem paper;
  const auto with = [&](const bb::Limits& limits) {
    return bb::Problem(paper.alpha(), paper.beta(), paper.T(), paper.x0(), paper.xf(), paper.Q(),
                       paper.R(), limits);
  };
  bb::Limits l;
  l.umax = 1.0;
  EXPECT_THROW(bb::solve_hybrid(with(l)), bb::InvalidArgument);
  EXPECT_THROW(bb::solve_shooting(with(l)), bb::InvalidArgument);
  l = {};
  l.r_max = 5.0;
  try {
    bb::solve_hybrid(with(l));
    ADD_FAILURE() << "r_max accepted";
  } catch (const bb::InvalidArgument& e) {
    EXPECT_EQ(std::string(e.what()),
              "method 'hybrid' does not model state limits theta_max/r_max; use "
              "method='collocation'");
  }
}
