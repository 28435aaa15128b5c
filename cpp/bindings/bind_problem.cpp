#include <optional>
#include <string>
#include <string_view>
#include <utility>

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

/// A bool alone or inside (nested) lists and tuples: numpy would turn it into 0 or 1.
bool has_bool(const py::handle& value, int depth = 0) {
  if (depth < 32 && (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value))) {
    for (const py::handle item : value) {
      if (has_bool(item, depth + 1)) return true;
    }
    return false;
  }
  return py::isinstance<py::bool_>(value) ||
         py::isinstance(value, py::module_::import("numpy").attr("bool_"));
}

std::string shape_repr(const py::array& a) {
  return "an array of shape " + shape_of(a);
}

bool is_limit(std::string_view field) {
  return field == "umax" || field == "theta_max" || field == "r_max";
}

/// The rule Python states for a field: a limit may also be None.
std::string python_rule(std::string_view field) {
  const std::string rule = problem_field_rule(field);  // "must be ..."
  return is_limit(field) ? "must be None (no limit) or" + rule.substr(7) : rule;
}

/// A scalar field of Problem from Python, checked by the core's rule as soon as it is read.
double scalar_field(std::string_view field, const py::handle& value) {
  const std::string rule = python_rule(field);
  const py::array_t<double> a = real_array(value, std::string(field), rule);
  if (a.ndim() != 0) throw invalid_problem_field(field, shape_repr(a), rule);
  const double v = *a.data();
  check_problem_field(field, v, rule);
  return v;
}

/// A vector field of Problem; for Q, a number means four equal weights.
Vec4 vector_field(std::string_view field, const py::handle& value) {
  const py::array_t<double> a = real_array(value, std::string(field), problem_field_rule(field));
  if (field == "Q" && a.ndim() == 0) return Vec4::Constant(scalar_field(field, a));
  if (a.ndim() != 1 || a.shape(0) != 4) {
    throw invalid_problem_field(
        field, a.ndim() == 1 ? std::to_string(a.shape(0)) + " entries" : shape_repr(a));
  }
  const Vec4 v(a.data()[0], a.data()[1], a.data()[2], a.data()[3]);
  check_problem_field(field, v);
  return v;
}

std::optional<double> limit_field(std::string_view field, const py::handle& value) {
  if (value.is_none()) return std::nullopt;
  return scalar_field(field, value);
}

/// free_final: distinct 1-based components, as a mask.
int free_mask_of(const py::handle& value) {
  const std::string rule = problem_field_rule("free_final");
  const auto invalid = [&] {
    return invalid_problem_field("free_final", py::repr(value).cast<std::string>());
  };
  if (py::isinstance<py::str>(value) || !py::isinstance<py::iterable>(value)) throw invalid();
  int mask = 0;
  for (const py::handle item : value) {
    if (py::isinstance<py::bool_>(item) ||
        !py::isinstance(item, py::module_::import("numbers").attr("Integral"))) {
      throw invalid();
    }
    const long component = item.cast<long>();
    if (component < 1 || component > 4 || (mask & (1 << (component - 1))) != 0) throw invalid();
    mask |= 1 << (component - 1);
  }
  return mask;
}

/// S: four weights, or one number for every free component (zero where fixed).
Vec4 terminal_weights_of(const py::handle& value, int mask) {
  const py::array_t<double> a = real_array(value, "S", problem_field_rule("S"));
  if (a.ndim() != 0) return vector_field("S", a);
  const double weight = *a.data();
  if (!std::isfinite(weight) || weight < 0.0) {
    throw invalid_problem_field("S", format_number(weight));
  }
  if (weight != 0.0 && mask == 0) {
    throw invalid_problem_field("S", format_number(weight) +
                                         ", but no component is free (set "
                                         "free_final)");
  }
  Vec4 S = Vec4::Zero();
  for (int i = 0; i < 4; ++i) {
    if ((mask >> i) & 1) S[i] = weight;
  }
  return S;
}

