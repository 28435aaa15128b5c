#include <string>
#include <vector>

#include "arrays.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/second_order.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/solution.hpp"
#include "ballbeam/status.hpp"
#include "interrupt.hpp"
#include "pickle_state.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {
py::dict stats_dict(const IntegratorStats& s) {
  py::dict d;
  d["steps"] = s.steps;
  d["rhs_evals"] = s.rhs_evals;
  d["sens_rhs_evals"] = s.sens_rhs_evals;
  d["jac_evals"] = s.jac_evals;
  d["linear_setups"] = s.linear_setups;
  d["sens_nonlinear_iters"] = s.sens_nonlinear_iters;
  d["sens_nonlinear_fails"] = s.sens_nonlinear_fails;
  d["nonlinear_iters"] = s.nonlinear_iters;
  d["error_test_fails"] = s.error_test_fails;
  d["integrations"] = s.integrations;
  return d;
}

namespace {

void bind_enums(py::module_& m) {
  py::enum_<Status> status(m, "Status", "Algorithmic outcome of a solve.");
  for (const StatusName& entry : kStatusNames) status.value(entry.name, entry.status);

  py::enum_<Lmm>(m, "Lmm", "CVODES linear multistep family.")
      .value("adams", Lmm::Adams)
      .value("bdf", Lmm::Bdf);

  py::enum_<Corrector>(m, "Corrector", "CVODES corrector iteration.")
      .value("newton", Corrector::Newton)
      .value("fixed_point", Corrector::FixedPoint);
}

void bind_shooting_options(py::module_& m) {
  const auto doc = [](const char* name) { return option_doc(OptionScope::Shooting, name); };
  py::class_<ShootingOptions>(m, "ShootingOptions", "Options of the multiple-shooting solver.")
      .def(py::init<>())
      .def_readwrite("tol", &ShootingOptions::tol, doc("tol"))
      .def_readwrite("max_iter", &ShootingOptions::max_iter, doc("max_iter"))
      .def_readwrite("segments", &ShootingOptions::segments, doc("segments"))
      .def_readwrite("max_steps", &ShootingOptions::max_steps, doc("max_steps"))
      .def_readwrite("output_points", &ShootingOptions::output_points, doc("output_points"))
      .def_readwrite("continuation", &ShootingOptions::continuation, doc("continuation"))
      .def_readwrite("max_continuation_steps", &ShootingOptions::max_continuation_steps,
                     doc("max_continuation_steps"))
      .def_readwrite("lmm", &ShootingOptions::lmm)
      .def_readwrite("corrector", &ShootingOptions::corrector)
      .def_readwrite("jacobian_tol", &ShootingOptions::jacobian_tol, doc("jacobian_tol"))
      .def_readwrite("verbose", &ShootingOptions::verbose, doc("verbose"))
      .def_readwrite("max_time", &ShootingOptions::max_time, doc("max_time"))
      .def_readwrite("cancel", &ShootingOptions::cancel,
                     "A CancelToken that stops the solve when set; None: none.")
      .def_property(
          "initial_nodes", [](const ShootingOptions& o) { return stack(o.initial_nodes); },
          [](ShootingOptions& o, const Eigen::Ref<const Eigen::MatrixXd>& nodes) {
            if (nodes.size() > 0 && nodes.cols() != 8) {
              throw InvalidArgument("initial_nodes must have shape (segments, 8), got " +
                                    std::to_string(nodes.cols()) + " columns");
            }
            o.initial_nodes.resize(static_cast<std::size_t>(nodes.rows()));
            for (Eigen::Index i = 0; i < nodes.rows(); ++i) {
              o.initial_nodes[static_cast<std::size_t>(i)] = nodes.row(i).transpose();
            }
          },
          "Initial guess z(t_k) at uniform nodes, shape (segments, 8); empty: LQ guess.");
}

void bind_shooting_result(py::module_& m) {
  py::class_<Solution>(m, "ShootingResult",
                       "Result of solve_shooting; picklable, with every field (so also the "
                       "dense output) restored exactly.")
      .def_readonly("status", &Solution::status)
      .def_readonly("message", &Solution::message)
      .def_property_readonly("converged", &Solution::converged)
      .def_readonly("problem", &Solution::problem)
      .def_property_readonly("z0", [](const Solution& s) { return Eigen::VectorXd(s.z0); })
      .def_readonly("cost", &Solution::cost)
      .def_readonly("boundary_residual", &Solution::boundary_residual)
      .def_readonly("hamiltonian_spread", &Solution::hamiltonian_spread)
      .def_readonly("iterations", &Solution::iterations)
      .def_readonly("continuation_steps", &Solution::continuation_steps)
      .def_property_readonly("segments", &Solution::segments)
      .def_readonly("solve_time_s", &Solution::solve_time_s)
      .def_property_readonly("node_times", [](const Solution& s) { return to_array(s.node_times); })
      .def_property_readonly("nodes", [](const Solution& s) { return stack(s.nodes); })
      .def_property_readonly("t", [](const Solution& s) { return to_array(s.t); })
      .def_property_readonly("z", [](const Solution& s) { return stack(s.z); })
      .def_property_readonly("u",
                             [](const Solution& s) {
                               Eigen::VectorXd u(static_cast<Eigen::Index>(s.z.size()));
                               for (std::size_t i = 0; i < s.z.size(); ++i) {
                                 u[static_cast<Eigen::Index>(i)] =
                                     -s.z[i][7] / (2.0 * s.problem.R());
                               }
                               return u;
                             })
      .def_property_readonly("hamiltonian",
                             [](const Solution& s) { return to_array(s.hamiltonian); })
      .def_property_readonly("stats", [](const Solution& s) { return stats_dict(s.stats); })
      .def_readonly("second_order", &Solution::second_order,
                    "The Jacobi test of the extremal Newton converged to.")
      .def(
          "evaluate",
          [](const Solution& s, const Eigen::Ref<const Eigen::VectorXd>& t) {
            return without_gil(
                t, [&s](const std::vector<double>& times) { return s.evaluate(times); });
          },
          py::arg("t"),
          "Dense output z(t), shape (len(t), 8), integrated from the nearest shooting node.")
      .def(py::pickle(&pickle_state<Solution>, &from_pickle_state<Solution>));
}

}  // namespace

