#include <optional>
#include <string>

#include "arrays.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/problem.hpp"
#include "pickle_state.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {

Method method_of(const std::string& name) {
  for (Method m : {Method::Shooting, Method::Collocation, Method::Hybrid}) {
    if (name == method_name(m)) return m;
  }
  throw InvalidArgument("method must be one of 'shooting', 'collocation', 'hybrid', got '" + name +
                        "'");
}

namespace {

Vec8 to_vec8(const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (v.size() != 8) {
    throw InvalidArgument("z must have 8 entries [x1..x4, lambda1..lambda4], got " +
                          std::to_string(v.size()));
  }
  return Vec8(v);
}

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

std::string shape_of(const Array& a) {
  std::string out = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    out += (i > 0 ? ", " : "") + std::to_string(a.shape(i));
  }
  return out + (a.ndim() == 1 ? ",)" : ")");
}

/// One vector of N entries (an array of shape (N,)) or n of them (the rows of an (n, N)
/// array): the model's functions take either, and answer in the same form.
template <int N>
class Batch {
 public:
  Batch(Array array, const char* name, const char* entries) : array_(std::move(array)) {
    single_ = array_.ndim() == 1 && array_.shape(0) == N;
    if (!single_ && !(array_.ndim() == 2 && array_.shape(1) == N)) {
      throw InvalidArgument(std::string(name) + " must have shape (" + std::to_string(N) +
                            ",) or (n, " + std::to_string(N) + ") with entries " + entries +
                            ", got shape " + shape_of(array_));
    }
  }
  bool single() const { return single_; }
  py::ssize_t size() const { return single_ ? 1 : array_.shape(0); }
  Eigen::Matrix<double, N, 1> operator[](py::ssize_t i) const {
    return Eigen::Map<const Eigen::Matrix<double, N, 1>>(array_.data() + N * i);
  }

  /// f(i) for every vector i, a vector of M entries each: shape (M,) or (n, M).
  template <int M, class F>
  py::object map_vectors(F&& f) const {
    if (single_) return py::cast(Eigen::VectorXd(f(0)));
    RowsOf<M> out(size(), M);
    for (py::ssize_t i = 0; i < size(); ++i) out.row(i) = f(i).transpose();
    return py::cast(out);
  }

  /// f(i) for every vector i, a number each: a float or shape (n,).
  template <class F>
  py::object map_numbers(F&& f) const {
    if (single_) return py::float_(f(0));
    Eigen::VectorXd out(size());
    for (py::ssize_t i = 0; i < size(); ++i) out[i] = f(i);
    return py::cast(out);
  }

 private:
  Array array_;
  bool single_ = false;
};

/// The controls that go with a batch of states: a number for one state, shape (n,) for n.
class Controls {
 public:
  template <int N>
  Controls(const py::object& u, const Batch<N>& states) : values_(Array::ensure(u)) {
    if (!values_) throw py::type_error("u must be a number or an array of numbers");
    const bool fits = states.single() ? values_.ndim() == 0
                                      : values_.ndim() == 1 && values_.shape(0) == states.size();
    if (!fits) {
      throw InvalidArgument(
          "u must be a number for one state or have shape (n,) for n states, got " +
          std::string(values_.ndim() == 0 ? "a number" : "shape " + shape_of(values_)));
    }
  }
  double operator[](py::ssize_t i) const { return values_.data()[i]; }

 private:
  Array values_;
};

/// f(z_i, u_i) for every state z_i, with u_i given or, when u is None, -lambda4 / (2R).
template <class F>
py::object map_with_control(const Problem& p, const Array& z, const py::object& u, F&& f) {
  const Batch<8> states(z, "z", "[x1..x4, lambda1..lambda4]");
  if (u.is_none()) {
    return states.map_numbers([&](py::ssize_t i) {
      const Vec8 zi = states[i];
      return f(zi, optimal_control(p, zi));
    });
  }
  const Controls controls(u, states);
  return states.map_numbers([&](py::ssize_t i) { return f(states[i], controls[i]); });
}