/// free_T and time_weight (None: 0, which is right only when T is fixed).
FinalConditions final_conditions_of(const py::handle& free_final, const py::handle& S,
                                    const py::handle& free_T, const py::handle& time_weight) {
  FinalConditions out;
  out.free_mask = free_mask_of(free_final);
  out.S = terminal_weights_of(S, out.free_mask);
  if (!py::isinstance<py::bool_>(free_T) &&
      !py::isinstance(free_T, py::module_::import("numpy").attr("bool_"))) {
    throw invalid_problem_field("free_T", py::repr(free_T).cast<std::string>());
  }
  out.free_T = free_T.cast<bool>();
  if (time_weight.is_none()) {
    if (out.free_T) throw invalid_problem_field("time_weight", "None");
  } else {
    const py::array_t<double> a =
        real_array(time_weight, "time_weight", problem_field_rule("time_weight"));
    if (a.ndim() != 0) throw invalid_problem_field("time_weight", shape_repr(a));
    out.time_weight = *a.data();
  }
  check_final_conditions(out);
  return out;
}

/// The fields that are set, by name, in the order of kProblemFields: floats, and tuples of 4
/// floats for the vectors.
py::dict fields_of(const Problem& p) {
  const auto tuple_of = [](const Vec4& v) { return py::make_tuple(v[0], v[1], v[2], v[3]); };
  py::dict out;
  out["alpha"] = p.alpha();
  out["beta"] = p.beta();
  out["T"] = p.T();
  out["x0"] = tuple_of(p.x0());
  out["xf"] = tuple_of(p.xf());
  out["Q"] = tuple_of(p.Q());
  out["R"] = p.R();
  for (const auto& [name, limit] :
       {std::pair{"umax", p.limits().umax}, std::pair{"theta_max", p.limits().theta_max},
        std::pair{"r_max", p.limits().r_max}}) {
    if (limit) out[name] = *limit;
  }
  const FinalConditions& f = p.final_conditions();
  if (f.free_mask != 0) {
    py::list components;
    for (int i = 0; i < 4; ++i) {
      if (f.free(i)) components.append(i + 1);
    }
    out["free_final"] = py::tuple(components);
    out["S"] = tuple_of(f.S);
  }
  if (f.free_T) {
    out["free_T"] = true;
    out["time_weight"] = f.time_weight;
  }
  return out;
}

std::string repr_of(const Problem& p) {
  std::string out = "Problem(";
  for (const auto& [name, value] : fields_of(p)) {
    if (out.size() > 8) out += ", ";
    out += name.cast<std::string>() + "=";
    if (name.cast<std::string>() == "free_final" || py::isinstance<py::bool_>(value)) {
      out += py::repr(value).cast<std::string>();
    } else if (py::isinstance<py::tuple>(value)) {
      std::string entries;
      for (const py::handle x : value)
        entries += (entries.empty() ? "" : ", ") + format_number(x.cast<double>());
      out += "(" + entries + ")";
    } else {
      out += format_number(value.cast<double>());
    }
  }
  return out + ")";
}

