#include <string>
#include <utility>
#include <vector>

#include "arrays.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/simulate.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {
namespace {

std::vector<Vec4> to_gains(const Eigen::Ref<const Eigen::MatrixXd>& K) {
  if (K.size() > 0 && K.cols() != 4) {
    throw InvalidArgument("K must have shape (n, 4), got " + std::to_string(K.cols()) + " columns");
  }
  std::vector<Vec4> out(static_cast<std::size_t>(K.rows()));
  for (Eigen::Index i = 0; i < K.rows(); ++i) {
    out[static_cast<std::size_t>(i)] = K.row(i).transpose();
  }
  return out;
}

/// Run a Python callable u = f(t, x) as a controller with the GIL released around CVODES.
/// The callable is held by `f` on the caller's stack for the whole run; the C++ Controller
/// only borrows it, so no Python reference is copied or dropped without the GIL. A Python
/// exception becomes py::error_already_set inside the callback, which simulate() carries
/// across CVODES and rethrows; pybind11 then restores the original exception (type, value,
/// traceback) when it leaves the binding.
SimulationResult simulate_callable(const Problem& problem, const py::object& f,
                                   const SimulationOptions& options) {
  const py::handle borrowed = f;
  const Controller controller = [borrowed](double t, const Vec4& x) -> double {
    py::gil_scoped_acquire acquire;
    py::array_t<double> state(4, x.data());  // a copy: the callable may keep or modify it
    const py::object raw = borrowed(t, state);
    return py::float_(raw).cast<double>();  // float(raw): TypeError for a non-number
  };
  py::gil_scoped_release release;
  return simulate(problem, controller, options);
}

void bind_simulation_status(py::module_& m) {
  py::enum_<SimulationStatus> status(m, "SimulationStatus", "How a closed-loop simulation ended.");
  for (const auto& entry : kSimulationStatusNames) status.value(entry.name, entry.status);
}

void bind_simulation_options(py::module_& m) {
  py::class_<SimulationOptions>(m, "SimulationOptions", "Options of a closed-loop simulation.")
      .def(py::init<>())
      .def_readwrite("rtol", &SimulationOptions::rtol, "CVODES relative tolerance, in (0, 1).")
      .def_readwrite("atol", &SimulationOptions::atol, "CVODES absolute tolerance, > 0.")
      .def_readwrite("output_points", &SimulationOptions::output_points,
                     "Points of the uniform output grid; 0: automatic, automatic_output_points(T).")
      .def_readwrite("max_steps", &SimulationOptions::max_steps,
                     "Limit on the CVODES steps of the whole run.")
      .def_readwrite("divergence_bound", &SimulationOptions::divergence_bound,
                     "|x_i - xf_i| beyond this means the closed loop diverged.")
      .def_readwrite("umax", &SimulationOptions::umax,
                     "Saturation |u| <= umax of every controller; None for none.");
}

void bind_simulation_result(py::module_& m) {
  py::class_<SimulationResult>(m, "SimulationResult", "Result of simulate.")
      .def_readonly("status", &SimulationResult::status)
      .def_property_readonly("completed", &SimulationResult::completed,
                             "Whether the run reached T: status == SimulationStatus.completed.")
      .def_readonly("diverged_at", &SimulationResult::diverged_at)
      .def_readonly("message", &SimulationResult::message)
      .def_readonly("cost", &SimulationResult::cost)
      .def_readonly("terminal_error", &SimulationResult::terminal_error)
      .def_readonly("peak_u", &SimulationResult::peak_u)
      .def_readonly("peak_theta", &SimulationResult::peak_theta)
      .def_readonly("peak_r", &SimulationResult::peak_r)
      .def_readonly("steps", &SimulationResult::steps)
      .def_property_readonly(
          "t", [](const SimulationResult& r) { return to_array(r.t); }, "Output times, shape (n,).")
      .def_property_readonly(
          "x", [](const SimulationResult& r) { return stack(r.x); },
          "States at those times, shape (n, 4).")
      .def_property_readonly(
          "u", [](const SimulationResult& r) { return to_array(r.u); },
          "Saturated controls at those times, shape (n,).");
}

void bind_join_simulations(py::module_& m) {
  m.def("join_simulations", &join_simulations, py::arg("parts"), py::arg("starts"), R"doc(
Join the simulations of consecutive intervals into one result over their union.

Part k's times are offset by ``starts[k]`` and, for k > 0, its first point (the last point of
part k - 1) is dropped. ``cost`` and ``steps`` are the parts' sums; ``status``, ``message`` and
``terminal_error`` are the last part's, and ``diverged_at`` is the last part's offset by its
start. The peaks are those of the joined trajectory.

Parameters
----------
parts : list of SimulationResult
    The simulations, in order, each started from the state at which the one before ended;
    not empty.
starts : list of float
    The start time of each part, as many as parts.

Returns
-------
SimulationResult
    The joined result, as one simulation over the union would report it.

Raises
------
ValueError
    If ``parts`` is empty or ``starts`` has another length.
)doc");
}

