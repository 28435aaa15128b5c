/**
 * @file error.hpp
 * @brief The project's exception types.
 *
 * Exceptions are for misuse (invalid input) and for failures of the libraries we call
 * (a SUNDIALS call that returns an error flag outside the integration itself). Algorithmic
 * outcomes of a solve (no convergence, an integration that fails) are not exceptions: they are
 * reported through Status in the result (see status.hpp).
 */
#ifndef BALLBEAM_ERROR_HPP
#define BALLBEAM_ERROR_HPP

#include <stdexcept>
#include <string>

namespace ballbeam {

/// A user-supplied value is out of range; the message names the field and what is allowed.
class InvalidArgument : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A library call failed in a way that is not an algorithmic outcome of the solve.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A number as Python's repr writes it (the shortest form that reads back exactly: "0.1",
/// "1e-05", "20000.0", "nan", "-inf"), so the core's messages read as the Python face's.
std::string format_number(double v);

}  // namespace ballbeam

#endif  // BALLBEAM_ERROR_HPP