/// The value semantics and plain views of Problem: ==, hash, repr, limits and as_dict.
void bind_problem_values(py::class_<Problem>& cls) {
  cls.def(
         "__eq__",
         [](const Problem& p, const py::object& other) -> py::object {
           if (!py::isinstance<Problem>(other)) {
             return py::reinterpret_borrow<py::object>(py::handle(Py_NotImplemented));
           }
           return py::bool_(p == other.cast<const Problem&>());
         },
         py::is_operator())
      .def("__hash__",
           [](const Problem& p) { return py::hash(py::tuple(fields_of(p).attr("items")())); })
      .def("__repr__", &repr_of)
      .def(
          "to_core", [](const Problem& p) { return p; },
          "A copy as the C++ core's own problem type, limits included.")
      .def_property_readonly(
          "limits",
          [](const Problem& p) {
            py::dict out;
            for (const char* name : {"umax", "theta_max", "r_max"}) {
              if (fields_of(p).contains(name)) out[name] = fields_of(p)[name];
            }
            return out;
          },
          "The limits that are set, by name (``umax``, ``theta_max``, ``r_max``); a copy.")
      .def(
          "as_dict",
          [](const Problem& p) {
            py::dict out;
            for (const auto& [name, value] : fields_of(p)) {
              out[name] = py::isinstance<py::tuple>(value)
                              ? py::object(py::list(py::reinterpret_borrow<py::object>(value)))
                              : py::reinterpret_borrow<py::object>(value);
            }
            return out;
          },
          R"doc(Return the fields as plain floats and lists, ready for JSON.

Returns
-------
dict
    ``{"alpha": float, "beta": float, "T": float, "x0": [4 floats], "xf": [...],
    "Q": [...], "R": float}`` plus ``umax``, ``theta_max``, ``r_max`` (floats) for the
    limits that are set, ``free_final`` (list of 1-based components) and ``S`` when some
    final state is free, ``free_T`` and ``time_weight`` when T is free;
    ``Problem(**problem.as_dict()) == problem``.
)doc");
}

/// A Problem from Python values, each field read and checked in kProblemFields' order, so
/// the first invalid one is the one reported.
Problem problem_of(const py::object& alpha, const py::object& beta, const py::object& T,
                   const py::object& x0, const py::object& xf, const py::object& Q,
                   const py::object& R, const py::object& umax, const py::object& theta_max,
                   const py::object& r_max, const py::object& free_final, const py::object& S,
                   const py::object& free_T, const py::object& time_weight) {
  const double a = scalar_field("alpha", alpha);
  const double b = scalar_field("beta", beta);
  const double t = scalar_field("T", T);
  const Vec4 start = vector_field("x0", x0);
  const Vec4 target = vector_field("xf", xf);
  const Vec4 weights = vector_field("Q", Q);
  const double r = scalar_field("R", R);
  Limits limits;
  limits.umax = limit_field("umax", umax);
  limits.theta_max = limit_field("theta_max", theta_max);
  limits.r_max = limit_field("r_max", r_max);
  const FinalConditions ends = final_conditions_of(free_final, S, free_T, time_weight);
  return Problem(a, b, t, start, target, weights, r, limits, ends);
}

}  // namespace

py::array_t<double> real_array(const py::handle& value, const std::string& name,
                               const std::string& rule) {
  const auto invalid = [&] {
    return InvalidArgument(name + " " + rule + ", got " + py::repr(value).cast<std::string>());
  };
  if (py::isinstance<py::str>(value) || py::isinstance<py::bytes>(value) || has_bool(value)) {
    throw invalid();
  }
  const py::module_ numpy = py::module_::import("numpy");
  py::object array;
  try {
    array = numpy.attr("asarray")(value);
  } catch (py::error_already_set& e) {  // ragged nested sequences, objects numpy cannot convert
    if (!e.matches(PyExc_TypeError) && !e.matches(PyExc_ValueError)) throw;
    throw invalid();
  }
  const char kind = array.attr("dtype").attr("kind").cast<std::string>().at(0);
  if (kind != 'i' && kind != 'u' && kind != 'f') throw invalid();  // not bool, complex, str
  return py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(
      array.attr("astype")(numpy.attr("float64")));
}

/// The problem's field rules and the checks Python's layer shares with the core.
void bind_field_rules(py::module_& m) {
  m.attr("MAX_HORIZON") = kMaxHorizon;
  py::dict rules;
  for (const std::string_view field : kProblemFields) {
    rules[py::str(std::string(field))] = python_rule(field);
  }
  m.attr("PROBLEM_FIELD_RULES") = rules;
  m.def("real_array", &real_array, py::arg("value"), py::arg("name"), py::arg("rule"),
        "``value`` as a new float64 array; ValueError \"<name> <rule>, got <repr(value)>\" for "
        "text, booleans, ragged or non-numeric sequences and complex numbers.");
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
}

