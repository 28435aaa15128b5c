// The almost-block-diagonal LU (cpp/src/abd_lu.hpp) that factorises the Newton matrices of
// shooting and of the collocation seed: its solves against a dense LU of the same matrix,
// pivots taken from the rows carried between blocks, and singular matrices refused.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "abd_lu.hpp"

namespace bb = ballbeam;

namespace {

struct Abd {
  bb::AbdLu::Rows4 C, E;
  std::vector<bb::Mat8> A, B;

  /// The whole matrix, rows 4, 8 per block, 4; columns 8 per unknown z_0..z_N.
  Eigen::MatrixXd dense() const {
    const Eigen::Index n = static_cast<Eigen::Index>(A.size());
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(8 * n + 8, 8 * n + 8);
    M.block<4, 8>(0, 0) = C;
    for (Eigen::Index k = 0; k < n; ++k) {
      M.block<8, 8>(4 + 8 * k, 8 * k) = A[static_cast<std::size_t>(k)];
      M.block<8, 8>(4 + 8 * k, 8 * k + 8) = B[static_cast<std::size_t>(k)];
    }
    M.block<4, 8>(8 * n + 4, 8 * n) = E;
    return M;
  }
};

Eigen::MatrixXd uniform(std::mt19937& rng, int rows, int cols) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd M(rows, cols);
  for (int j = 0; j < cols; ++j) {
    for (int i = 0; i < rows; ++i) M(i, j) = u(rng);
  }
  return M;
}

Abd random_abd(std::mt19937& rng, int blocks) {
  Abd m;
  m.C = uniform(rng, 4, 8);
  m.E = uniform(rng, 4, 8);
  for (int k = 0; k < blocks; ++k) {
    m.A.push_back(uniform(rng, 8, 8));
    m.B.push_back(uniform(rng, 8, 8));
  }
  return m;
}

/// ||M x - b|| / (||M|| ||x|| + ||b||): of the order of n times the rounding unit for a
/// backward-stable elimination, whatever M's condition.
double backward_error(const Eigen::MatrixXd& M, const Eigen::VectorXd& x,
                      const Eigen::VectorXd& b) {
  return (M * x - b).norm() / (M.norm() * x.norm() + b.norm());
}

}  // namespace

TEST(AbdLu, SolvesAsADenseLuOfTheSameMatrix) {
  std::mt19937 rng(24);
  for (const int blocks : {1, 2, 7, 40}) {
    const Abd m = random_abd(rng, blocks);
    bb::AbdLu lu;
    ASSERT_TRUE(lu.factorize(m.C, m.A, m.B, m.E)) << blocks;
    const Eigen::MatrixXd M = m.dense();
    const Eigen::VectorXd b = uniform(rng, static_cast<int>(M.rows()), 1);
    const Eigen::VectorXd x = lu.solve(b);
    // 1e-14: about 100 rounding units, the dense LU's own backward error on these sizes.
    EXPECT_LT(backward_error(M, x, b), 1e-14) << blocks;
    const Eigen::VectorXd reference = M.fullPivLu().solve(b);
    const double cond = 1.0 / M.fullPivLu().rcond();
    // Forward error: condition times the backward error's bound.
    EXPECT_LT((x - reference).norm(), cond * 1e-14 * reference.norm()) << blocks;
  }
}

TEST(AbdLu, PivotsOnTheRowsCarriedFromTheBlockBefore) {
  // Defect rows with nothing in z_k's first columns: those pivots must come from the four
  // rows left over from eliminating z_(k-1) (and, in the first block, from C).
  std::mt19937 rng(7);
  Abd m = random_abd(rng, 5);
  for (bb::Mat8& A : m.A) A.leftCols<3>().setZero();
  bb::AbdLu lu;
  ASSERT_TRUE(lu.factorize(m.C, m.A, m.B, m.E));
  const Eigen::MatrixXd M = m.dense();
  const Eigen::VectorXd b = uniform(rng, static_cast<int>(M.rows()), 1);
  EXPECT_LT(backward_error(M, lu.solve(b), b), 1e-14);
}

TEST(AbdLu, RefusesASingularMatrix) {
  std::mt19937 rng(3);
  Abd m = random_abd(rng, 4);
  // z_2's first column vanishes: defect 1's B and defect 2's A.
  m.B[1].col(0).setZero();
  m.A[2].col(0).setZero();
  bb::AbdLu lu;
  EXPECT_FALSE(lu.factorize(m.C, m.A, m.B, m.E));
  // The end conditions repeat the carried rows' span: the last 8 x 8 block is singular.
  Abd last = random_abd(rng, 1);
  last.E.setZero();
  EXPECT_FALSE(lu.factorize(last.C, last.A, last.B, last.E));
}