/// The second-order test, its result and its function (second_order.hpp).
void bind_second_order(py::module_& m) {
  py::class_<SecondOrderCheck>(m, "SecondOrderCheck",
                               "What the Jacobi test found along an extremal (second_order.hpp).")
      .def_readonly("checked", &SecondOrderCheck::checked,
                    "Whether the test ran (False: the extremal could not be integrated).")
      .def_readonly("minimum", &SecondOrderCheck::minimum,
                    "Checked, with no point conjugate to T on [0, T): a strict local minimum.")
      .def_property_readonly(
          "conjugate_times", [](const SecondOrderCheck& c) { return to_array(c.conjugate_times); },
          "Times of the points conjugate to T, latest first; empty for a minimum.")
      .def_readonly("margin", &SecondOrderCheck::margin,
                    "Smallest singular value of the orthonormalised X block at t = 0.")
      .def_readonly("message", &SecondOrderCheck::message, "What the test found, in words.");
  m.def(
      "check_second_order",
      [](const Problem& problem, const std::vector<double>& node_times, const RowsOf<8>& nodes,
         const Eigen::Ref<const Eigen::VectorXd>& zT, double tol) {
        std::vector<Vec8> rows(static_cast<std::size_t>(nodes.rows()));
        for (std::size_t k = 0; k < rows.size(); ++k) {
          rows[k] = nodes.row(static_cast<Eigen::Index>(k)).transpose();
        }
        if (zT.size() != 8) throw InvalidArgument("zT must have 8 entries");
        const Vec8 end = zT;
        py::gil_scoped_release release;
        return check_second_order(problem, node_times, rows, end, tol);
      },
      py::arg("problem"), py::arg("node_times"), py::arg("nodes"), py::arg("zT"),
      py::arg("tol") = 1e-10, R"doc(
The Jacobi test along the extremal through ``nodes`` (z(t_k), shape (N, 8), at ``node_times``
t_0 = 0 < ... < t_N = T) ending at ``zT``: is it a strict local minimum of J?
)doc");
}

void bind_shooting(py::module_& m) {
  bind_enums(m);
  bind_shooting_options(m);
  bind_second_order(m);
  bind_shooting_result(m);

  m.def(
      "solve_shooting",
      [](const Problem& problem, const ShootingOptions& options) {
        return run_interruptibly(
            options, [&problem](const ShootingOptions& o) { return solve_shooting(problem, o); });
      },
      py::arg("problem"), py::arg("options"),
      R"doc(
Solve the state/costate boundary-value problem by multiple shooting (CVODES + Newton).

Returns a ShootingResult whose ``status`` says whether the solve converged (``time_limit``
when ``options.max_time`` ran out, ``interrupted`` when ``options.cancel`` was set). Runs
without the GIL; on the main thread Ctrl-C stops it within about 20 ms plus one CVODES step
and raises KeyboardInterrupt.
)doc");
  m.def("automatic_segments", &automatic_segments, py::arg("problem"),
        "Number of shooting segments chosen automatically for a problem.");
}

}  // namespace ballbeam::bindings