void bind_problem(py::module_& m) {
  py::class_<Problem> cls(m, "Problem", R"doc(
Immutable ball-and-beam optimal control problem, validated on construction; the fields and
their rules are :class:`ballbeam_cpp.Problem`'s (which is this class, keyword-only).

Picklable; the state is the dict ``{"__version__": 3, "alpha": ..., ..., "R": ...,
"limits": {...}, "final_conditions": {...}}`` of its named fields (the tuple ``(alpha, beta, T, x0, xf, Q, R)`` of
earlier builds still loads).
)doc");
  const auto vector = [](const Vec4& (Problem::*get)() const) {
    return [get](const py::object& self) {
      return view(self, (self.cast<const Problem&>().*get)().data(), {4}, {1});
    };
  };
  cls.def(py::init(&problem_of), py::arg("alpha"), py::arg("beta"), py::arg("T"), py::arg("x0"),
          py::arg("xf"), py::arg("Q"), py::arg("R"), py::kw_only(), py::arg("umax") = py::none(),
          py::arg("theta_max") = py::none(), py::arg("r_max") = py::none(),
          py::arg("free_final") = py::tuple(), py::arg("S") = 0.0, py::arg("free_T") = false,
          py::arg("time_weight") = py::none())
      .def(py::init<>(), "The paper's problem.")
      .def_property_readonly("alpha", &Problem::alpha, "Mass and inertia factor of the ball.")
      .def_property_readonly("beta", &Problem::beta, "Gravitational acceleration.")
      .def_property_readonly("T", &Problem::T, "Final time.")
      .def_property_readonly("x0", vector(&Problem::x0),
                             "Initial state, read-only array of shape (4,).")
      .def_property_readonly("xf", vector(&Problem::xf),
                             "Target state at ``t = T``, read-only array of shape (4,).")
      .def_property_readonly("Q", vector(&Problem::Q),
                             "Diagonal state weights, read-only array of shape (4,).")
      .def_property_readonly("R", &Problem::R, "Control weight.")
      .def_property_readonly(
          "umax", [](const Problem& p) { return p.limits().umax; },
          "Limit ``|u| <= umax`` on the control, or None.")
      .def_property_readonly(
          "theta_max", [](const Problem& p) { return p.limits().theta_max; },
          "Limit ``|x3| <= theta_max`` on the beam angle, or None.")
      .def_property_readonly(
          "r_max", [](const Problem& p) { return p.limits().r_max; },
          "Limit ``|x1| <= r_max`` on the ball position, or None.")
      .def_property_readonly(
          "free_final",
          [](const Problem& p) {
            py::list out;
            for (int i = 0; i < 4; ++i) {
              if (p.free_final(i)) out.append(i + 1);
            }
            return py::tuple(out);
          },
          "The components (1-based) of x(T) that are free, penalised by S; () when all are fixed.")
      .def_property_readonly("S", vector(&Problem::S),
                             "Terminal weights S_i of (x_i(T) - xf_i)^2, read-only array of "
                             "shape (4,); zero where x_i(T) is fixed.")
      .def_property_readonly("free_T", &Problem::free_T,
                             "Whether the final time is free (T is then the initial guess).")
      .def_property_readonly(
          "time_weight",
          [](const Problem& p) {
            return p.free_T() ? std::optional(p.time_weight()) : std::nullopt;
          },
          "The weight w of the cost term w T when T is free, else None.")
      .def(py::pickle(&pickle_state<Problem>, &from_pickle_state<Problem>));
  bind_problem_values(cls);
  bind_field_rules(m);
  bind_dynamics(m);
  bind_costs(m);
  bind_linearisation(m);
}

}  // namespace ballbeam::bindings
