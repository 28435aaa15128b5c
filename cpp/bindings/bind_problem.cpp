#include <optional>
#include <string>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/problem.hpp"
#include "pickle_state.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {
namespace {

Vec4 to_vec4(const Eigen::Ref<const Eigen::VectorXd>& v, const char* name) {
  if (v.size() != 4) {
    throw InvalidArgument(std::string(name) + " must have 4 finite entries, got " +
                          std::to_string(v.size()));
  }
  return Vec4(v);
}

Vec8 to_vec8(const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (v.size() != 8) {
    throw InvalidArgument("z must have 8 entries [x1..x4, lambda1..lambda4], got " +
                          std::to_string(v.size()));
  }
  return Vec8(v);
}

Method method_of(const std::string& name) {
  for (Method m : {Method::Shooting, Method::Collocation, Method::Hybrid}) {
    if (name == method_name(m)) return m;
  }
  throw InvalidArgument("method must be one of 'shooting', 'collocation', 'hybrid', got '" + name +
                        "'");
}

}  // namespace

void bind_problem(py::module_& m) {
  m.attr("MAX_HORIZON") = kMaxHorizon;
  py::class_<Problem>(m, "Problem", R"doc(
Immutable ball-and-beam optimal control problem (validated on construction).

Parameters
----------
alpha, beta : float
    Model constants (> 0), paper eq. (1)-(2).
T : float
    Final time, in (0, 1e4].
x0, xf : array_like, shape (4,)
    Initial and final states.
Q : array_like, shape (4,)
    Diagonal state weights (> 0).
R : float
    Control weight (> 0).
umax, theta_max, r_max : float, optional
    Limits |u| <= umax, |x3| <= theta_max, |x1| <= r_max (> 0); None: none. Only collocation
    models them; shooting and the hybrid refuse a problem that has them.

Picklable; the state is the dict ``{"__version__": 2, "alpha": ..., ..., "R": ...,
"limits": {...}}`` of its named fields (the tuple ``(alpha, beta, T, x0, xf, Q, R)`` of
earlier builds still loads).
)doc")
      .def(py::init(
               [](double alpha, double beta, double T, const Eigen::Ref<const Eigen::VectorXd>& x0,
                  const Eigen::Ref<const Eigen::VectorXd>& xf,
                  const Eigen::Ref<const Eigen::VectorXd>& Q, double R, std::optional<double> umax,
                  std::optional<double> theta_max, std::optional<double> r_max) {
                 return Problem(alpha, beta, T, to_vec4(x0, "x0"), to_vec4(xf, "xf"),
                                to_vec4(Q, "Q"), R, Limits{umax, theta_max, r_max});
               }),
           py::arg("alpha"), py::arg("beta"), py::arg("T"), py::arg("x0"), py::arg("xf"),
           py::arg("Q"), py::arg("R"), py::kw_only(), py::arg("umax") = py::none(),
           py::arg("theta_max") = py::none(), py::arg("r_max") = py::none())
      .def(py::init<>(), "The paper's problem.")
      .def_property_readonly("alpha", &Problem::alpha)
      .def_property_readonly("beta", &Problem::beta)
      .def_property_readonly("T", &Problem::T)
      .def_property_readonly("x0", [](const Problem& p) { return Eigen::VectorXd(p.x0()); })
      .def_property_readonly("xf", [](const Problem& p) { return Eigen::VectorXd(p.xf()); })
      .def_property_readonly("Q", [](const Problem& p) { return Eigen::VectorXd(p.Q()); })
      .def_property_readonly("R", &Problem::R)
      .def_property_readonly("umax", [](const Problem& p) { return p.limits().umax; })
      .def_property_readonly("theta_max", [](const Problem& p) { return p.limits().theta_max; })
      .def_property_readonly("r_max", [](const Problem& p) { return p.limits().r_max; })
      .def(py::pickle(&pickle_state<Problem>, &from_pickle_state<Problem>));

  m.def(
      "models_limits", [](const std::string& method) { return models_limits(method_of(method)); },
      py::arg("method"), "Whether a method (\"shooting\", ...) models the problem's limits.");
  m.def(
      "require_modelled_limits",
      [](const Problem& p, const std::string& method) {
        require_modelled_limits(p, method_of(method));
      },
      py::arg("problem"), py::arg("method"),
      "Raise ValueError (the message users see) if the method does not model the problem's "
      "limits.");
  m.def(
      "hamiltonian_rhs",
      [](const Problem& p, const Eigen::Ref<const Eigen::VectorXd>& z) {
        return Eigen::VectorXd(hamiltonian_rhs(p, to_vec8(z)));
      },
      py::arg("problem"), py::arg("z"),
      "Right-hand side F(z) of the state/costate system (paper eq. 11, general weights).");
  m.def(
      "hamiltonian_jacobian",
      [](const Problem& p, const Eigen::Ref<const Eigen::VectorXd>& z) {
        return Eigen::MatrixXd(hamiltonian_jacobian(p, to_vec8(z)));
      },
      py::arg("problem"), py::arg("z"), "Analytic Jacobian dF/dz, shape (8, 8).");
  m.def(
      "hamiltonian",
      [](const Problem& p, const Eigen::Ref<const Eigen::VectorXd>& z) {
        return hamiltonian(p, to_vec8(z));
      },
      py::arg("problem"), py::arg("z"), "Hamiltonian H at the optimal control.");
  m.def(
      "running_cost",
      [](const Problem& p, const Eigen::Ref<const Eigen::VectorXd>& z) {
        return running_cost(p, to_vec8(z));
      },
      py::arg("problem"), py::arg("z"), "Running cost L at the optimal control.");
}

}  // namespace ballbeam::bindings
