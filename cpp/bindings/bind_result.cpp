#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "arrays.hpp"
#include "ballbeam/collocation.hpp"
#include "ballbeam/hybrid.hpp"
#include "ballbeam/result.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/solve.hpp"
#include "interrupt.hpp"
#include "pickle_state.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {
namespace {

/// Columns [first, first + 4) of the (n, 8) z as a (4, n) array (x: 0, costate: 4).
py::array half(const py::object& owner, const std::vector<Vec8>& z, int first) {
  const auto n = static_cast<py::ssize_t>(z.size());
  return view(owner, z.empty() ? nullptr : z.front().data() + first, {4, n}, {1, 8});
}

const Result& of(const py::object& self) {
  return self.cast<const Result&>();
}

/// evaluate() at times of any shape, checked as the Python face states it: shape (8,) + t.shape.
py::array_t<double> dense_output(const Result& r, const py::object& t) {
  const double horizon = r.problem.T();
  const std::string rule =
      "must be real, finite and in [0, T] = [0, " + format_number(horizon) + "]";
  const py::array_t<double> times = real_array(t, "t", rule);
  const std::vector<double> flat(times.data(), times.data() + times.size());
  for (const double time : flat) {
    if (!(std::isfinite(time) && time >= 0.0 && time <= horizon)) {
      throw InvalidArgument("t " + rule + ", got " + format_number(time));
    }
  }
  std::vector<Vec8> z;
  if (!flat.empty()) {
    py::gil_scoped_release release;
    z = r.evaluate(flat);
  }
  std::vector<py::ssize_t> shape{8};
  shape.insert(shape.end(), times.shape(), times.shape() + times.ndim());
  py::array_t<double> out(shape);
  double* entries = out.mutable_data();
  for (std::size_t k = 0; k < 8; ++k) {
    for (std::size_t i = 0; i < flat.size(); ++i) entries[k * flat.size() + i] = z[i][k];
  }
  return out;
}

/// A getter of a shooting-side (`Shooting`) or collocation-side field: None when the result's
/// method has no such side.
template <typename Side, typename Get>
auto side_field(std::optional<Side> Result::*side, Get get) {
  return [side, get](const Result& r) -> py::object {
    const std::optional<Side>& part = r.*side;
    return part ? py::cast(get(*part)) : py::none();
  };
}

/// The documentation of a property that one method leaves ``None``.
std::string none_for(const char* doc, const char* method) {
  return std::string(doc) + "; ``None`` for " + method + ".";
}

/// The shooting side of a result: its Newton solve, mesh and second-order test.
void bind_shooting_side(py::class_<Result>& cls) {
  const auto shooting = [](auto get) { return side_field(&Result::shooting, get); };
  static const std::string for_collocation[] = {
      none_for("Shooting segments", "collocation"),
      none_for("Shooting node times, shape (segments + 1,)", "collocation"),
      none_for("z at the first ``segments`` nodes, shape (segments, 8)", "collocation"),
      none_for("Largest boundary-condition or segment-matching residual", "collocation"),
      none_for("Homotopy steps in ``x0`` taken (0: Newton converged from the initial guess)",
               "collocation")};
  cls.def_property_readonly(
         "shooting", [](const Result& r) { return r.shooting; },
         "The Newton solve (a ShootingResult without its trajectory) or ``None``.")
      .def_property_readonly("segments", shooting([](const Solution& s) { return s.segments(); }),
                             for_collocation[0].c_str())
      .def_property_readonly(
          "node_times",
          [](const py::object& self) -> py::object {
            const Result& r = of(self);
            return r.shooting ? py::object(view(self, r.shooting->node_times)) : py::none();
          },
          for_collocation[1].c_str())
      .def_property_readonly(
          "nodes",
          [](const py::object& self) -> py::object {
            const Result& r = of(self);
            if (!r.shooting) return py::none();
            const std::vector<Vec8>& nodes = r.shooting->nodes;
            const auto n = static_cast<py::ssize_t>(nodes.size());
            return view(self, nodes.empty() ? nullptr : nodes.front().data(), {n, 8}, {8, 1});
          },
          for_collocation[2].c_str())
      .def_property_readonly("boundary_residual",
                             shooting([](const Solution& s) { return s.boundary_residual; }),
                             for_collocation[3].c_str())
      .def_property_readonly("continuation_steps",
                             shooting([](const Solution& s) { return s.continuation_steps; }),
                             for_collocation[4].c_str())
      .def_property_readonly(
          "minimum",
          [](const Result& r) -> py::object {
            if (!r.shooting || !r.shooting->second_order.checked) return py::none();
            return py::bool_(r.shooting->second_order.minimum);
          },
          "Whether the extremal passed the second-order (Jacobi) test: a strict local minimum "
          "(shooting, hybrid); None for collocation, which minimises J itself, and when the "
          "test did not run.")
      .def_property_readonly(
          "conjugate_times",
          [](const py::object& self) -> py::object {
            const Result& r = of(self);
            if (!r.shooting || !r.shooting->second_order.checked) return py::none();
            return view(self, r.shooting->second_order.conjugate_times);
          },
          "Times of the points conjugate to T that the Jacobi test found along shooting's "
          "extremal, shape (k,), latest first (empty for a minimum); None where "
          "``minimum`` is None.");
}

/// The collocation side of a result: its mesh and Ipopt's report.
void bind_collocation_side(py::class_<Result>& cls) {
  const auto collocation = [](auto get) { return side_field(&Result::collocation, get); };
  static const std::string for_shooting[] = {
      none_for("Collocation mesh intervals", "shooting"),
      none_for("Largest collocation defect or boundary residual", "shooting"),
      none_for("Ipopt iterations, over all meshes", "shooting"),
      none_for("Ipopt's return status name (e.g. ``\"Solve_Succeeded\"``)", "shooting"),
      none_for("Re-solves done by mesh refinement", "shooting"),
      none_for("Largest per-interval error estimate of the final mesh", "shooting")};
  cls.def_property_readonly(
         "collocation", [](const Result& r) { return r.collocation; },
         "The collocation solve (a CollocationResult) or ``None``.")
      .def_property_readonly("intervals",
                             collocation([](const CollocationResult& c) { return c.intervals; }),
                             for_shooting[0].c_str())
      .def_property_readonly("max_defect",
                             collocation([](const CollocationResult& c) { return c.max_defect; }),
                             for_shooting[1].c_str())
      .def_property_readonly("ipopt_iterations", collocation([](const CollocationResult& c) {
                               return c.ipopt_iterations;
                             }),
                             for_shooting[2].c_str())
      .def_property_readonly("ipopt_status", collocation([](const CollocationResult& c) {
                               return c.ipopt_status_name;
                             }),
                             for_shooting[3].c_str())
      .def_property_readonly("mesh_iterations", collocation([](const CollocationResult& c) {
                               return c.mesh_iterations;
                             }),
                             for_shooting[4].c_str())
      .def_property_readonly("error_estimate", collocation([](const CollocationResult& c) {
                               return c.error_estimate;
                             }),
                             for_shooting[5].c_str());
}

void bind_sides(py::class_<Result>& cls) {
  bind_shooting_side(cls);
  bind_collocation_side(cls);
}

/// Half of the trajectory's last state/costate (`first` 0: x(T), 4: lambda(T)), a new array.
Eigen::VectorXd end_half(const py::object& s, int first) {
  const std::vector<Vec8>& z = of(s).z;
  if (z.empty()) return Eigen::VectorXd::Constant(4, std::numeric_limits<double>::quiet_NaN());
  return z.back().segment<4>(first);
}

void bind_trajectory(py::class_<Result>& cls) {
  cls.def_property_readonly(
         "z0", [](const py::object& s) { return view(s, of(s).z0.data(), {8}, {1}); },
         "State and costate at ``t = 0``, ``[x(0), lambda(0)]``, shape (8,).")
      .def_property_readonly(
          "t", [](const py::object& s) { return view(s, of(s).t); },
          "Output grid from 0 to ``T``, shape (n,): CVODES's (shooting, hybrid) or the mesh "
          "(collocation).")
      .def_property_readonly(
          "z",
          [](const py::object& s) {
            const std::vector<Vec8>& z = of(s).z;
            const auto n = static_cast<py::ssize_t>(z.size());
            return view(s, z.empty() ? nullptr : z.front().data(), {n, 8}, {8, 1});
          },
          "State and costate on the grid, shape (n, 8).")
      .def_property_readonly(
          "x", [](const py::object& s) { return half(s, of(s).z, 0); },
          "State on the grid, shape (4, n).")
      .def_property_readonly(
          "costate", [](const py::object& s) { return half(s, of(s).z, 4); },
          "Costate on the grid, shape (4, n): from the shooting nodes' integration, or "
          "collocation's multiplier-based estimate (fourth order in the mesh width).")
      .def_property_readonly(
          "u", [](const py::object& s) { return view(s, of(s).u); },
          "Optimal control on the grid, shape (n,): ``-costate[3] / (2 R)`` (shooting, "
          "hybrid) or the transcription's control, which respects ``umax`` (collocation).")
      .def_property_readonly(
          "hamiltonian", [](const py::object& s) { return view(s, of(s).hamiltonian); },
          "Hamiltonian ``L + lambda^T f`` on the grid at ``u``, shape (n,); constant along an "
          "exact optimal trajectory.")
      .def_property_readonly(
          "T_opt",
          [](const Result& r) {
            return r.problem.free_T() && !r.converged() ? std::numeric_limits<double>::quiet_NaN()
                                                        : r.problem.T();
          },
          "The final time of the trajectory: the optimal one when T is free (NaN when such a "
          "solve did not converge), else the problem's T.")
      .def_property_readonly(
          "x_T", [](const py::object& s) { return end_half(s, 0); },
          "The final state ``x(T)``, shape (4,); NaN when the solve did not converge.")
      .def_property_readonly(
          "costate_T", [](const py::object& s) { return end_half(s, 4); },
          "The final costate ``lambda(T)``, shape (4,); NaN when the solve did not converge.");
}

void bind_result_class(py::module_& m) {
  py::class_<Result> cls(m, "Result", R"doc(
The result of a solve by any method (see result.hpp); picklable, every field restored exactly.

Arrays are read-only views of the result's memory. Shooting-side fields (``segments``,
``node_times``, ``nodes``, ``boundary_residual``, ``continuation_steps``) are None for
collocation, collocation-side ones (``intervals``, ``max_defect``, ``ipopt_iterations``,
``ipopt_status``, ``mesh_iterations``, ``error_estimate``) None for shooting; the hybrid has
both (its collocation is the coarse solve that seeded shooting).
)doc");
  cls.def_property_readonly(
         "method", [](const Result& r) { return std::string(method_name(r.method)); },
         "Name of the method used: ``\"shooting\"``, ``\"collocation\"`` or ``\"hybrid\"``.")
      .def_readonly("status", &Result::status, "Outcome of the solve.")
      .def_readonly("message", &Result::message, "The solver's description of the outcome.")
      .def_property_readonly("converged", &Result::converged,
                             "Whether the solver met its tolerance.")
      .def_readonly("problem", &Result::problem, "The problem that was solved.")
      .def_readonly(
          "cost", &Result::cost,
          "The cost ``J*``, the terminal cost ``phi`` (and ``w T``) included when the problem has "
          "one; NaN when the solve did not converge.")
      .def_readonly("hamiltonian_spread", &Result::hamiltonian_spread,
                    "Largest ``|H(t) - H(0)|`` on the output grid.")
      .def_readonly("solve_time_s", &Result::solve_time_s,
                    "Wall-clock time of the solve in seconds.")
      .def_property_readonly("iterations", &Result::iterations,
                             "Newton iterations (shooting, the hybrid's polish) or Ipopt's "
                             "(collocation).")
      .def_property_readonly(
          "stats",
          [](const Result& r) {
            if (r.shooting) return stats_dict(r.shooting->stats);
            py::dict d;
            d["mesh_iterations"] = r.collocation->mesh_iterations;
            d["error_estimate"] = r.collocation->error_estimate;
            return d;
          },
          "Integrator counters (``steps``, ``rhs_evals``, ...) for shooting and the hybrid, "
          "``mesh_iterations`` and ``error_estimate`` for collocation; a new dict.");
  bind_trajectory(cls);
  bind_sides(cls);
  cls.def(
         "evaluate",
         [](const Result& r, const Eigen::Ref<const Eigen::VectorXd>& t) {
           return without_gil(t,
                              [&r](const std::vector<double>& times) { return r.evaluate(times); });
         },
         py::arg("t"), R"doc(
Dense output z(t) = [x(t), lambda(t)], shape (len(t), 8), for times in [0, T].

Shooting and hybrid integrate from the nearest shooting node at the solve's tolerance;
collocation gives the cubic Hermite interpolant of the state with slopes f(x_k, u_k) (fourth
order) and the linear interpolant of the costate (second order).
)doc")
      .def("__call__", &dense_output, py::arg("t"), R"doc(
Dense output z(t) as :class:`ballbeam_cpp.Solution` gives it: shape (8,) for a number ``t``,
else ``(8,) + t.shape``; ValueError for times that are not real, finite and in [0, T].
)doc")
      .def(py::pickle(&pickle_state<Result>, &from_pickle_state<Result>));
}