void bind_controllers(py::module_& m) {
  py::class_<Controller>(m, "Controller", R"doc(
Opaque built-in control law u = k(t, x), made by linear_feedback, time_varying_feedback,
open_loop or open_loop_cubic; evaluated in C++ without the GIL.
)doc")
      .def(
          "__call__",
          [](const Controller& k, double t, const Eigen::Ref<const Eigen::VectorXd>& x) {
            return k(t, to_vec4(x, "x"));
          },
          py::arg("t"), py::arg("x"), "Evaluate the (unsaturated) control law.");

  m.def(
      "linear_feedback",
      [](const Eigen::Ref<const Eigen::VectorXd>& K, const Eigen::Ref<const Eigen::VectorXd>& xf) {
        return linear_feedback(to_vec4(K, "K"), to_vec4(xf, "xf"));
      },
      py::arg("K"), py::arg("xf"), "Constant-gain feedback u = -K . (x - xf).");
  m.def(
      "time_varying_feedback",
      [](const Eigen::Ref<const Eigen::VectorXd>& t, const Eigen::Ref<const Eigen::MatrixXd>& K,
         const Eigen::Ref<const Eigen::VectorXd>& xf) {
        return time_varying_feedback(to_vector(t), to_gains(K), to_vec4(xf, "xf"));
      },
      py::arg("t"), py::arg("K"), py::arg("xf"), R"doc(
Time-varying feedback u = -K(t) . (x - xf).

Parameters
----------
t : array_like, shape (n,)
    Strictly increasing times, n >= 2.
K : array_like, shape (n, 4)
    Gains at those times, linearly interpolated, held constant outside [t[0], t[-1]].
xf : array_like, shape (4,)
    Target state.
)doc");
  m.def(
      "open_loop",
      [](const Eigen::Ref<const Eigen::VectorXd>& t, const Eigen::Ref<const Eigen::VectorXd>& u) {
        return open_loop(to_vector(t), to_vector(u));
      },
      py::arg("t"), py::arg("u"), "Open-loop u(t), linearly interpolated in the table.");
  m.def(
      "open_loop_cubic",
      [](const Eigen::Ref<const Eigen::VectorXd>& t, const Eigen::Ref<const Eigen::VectorXd>& u,
         const Eigen::Ref<const Eigen::VectorXd>& dudt) {
        return open_loop_cubic(to_vector(t), to_vector(u), to_vector(dudt));
      },
      py::arg("t"), py::arg("u"), py::arg("dudt"),
      "Open-loop u(t) by cubic Hermite interpolation of u and du/dt in the table.");
}

}  // namespace

void bind_simulate(py::module_& m) {
  bind_simulation_status(m);
  bind_simulation_options(m);
  bind_simulation_result(m);
  bind_join_simulations(m);
  bind_controllers(m);

  m.def(
      "simulate",
      [](const Problem& problem, const py::object& controller, const SimulationOptions& options) {
        if (py::isinstance<Controller>(controller)) {
          const Controller& k = controller.cast<const Controller&>();
          py::gil_scoped_release release;
          return simulate(problem, k, options);
        }
        if (!PyCallable_Check(controller.ptr())) {
          throw py::type_error(
              "controller must be a _core.Controller or a callable "
              "u = f(t, x), got " +
              std::string(py::str(py::type::of(controller).attr("__name__"))));
        }
        return simulate_callable(problem, controller, options);
      },
      py::arg("problem"), py::arg("controller"),
      py::arg_v("options", SimulationOptions{}, "SimulationOptions()"),
      R"doc(
Simulate the nonlinear closed loop from problem.x0 over [0, T] with the problem's cost.

Parameters
----------
problem : Problem
    Model, weights, horizon, x0 and xf.
controller : Controller or callable
    A built-in law, or a Python callable ``u = f(t, x)`` (x a float array of shape (4,))
    returning a real number. The GIL is released during the run and re-acquired for each
    call of a Python callable.
options : SimulationOptions
    Tolerances, output grid, divergence bound and saturation.

Returns
-------
SimulationResult
    Early termination (divergence, non-finite control, CVODES failure) is reported in its
    ``status``, never raised.

Raises
------
Exception
    Whatever the Python callable raises, unchanged (with its traceback).
)doc");
}

}  // namespace ballbeam::bindings
