#include <vector>

#include "arrays.hpp"
#include "ballbeam/collocation.hpp"
#include "ballbeam/hybrid.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/solution.hpp"
#include "interrupt.hpp"
#include "pickle_state.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {
namespace {

/// CollocationResult::evaluate without the GIL.
RowsOf<8> dense_output(const CollocationResult& r, const Problem& problem,
                       const Eigen::Ref<const Eigen::VectorXd>& t) {
  return without_gil(t,
                     [&](const std::vector<double>& times) { return r.evaluate(problem, times); });
}

void bind_collocation_options(py::module_& m) {
  const auto doc = [](const char* name) { return option_doc(OptionScope::Collocation, name); };
  py::class_<CollocationOptions>(m, "CollocationOptions",
                                 "Options of the Hermite-Simpson collocation solver (Ipopt).")
      .def(py::init<>())
      .def_readwrite("intervals", &CollocationOptions::intervals, doc("intervals"))
      .def_readwrite("tol", &CollocationOptions::tol, doc("tol"))
      .def_readwrite("max_iter", &CollocationOptions::max_iter, doc("max_iter"))
      .def_readwrite("print_level", &CollocationOptions::print_level, doc("print_level"))
      .def_readwrite("linear_solver", &CollocationOptions::linear_solver,
                     "Ipopt 'linear_solver' (e.g. 'mumps').")
      .def_readwrite("mesh_tol", &CollocationOptions::mesh_tol, doc("mesh_tol"))
      .def_readwrite("max_mesh_iterations", &CollocationOptions::max_mesh_iterations,
                     doc("max_mesh_iterations"))
      .def_readwrite("max_time", &CollocationOptions::max_time, doc("max_time"))
      .def_readwrite("cancel", &CollocationOptions::cancel,
                     "A CancelToken that stops the solve when set; None: none.")
      .def("validate", &CollocationOptions::validate,
           "Raise ValueError naming the first field that is out of range.");
}

void bind_collocation_result(py::module_& m) {
  py::class_<CollocationResult>(m, "CollocationResult",
                                "Result of solve_collocation; picklable, with every field "
                                "restored exactly.")
      .def_readonly("status", &CollocationResult::status)
      .def_readonly("message", &CollocationResult::message)
      .def_property_readonly("converged", &CollocationResult::converged)
      .def_readonly("ipopt_status", &CollocationResult::ipopt_status,
                    "Ipopt's ApplicationReturnStatus as an int.")
      .def_readonly("ipopt_status_name", &CollocationResult::ipopt_status_name)
      .def_readonly("ipopt_iterations", &CollocationResult::ipopt_iterations)
      .def_readonly("solve_time_s", &CollocationResult::solve_time_s)
      .def_readonly("intervals", &CollocationResult::intervals)
      .def_property_readonly(
          "t", [](const CollocationResult& r) { return to_array(r.t); }, "Mesh, shape (N+1,).")
      .def_property_readonly(
          "x", [](const CollocationResult& r) { return stack(r.x); },
          "State at the mesh points, shape (N+1, 4).")
      .def_property_readonly(
          "u", [](const CollocationResult& r) { return to_array(r.u); },
          "Control at the mesh points, shape (N+1,).")
      .def_property_readonly(
          "t_mid", [](const CollocationResult& r) { return to_array(r.t_mid); },
          "Interval midpoints, shape (N,).")
      .def_property_readonly(
          "x_mid", [](const CollocationResult& r) { return stack(r.x_mid); },
          "State at the midpoints, shape (N, 4).")
      .def_property_readonly(
          "u_mid", [](const CollocationResult& r) { return to_array(r.u_mid); },
          "Control at the midpoints, shape (N,).")
      .def_property_readonly(
          "lambda_", [](const CollocationResult& r) { return stack(r.lambda); },
          "Costate estimates at the mesh points, shape (N+1, 4) (alias of 'lambda').")
      .def_readonly("cost", &CollocationResult::cost,
                    "J = phi(x(T), T) + the integral of L by Simpson's rule.")
      .def_readonly("max_defect", &CollocationResult::max_defect,
                    "Largest |.| of the collocation defects and boundary conditions.")
      .def_readonly("mesh_iterations", &CollocationResult::mesh_iterations)
      .def_readonly("error_estimate", &CollocationResult::error_estimate,
                    "Largest per-interval error estimate on the final mesh.")
      .def_property_readonly(
          "interval_error", [](const CollocationResult& r) { return to_array(r.interval_error); },
          "Error estimate eta_k per interval of the final mesh, shape (N,).")
      .def_property_readonly(
          "mesh_history",
          [](const CollocationResult& r) {
            py::list history;
            for (const MeshIteration& it : r.mesh_history) {
              py::dict d;
              d["intervals"] = it.intervals;
              d["error_estimate"] = it.error_estimate;
              d["cost"] = it.cost;
              d["ipopt_iterations"] = it.ipopt_iterations;
              history.append(d);
            }
            return history;
          },
          "Every solve of the mesh refinement, starting mesh first: a list of dicts with "
          "intervals, error_estimate, cost, ipopt_iterations.")
      .def_property_readonly(
          "z0", [](const CollocationResult& r) { return Eigen::VectorXd(r.z0); },
          "[x(0), lambda(0)], shape (8,).")
      .def_readonly("T_opt", &CollocationResult::T_opt,
                    "The final time t[-1]: the optimal T when the problem's T is free, else "
                    "the problem's T; NaN for a free T without an answer.")
      .def("evaluate", &dense_output, py::arg("problem"), py::arg("t"), R"doc(
Dense output z(t) = [x(t), lambda(t)], shape (len(t), 8), for times in [t[0], t[-1]].

The state is the cubic Hermite interpolant of the mesh states with slopes f(x_k, u_k) (the
scheme's own cubic, fourth order), the costate the linear interpolant of the mesh estimates
(second order). ``problem`` is the problem that was solved. Raises ValueError for a time
outside the mesh or a result without a trajectory.
)doc")
      .def(py::pickle(&pickle_state<CollocationResult>, &from_pickle_state<CollocationResult>));
}

}  // namespace

void bind_collocation(py::module_& m) {
  bind_collocation_options(m);
  bind_collocation_result(m);

  m.def(
      "solve_collocation",
      [](const Problem& problem, const CollocationOptions& options) {
        return run_interruptibly(options, [&problem](const CollocationOptions& o) {
          return solve_collocation(problem, o);
        });
      },
      py::arg("problem"), py::arg("options"),
      R"doc(
Solve the problem by Hermite-Simpson collocation and Ipopt.

Returns a CollocationResult whose ``status`` says whether Ipopt converged (``infeasible``
when the bounds cannot be met, ``time_limit`` when ``options.max_time`` ran out,
``interrupted`` when ``options.cancel`` was set). Raises ValueError for invalid options.
Runs without the GIL; on the main thread Ctrl-C stops it at the next Ipopt iteration and
raises KeyboardInterrupt.
)doc");
  m.def("automatic_intervals", &automatic_intervals, py::arg("problem"),
        "Mesh intervals chosen when CollocationOptions.intervals is 0.");

  py::class_<HybridResult>(m, "HybridResult",
                           "Result of solve_hybrid; picklable, with every field restored "
                           "exactly.")
      .def_readonly("solution", &HybridResult::solution,
                    "The polished shooting solution (a ShootingResult; its status is final).")
      .def_readonly("collocation", &HybridResult::collocation,
                    "The coarse collocation solve that seeded it (a CollocationResult).")
      .def(py::pickle(&pickle_state<HybridResult>, &from_pickle_state<HybridResult>));

  m.def(
      "solve_hybrid",
      [](const Problem& problem, const ShootingOptions& shooting,
         const CollocationOptions& collocation) {
        return run_interruptibly(shooting, [&](const ShootingOptions& o) {
          return solve_hybrid(problem, o, collocation);
        });
      },
      py::arg("problem"), py::arg("shooting_options"), py::arg("collocation_options"),
      R"doc(
Solve by coarse collocation, then multiple shooting from its states and costates.

Returns a HybridResult; ``solution.status`` is the final outcome. ``shooting_options``'
``max_time`` and ``cancel`` bound the whole call (those of ``collocation_options`` are
ignored). Ctrl-C on the main thread raises KeyboardInterrupt, as for the other solvers.
)doc");
}

}  // namespace ballbeam::bindings
