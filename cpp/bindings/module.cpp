#include "ballbeam/error.hpp"
#include "pybind.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "C++ core of ballbeam-cpp: the ball-and-beam Hamiltonian system and its solvers.";
  m.attr("__version__") = BALLBEAM_VERSION;
  // InvalidArgument derives from std::invalid_argument, which pybind11 translates to
  // ValueError; Error gets its own Python type.
  py::register_exception<ballbeam::Error>(m, "BallBeamError", PyExc_RuntimeError);
  ballbeam::bindings::bind_options(m);
  ballbeam::bindings::bind_stop(m);  // CancelToken, used by the options
  ballbeam::bindings::bind_problem(m);
  ballbeam::bindings::bind_grid(m);
  ballbeam::bindings::bind_shooting(m);  // Status and ShootingResult, used by the next
  ballbeam::bindings::bind_collocation(m);
  ballbeam::bindings::bind_result(m);  // after the per-method results it is made from
  ballbeam::bindings::bind_simulate(m);
  ballbeam::bindings::bind_literature_controllers(m);  // returns the Controller bound above
}
