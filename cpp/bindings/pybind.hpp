/**
 * @file pybind.hpp
 * @brief The one place the bindings include pybind11 from, and the declarations of the
 *        per-concept binding functions that module.cpp calls.
 */
#ifndef BALLBEAM_BINDINGS_PYBIND_HPP
#define BALLBEAM_BINDINGS_PYBIND_HPP

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>

namespace py = pybind11;

namespace ballbeam {
enum class OptionScope;
struct IntegratorStats;
enum class Method;
}  // namespace ballbeam

namespace ballbeam::bindings {

/// The docstring of an options struct's member: its doc and rule from the option table.
const char* option_doc(OptionScope scope, const char* name);
void bind_options(py::module_& m);

void bind_problem(py::module_& m);
void bind_grid(py::module_& m);
void bind_shooting(py::module_& m);
void bind_collocation(py::module_& m);
void bind_simulate(py::module_& m);
/// The controllers of the literature (controllers.hpp); after bind_simulate (their Controller).
void bind_literature_controllers(py::module_& m);
void bind_result(py::module_& m);

/// The method named `name` ("shooting", ...); InvalidArgument (ValueError) otherwise.
Method method_of(const std::string& name);

/// The integrator's counters by name (a ShootingResult's and a Result's `stats`).
py::dict stats_dict(const IntegratorStats& s);
void bind_stop(py::module_& m);

}  // namespace ballbeam::bindings

#endif  // BALLBEAM_BINDINGS_PYBIND_HPP
