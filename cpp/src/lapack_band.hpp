/**
 * @file lapack_band.hpp
 * @brief LAPACK's banded LU with partial pivoting (dgbtrf / dgbtrs) for the collocation
 *        globalisation's Newton matrix (private to cpp/src).
 *
 * The collocation's Jacobian is banded (lower bandwidth 11, upper 10 for Hermite-Simpson's
 * 8 x 16 blocks between the boundary rows). LAPACK is already linked (Ipopt and MUMPS need it);
 * its banded LU factorises the 928-unknown matrix of the `hard` case's graded mesh in 0.22 ms,
 * where Eigen's SparseLU took 0.52 ms (docs/design-shooting.md, "The globalisation").
 */
#ifndef BALLBEAM_SRC_LAPACK_BAND_HPP
#define BALLBEAM_SRC_LAPACK_BAND_HPP

#include <Eigen/Dense>

#include <cstddef>
#include <vector>

extern "C" {
void dgbtrf_(const int* m, const int* n, const int* kl, const int* ku, double* ab, const int* ldab,
             int* ipiv, int* info);
void dgbtrs_(const char* trans, const int* n, const int* kl, const int* ku, const int* nrhs,
             const double* ab, const int* ldab, const int* ipiv, double* b, const int* ldb,
             int* info, std::size_t trans_length);
}

namespace ballbeam {

/// A square banded matrix in LAPACK's band storage, and its LU factors once factorised.
class BandLu {
 public:
  BandLu(int n, int lower, int upper)
      : n_(n),
        kl_(lower),
        ku_(upper),
        ld_(2 * lower + upper + 1),
        ab_(static_cast<std::size_t>(ld_) * static_cast<std::size_t>(n)),
        pivots_(static_cast<std::size_t>(n)) {}

  /// Start a new matrix: every entry zero.
  void clear() { std::fill(ab_.begin(), ab_.end(), 0.0); }
  /// Entry (i, j), which must lie inside the band.
  double& at(int i, int j) {
    return ab_[static_cast<std::size_t>(j) * static_cast<std::size_t>(ld_) +
               static_cast<std::size_t>(kl_ + ku_ + i - j)];
  }
  /// LU with partial pivoting in place; false when the matrix is singular.
  bool factorize() {
    int info = 0;
    dgbtrf_(&n_, &n_, &kl_, &ku_, ab_.data(), &ld_, pivots_.data(), &info);
    return info == 0;
  }
  /// A^{-1} b with the factors.
  Eigen::VectorXd solve(const Eigen::VectorXd& b) const {
    Eigen::VectorXd x = b;
    int info = 0;
    const int one = 1;
    const char no_transpose = 'N';
    dgbtrs_(&no_transpose, &n_, &kl_, &ku_, &one, ab_.data(), &ld_, pivots_.data(), x.data(), &n_,
            &info, 1);
    return x;
  }

 private:
  int n_, kl_, ku_, ld_;
  std::vector<double> ab_;
  std::vector<int> pivots_;
};

}  // namespace ballbeam

#endif  // BALLBEAM_SRC_LAPACK_BAND_HPP
