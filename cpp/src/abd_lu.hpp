/**
 * @file abd_lu.hpp
 * @brief LU with partial pivoting of an almost-block-diagonal matrix: the Newton matrix of the
 *        collocation globalisation (private to cpp/src).
 *
 * The matrix has 8 (N + 1) unknowns z_0..z_N and the rows
 *
 *     [ C                    ]   4 rows on z_0            (the initial conditions)
 *     [ A_0  B_0             ]   8 rows on z_0, z_1       (defect 0)
 *     [      A_1  B_1        ]   ...
 *     [           A_N-1 B_N-1]   8 rows on z_N-1, z_N     (defect N-1)
 *     [                 E    ]   4 rows on z_N            (the end conditions)
 *
 * Gaussian elimination with partial pivoting over z_k's columns only meets the rows that have
 * entries there: the 4 rows left over from eliminating z_(k-1) and defect k's 8. So it runs
 * as N dense eliminations of a 12 x 16 window (8 pivots each; the 4 rows left over carry to
 * z_(k+1)) and one 8 x 8 LU at the end: the same pivots LAPACK's banded LU (dgbtrf) would
 * take, since its candidate rows for a column are the same. On these fixed-size windows it is
 * several times faster than dgbtrf, whose unblocked path for a lower bandwidth below its
 * block size calls the BLAS once per column and row (docs/design-shooting.md, "The
 * globalisation").
 */
#ifndef BALLBEAM_SRC_ABD_LU_HPP
#define BALLBEAM_SRC_ABD_LU_HPP

#include <Eigen/Dense>

#include <array>
#include <cmath>
#include <cstddef>
#include <utility>
#include <vector>

#include "ballbeam/types.hpp"

namespace ballbeam {

class AbdLu {
 public:
  using Rows4 = Eigen::Matrix<double, 4, 8>;

  /// Factorise the matrix of `C`, the blocks A_k, B_k (k = 0..N-1) and `E`; false when it is
  /// singular (a zero pivot, or a non-finite entry).
  bool factorize(const Rows4& C, const std::vector<Mat8>& A, const std::vector<Mat8>& B,
                 const Rows4& E) {
    const std::size_t n = A.size();
    steps_.resize(n);
    Rows4 carry = C;
    for (std::size_t k = 0; k < n; ++k) {
      Step& s = steps_[k];
      Window w;
      w.topLeftCorner<4, 8>() = carry;
      w.topRightCorner<4, 8>().setZero();
      w.bottomLeftCorner<8, 8>() = A[k];
      w.bottomRightCorner<8, 8>() = B[k];
      if (!eliminate(w, s.pivot)) return false;
      s.lu = w.leftCols<8>();
      s.u12 = w.topRightCorner<8, 8>();
      carry = w.bottomRightCorner<4, 8>();
    }
    Mat8 last;
    last.topRows<4>() = carry;
    last.bottomRows<4>() = E;
    last_.compute(last);
    return std::isfinite(last_.rcond()) && last_.rcond() > 0.0;
  }

  /// A^-1 b, b in the rows' order above (4, then 8 per defect, then 4).
  Eigen::VectorXd solve(const Eigen::VectorXd& b) const {
    const std::size_t n = steps_.size();
    std::vector<Vec8> y(n);
    Eigen::Vector4d carry = b.head<4>();
    for (std::size_t k = 0; k < n; ++k) {
      const Step& s = steps_[k];
      Eigen::Matrix<double, 12, 1> w;
      w.head<4>() = carry;
      w.tail<8>() = b.segment<8>(4 + 8 * static_cast<Eigen::Index>(k));
      for (int j = 0; j < 8; ++j) std::swap(w[j], w[s.pivot[static_cast<std::size_t>(j)]]);
      y[k] = s.lu.topRows<8>().triangularView<Eigen::UnitLower>().solve(w.head<8>());
      carry = w.tail<4>() - s.lu.bottomRows<4>() * y[k];
    }
    Vec8 rhs;
    rhs.head<4>() = carry;
    rhs.tail<4>() = b.tail<4>();
    Eigen::VectorXd x(8 * static_cast<Eigen::Index>(n) + 8);
    Vec8 next = last_.solve(rhs);
    x.tail<8>() = next;
    for (std::size_t k = n; k-- > 0;) {
      const Step& s = steps_[k];
      next = s.lu.topRows<8>().triangularView<Eigen::Upper>().solve(y[k] - s.u12 * next);
      x.segment<8>(8 * static_cast<Eigen::Index>(k)) = next;
    }
    return x;
  }

 private:
  using Window = Eigen::Matrix<double, 12, 16>;
  struct Step {
    std::array<int, 8> pivot{};       ///< row swapped with row j before pivot j
    Eigen::Matrix<double, 12, 8> lu;  ///< unit lower L below the diagonal, U11 on and above
    Mat8 u12;                         ///< U's block on z_(k+1)
  };

  /// Eight steps of elimination with partial pivoting on w's first eight columns.
  static bool eliminate(Window& w, std::array<int, 8>& pivot) {
    return eliminate_steps(w, pivot, std::make_integer_sequence<int, 8>{});
  }
  template <int... J>
  static bool eliminate_steps(Window& w, std::array<int, 8>& pivot,
                              std::integer_sequence<int, J...> /*steps*/) {
    return (eliminate_step<J>(w, pivot) && ...);
  }

  /// Step J of the elimination, on fixed-size blocks: the window's sizes are known at compile
  /// time, so Eigen unrolls and vectorises the rank-one update (dynamic-size blocks of a
  /// fixed-size matrix were 10 % of `large_x0_weights`'s instructions, in the seed).
  template <int J>
  static bool eliminate_step(Window& w, std::array<int, 8>& pivot) {
    Eigen::Index p = 0;
    const double size = w.col(J).template tail<12 - J>().cwiseAbs().maxCoeff(&p);
    if (!(size > 0.0) || !std::isfinite(size)) return false;
    p += J;
    pivot[static_cast<std::size_t>(J)] = static_cast<int>(p);
    if (p != J) w.row(J).swap(w.row(p));
    w.col(J).template tail<11 - J>() /= w(J, J);
    w.template bottomRightCorner<11 - J, 15 - J>().noalias() -=
        w.col(J).template tail<11 - J>() * w.row(J).template tail<15 - J>();
    return true;
  }

  std::vector<Step> steps_;
  Eigen::PartialPivLU<Mat8> last_;
};

}  // namespace ballbeam

#endif  // BALLBEAM_SRC_ABD_LU_HPP