/// Shooting's starting nodes from ``initial_guess``: node values of shape (segments, 8).
RowsOf<8> nodes_of_values(const Problem& problem, const py::handle& guess, int segments) {
  const std::string rule = "must be a Solution or node values of shape (segments, 8) with 1 to " +
                           std::to_string(kMaxSegments) + " rows";
  const py::array_t<double> values = real_array(guess, "initial_guess", rule);
  const py::ssize_t rows = values.ndim() == 2 ? values.shape(0) : 0;
  if (values.ndim() != 2 || values.shape(1) != 8 || rows < 1 || rows > kMaxSegments) {
    throw InvalidArgument("initial_guess " + rule + ", got an array of shape " + shape_of(values));
  }
  RowsOf<8> nodes = Eigen::Map<const RowsOf<8>>(values.data(), rows, 8);
  if (!nodes.allFinite()) throw InvalidArgument("initial_guess must have finite node values");
  if (segments != 0 && segments != rows) {
    throw InvalidArgument("segments must be None or the " + std::to_string(rows) +
                          " rows of initial_guess, got " + std::to_string(segments));
  }
  nodes.row(0).head<4>() = problem.x0().transpose();
  return nodes;
}

}  // namespace

void bind_result(py::module_& m) {
  bind_result_class(m);
  m.def(
      "initial_nodes",
      [](const Problem& problem, const py::object& guess, int segments) {
        if (py::isinstance<Result>(guess)) {
          return stack(warm_start_nodes(guess.cast<const Result&>(), problem, segments));
        }
        return nodes_of_values(problem, guess, segments);
      },
      py::arg("problem"), py::arg("initial_guess"), py::arg("segments"), R"doc(
Shooting's starting nodes z(t_k), shape (N, 8), from ``initial_guess``: a converged Result for
the same T (its dense output at its shooting nodes, or at ``segments`` uniform ones when that
is > 0 and differs), or node values of shape (segments, 8) at t_k = k T / segments. The first
node's state becomes the problem's x0. ValueError naming ``initial_guess`` (or ``segments``)
otherwise.
)doc");
  m.def(
      "solve",
      [](const Problem& problem, const std::string& name, const ShootingOptions& shooting,
         const CollocationOptions& collocation) {
        const Method method = method_of(name);
        if (method == Method::Collocation) {
          return run_interruptibly(collocation, [&](const CollocationOptions& o) {
            return solve(problem, method, shooting, o);
          });
        }
        return run_interruptibly(shooting, [&](const ShootingOptions& o) {
          return solve(problem, method, o, collocation);
        });
      },
      py::arg("problem"), py::arg("method"), py::arg("shooting_options"),
      py::arg("collocation_options"), R"doc(
Solve by ``method`` ("shooting", "collocation" or "hybrid") and return a Result.

A shooting extremal that fails the Jacobi test is not the answer: the hybrid's minimum is
returned in its place (its method "hybrid"), or status ``not_a_minimum`` (solve.hpp).

Shooting reads ``shooting_options``, collocation ``collocation_options``, the hybrid both
(``shooting_options``' max_time and cancel bound its whole call; the collocation options
shape its coarse solve). Runs without the GIL; Ctrl-C on the main thread stops the solve and
raises KeyboardInterrupt.
)doc");
  // A method's own result, as pickles of earlier versions hold it; collocation's does not
  // hold its problem.
  m.def(
      "make_result", [](const Solution& s, const Problem&) { return make_result(s); },
      py::arg("result"), py::arg("problem"), "The Result of a ShootingResult.");
  m.def(
      "make_result", [](const HybridResult& h, const Problem&) { return make_result(h); },
      py::arg("result"), py::arg("problem"), "The Result of a HybridResult.");
  m.def(
      "make_result",
      [](const CollocationResult& c, const Problem& problem) { return make_result(c, problem); },
      py::arg("result"), py::arg("problem"), "The Result of a CollocationResult of ``problem``.");
}

}  // namespace ballbeam::bindings
