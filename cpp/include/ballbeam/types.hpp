/**
 * @file types.hpp
 * @brief Fixed-size Eigen types for the 4-dimensional state and the 8-dimensional
 *        state/costate vector z = [x, lambda].
 */
#ifndef BALLBEAM_TYPES_HPP
#define BALLBEAM_TYPES_HPP

#include <Eigen/Dense>

namespace ballbeam {

using Vec4 = Eigen::Matrix<double, 4, 1>;
using Vec8 = Eigen::Matrix<double, 8, 1>;
using Mat4 = Eigen::Matrix<double, 4, 4>;
using Mat8 = Eigen::Matrix<double, 8, 8>;

}  // namespace ballbeam

#endif  // BALLBEAM_TYPES_HPP