/// f and F, the right-hand sides of the model and of its state/costate system, and F's Jacobian.
void bind_dynamics(py::module_& m) {
  m.def(
      "dynamics",
      [](const Problem& p, const Array& x, const py::object& u) {
        const Batch<4> states(x, "x", "[x1..x4]");
        const Controls controls(u, states);
        return states.map_vectors<4>(
            [&](py::ssize_t i) { return dynamics(p, states[i], controls[i]); });
      },
      py::arg("problem"), py::arg("x"), py::arg("u"), R"doc(
Dynamics f(x, u), paper eq. (1).

Parameters
----------
problem : Problem
x : array_like, shape (4,) or (n, 4)
    One state, or n states as rows.
u : float or array_like, shape (n,)
    The control of each state.

Returns
-------
ndarray
    f(x, u), shape (4,) or (n, 4) like ``x``.
)doc");
  m.def(
      "hamiltonian_rhs",
      [](const Problem& p, const Array& z) {
        const Batch<8> states(z, "z", "[x1..x4, lambda1..lambda4]");
        return states.map_vectors<8>([&](py::ssize_t i) { return hamiltonian_rhs(p, states[i]); });
      },
      py::arg("problem"), py::arg("z"), R"doc(
Right-hand side F(z) of the state/costate system (paper eq. 11, general weights).

``z`` is one state/costate ``[x1..x4, lambda1..lambda4]`` (shape (8,)) or n of them as the
rows of an (n, 8) array; F has the same shape.
)doc");
  m.def(
      "hamiltonian_jacobian",
      [](const Problem& p, const Eigen::Ref<const Eigen::VectorXd>& z) {
        return Eigen::MatrixXd(hamiltonian_jacobian(p, to_vec8(z)));
      },
      py::arg("problem"), py::arg("z"), "Analytic Jacobian dF/dz, shape (8, 8).");
}

/// H and L, each at a given control or at the optimal one.
void bind_costs(py::module_& m) {
  m.def(
      "hamiltonian",
      [](const Problem& p, const Array& z, const py::object& u) {
        return map_with_control(p, z, u,
                                [&](const Vec8& zi, double ui) { return hamiltonian(p, zi, ui); });
      },
      py::arg("problem"), py::arg("z"), py::arg("u") = py::none(), R"doc(
Hamiltonian H = L(x, u) + lambda^T f(x, u).

Parameters
----------
problem : Problem
z : array_like, shape (8,) or (n, 8)
    One state/costate ``[x1..x4, lambda1..lambda4]``, or n of them as rows.
u : float or array_like, shape (n,), optional
    The control of each state (e.g. collocation's, which may sit on a bound); default the
    optimal control ``-lambda4 / (2R)``.

Returns
-------
float or ndarray
    H, a float for one state, shape (n,) for n.
)doc");
  m.def(
      "running_cost",
      [](const Problem& p, const Array& z, const py::object& u) {
        return map_with_control(p, z, u, [&](const Vec8& zi, double ui) {
          return running_cost(p, Vec4(zi.head<4>()), ui);
        });
      },
      py::arg("problem"), py::arg("z"), py::arg("u") = py::none(), R"doc(
Running cost L(x, u) = sum_i Q_i (x_i - xf_i)^2 + R u^2.

Takes ``z`` and ``u`` as :func:`hamiltonian` does (default: the optimal control
``-lambda4 / (2R)``); a float for one state, shape (n,) for n.
)doc");
}

void bind_linearisation(py::module_& m) {
  py::class_<Linearisation>(m, "Linearisation", R"doc(
The state/costate system linearised about (xf, 0): ``z' ~ M (z - zf) + c``, and the model
linearised at xf: ``x' ~ A (x - xf) + B u + f(xf, 0)``. See linearise_at_target.
)doc")
      .def_property_readonly(
          "M", [](const Linearisation& l) { return Eigen::MatrixXd(l.M); },
          "Hamiltonian matrix [[A, -B B^T / (2R)], [-2 diag(Q), -A^T]], shape (8, 8).")
      .def_property_readonly(
          "c", [](const Linearisation& l) { return Eigen::VectorXd(l.c); },
          "[f(xf, 0), 0], shape (8,); zero when xf is an equilibrium.")
      .def_property_readonly(
          "A", [](const Linearisation& l) { return Eigen::MatrixXd(l.A); },
          "df/dx at xf, shape (4, 4).")
      .def_property_readonly(
          "B", [](const Linearisation& l) { return Eigen::VectorXd(l.B); },
          "df/du = e4, shape (4,).");
  m.def("linearise_at_target", &linearise_at_target, py::arg("problem"),
        "The linearisation of the model and of its state/costate system at the target xf.");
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
  bind_dynamics(m);
  bind_costs(m);
  bind_linearisation(m);
}

}  // namespace ballbeam::bindings
