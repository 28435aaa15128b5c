/**
 * @file arrays.hpp
 * @brief The conversions between the NumPy arrays of the bindings and the core's types: the
 *        arguments taken as Eigen references, the std::vector results returned as Eigen
 *        matrices (which pybind11's Eigen casters copy into new arrays).
 */
#ifndef BALLBEAM_BINDINGS_ARRAYS_HPP
#define BALLBEAM_BINDINGS_ARRAYS_HPP

#include <string>
#include <vector>

#include "ballbeam/error.hpp"
#include "ballbeam/types.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {

/// Rows of N numbers, an (n, N) array in Python.
template <int N>
using RowsOf = Eigen::Matrix<double, Eigen::Dynamic, N, Eigen::RowMajor>;

/// Fixed-size vectors as the rows of an (n, N) array.
template <int N>
RowsOf<N> stack(const std::vector<Eigen::Matrix<double, N, 1>>& rows) {
  RowsOf<N> out(static_cast<Eigen::Index>(rows.size()), N);
  for (std::size_t i = 0; i < rows.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = rows[i];
  return out;
}

/// Numbers as an (n,) array.
inline Eigen::VectorXd to_array(const std::vector<double>& v) {
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

/// An array of numbers as a std::vector.
inline std::vector<double> to_vector(const Eigen::Ref<const Eigen::VectorXd>& v) {
  return std::vector<double>(v.data(), v.data() + v.size());
}

/// `evaluate(times)` (a dense output) at the times of `t`, without the GIL, as (len(t), 8).
template <class Evaluate>
RowsOf<8> without_gil(const Eigen::Ref<const Eigen::VectorXd>& t, Evaluate&& evaluate) {
  const std::vector<double> times = to_vector(t);
  std::vector<Vec8> z;
  {
    py::gil_scoped_release release;
    z = evaluate(times);
  }
  return stack(z);
}

/// A read-only array over memory that `owner`, the Python object holding it, keeps alive as
/// long as the array lives (no copy). Element (r, c) is at data[r * strides[0] + c * strides[1]].
inline py::array view(const py::object& owner, const double* data, std::vector<py::ssize_t> shape,
                      std::vector<py::ssize_t> strides) {
  for (py::ssize_t& s : strides) s *= static_cast<py::ssize_t>(sizeof(double));
  py::array out(py::dtype::of<double>(), std::move(shape), std::move(strides), data, owner);
  out.attr("flags").attr("writeable") = false;
  return out;
}

inline py::array view(const py::object& owner, const std::vector<double>& v) {
  return view(owner, v.data(), {static_cast<py::ssize_t>(v.size())}, {1});
}

/// An array's shape as Python writes it: "(4,)", "(2, 8)".
inline std::string shape_of(const py::array& a) {
  std::string out = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    out += (i > 0 ? ", " : "") + std::to_string(a.shape(i));
  }
  return out + (a.ndim() == 1 ? ",)" : ")");
}

/// `value` as a new C-contiguous float64 array, refusing what numpy would convert by mistake:
/// text, booleans (alone or among numbers), ragged or non-numeric sequences, complex numbers;
/// the InvalidArgument is "<name> <rule>, got <repr(value)>".
py::array_t<double> real_array(const py::handle& value, const std::string& name,
                               const std::string& rule);

/// A state-sized argument; `name` goes into the message of the InvalidArgument otherwise.
inline Vec4 to_vec4(const Eigen::Ref<const Eigen::VectorXd>& v, const char* name) {
  if (v.size() != 4) {
    throw InvalidArgument(std::string(name) + " must have 4 finite entries, got " +
                          std::to_string(v.size()));
  }
  return Vec4(v);
}

}  // namespace ballbeam::bindings

#endif  // BALLBEAM_BINDINGS_ARRAYS_HPP
