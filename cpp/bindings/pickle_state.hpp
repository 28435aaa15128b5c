/**
 * @file pickle_state.hpp
 * @brief Pickle support for Problem, Solution ("ShootingResult" in Python), CollocationResult,
 *        HybridResult and Result: states of named, versioned fields (see pickle_state.cpp).
 */
#ifndef BALLBEAM_BINDINGS_PICKLE_STATE_HPP
#define BALLBEAM_BINDINGS_PICKLE_STATE_HPP

#include "pybind.hpp"

namespace ballbeam::bindings {

/// The state of `value`, for `__getstate__`; a round trip rebuilds it bit for bit.
template <typename T>
py::dict pickle_state(const T& value);

/**
 * @brief Rebuild a value from a state of any format version this build reads (`__setstate__`).
 * @throws InvalidArgument (ValueError in Python) naming the field of a state that is not one.
 */
template <typename T>
T from_pickle_state(const py::object& state);

}  // namespace ballbeam::bindings

#endif  // BALLBEAM_BINDINGS_PICKLE_STATE_HPP
