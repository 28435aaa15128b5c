/**
 * @file pickle_state.cpp
 * @brief Pickled states by named, versioned fields.
 *
 * Format version 4 (kVersion): a state is a dict of the type's fields by name, plus the
 * format version under "__version__" (a name no C++ member can have):
 *
 *     Problem         {"__version__": 4, "alpha": 0.7143, "beta": 9.81, "T": 6.0,
 *                      "x0": array([2., 0., 0., 0.]), "xf": ..., "Q": ..., "R": 1.0,
 *                      "limits": {"umax": None, "theta_max": 0.1, "r_max": None},
 *                      "final_conditions": {"free_mask": 0, "S": ..., "free_T": False, ...}}
 *     ShootingResult  {"__version__": 4, "status": 0, "message": "...", "problem": {"alpha":
 *                      ...}, "z0": array([...]), ..., "stats": {"steps": 812, ...}, ...}
 *     HybridResult    {"__version__": 4, "solution": {...}, "collocation": {...}}
 *     Result          {"__version__": 4, "method": 0, ..., "shooting": {...} or None,
 *                      "collocation": {...} or None}
 *
 * The fields are each type's table below, listed once, which drives both directions. Values:
 * float, int, bool, str as in C++; an unset optional (a limit, a method's diagnostics) as None;
 * an enum as its integer value; a list of numbers or a fixed vector as a 1-D float64 array, a
 * list of N-vectors as an (n, N) one; a nested record as the dict of its fields (under the
 * top-level version), a list of them as a tuple of such dicts.
 * Doubles pass unchanged, so a round trip rebuilds the value bit for bit.
 *
 * Reading: a field absent from a dict takes its value in the type's default-constructed value
 * (Problem(): the paper's problem), so a state written before a field was added still loads.
 * A version above kVersion, a name the table does not know, a value of the wrong type or
 * shape, an enum out of range, arrays whose lengths disagree or a Problem its constructor
 * rejects raise InvalidArgument (ValueError in Python) naming the state and the field
 * ("ShootingResult state 'stats': 'steps' must be an int, got str"). Adding a field: append
 * it to its table and raise kVersion, so that older builds refuse the new states by version.
 *
 * History: version 3 had no ShootingResult second_order (read as a test not run); version 2
 * had no Problem final_conditions (every end fixed, T fixed) and no
 * CollocationResult T_opt (read as the end of the mesh); version 1 had no Problem limits (they
 * were collocation options). Version 0, written up to commit 92e7f10: every state, nested ones
 * too, the tuple of the fields of its table as it was at version 1, in table order
 * (kVersion0Fields of them). It is read by naming the entries, then as a dict.
 */
#include "pickle_state.hpp"

#include <algorithm>
#include <array>
#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "ballbeam/collocation.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/hybrid.hpp"
#include "ballbeam/integrator.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/result.hpp"
#include "ballbeam/solution.hpp"

namespace ballbeam::bindings {
namespace {

constexpr int kVersion = 4;
constexpr const char* kVersionKey = "__version__";

// -- the field tables ---------------------------------------------------------------------

/// A named field: a data member, or for Problem (immutable, built by its validating
/// constructor from its fields in table order) a getter; either is read by std::invoke.
template <typename Accessor>
struct Field {
  constexpr Field(const char* n, Accessor a) : name(n), get(a) {}
  const char* name;
  Accessor get;
};

/// `table(const Type*)`, the pointer only selecting the overload: Type's fields, each named
/// as its member so that the two cannot disagree.
#define TABLE(Type, ...)                 \
  constexpr auto table(const Type*) {    \
    using Self = Type;                   \
    return std::make_tuple(__VA_ARGS__); \
  }
#define FIELD(member) Field(#member, &Self::member)

TABLE(Limits, FIELD(umax), FIELD(theta_max), FIELD(r_max))
TABLE(FinalConditions, FIELD(free_mask), FIELD(S), FIELD(free_T), FIELD(time_weight))
TABLE(Problem, FIELD(alpha), FIELD(beta), FIELD(T), FIELD(x0), FIELD(xf), FIELD(Q), FIELD(R),
      FIELD(limits), FIELD(final_conditions))
TABLE(IntegratorStats, FIELD(steps), FIELD(rhs_evals), FIELD(sens_rhs_evals), FIELD(jac_evals),
      FIELD(linear_setups), FIELD(sens_nonlinear_iters), FIELD(sens_nonlinear_fails),
      FIELD(nonlinear_iters), FIELD(error_test_fails), FIELD(integrations))
TABLE(IntegratorSettings, FIELD(rtol), FIELD(atol), FIELD(max_steps), FIELD(lmm), FIELD(corrector),
      FIELD(sensitivities), FIELD(quadrature), FIELD(blowup))
TABLE(SecondOrderCheck, FIELD(checked), FIELD(minimum), FIELD(conjugate_times), FIELD(margin),
      FIELD(message))
TABLE(Solution, FIELD(status), FIELD(message), FIELD(problem), FIELD(z0), FIELD(cost),
      FIELD(boundary_residual), FIELD(hamiltonian_spread), FIELD(iterations),
      FIELD(continuation_steps), FIELD(solve_time_s), FIELD(stats), FIELD(node_times), FIELD(nodes),
      FIELD(t), FIELD(z), FIELD(hamiltonian), FIELD(integrator), FIELD(second_order))
TABLE(MeshIteration, FIELD(intervals), FIELD(error_estimate), FIELD(cost), FIELD(ipopt_iterations))
TABLE(CollocationResult, FIELD(status), FIELD(message), FIELD(ipopt_status),
      FIELD(ipopt_status_name), FIELD(ipopt_iterations), FIELD(solve_time_s), FIELD(intervals),
      FIELD(t), FIELD(x), FIELD(u), FIELD(t_mid), FIELD(x_mid), FIELD(u_mid), FIELD(lambda),
      FIELD(cost), FIELD(max_defect), FIELD(mesh_iterations), FIELD(error_estimate),
      FIELD(interval_error), FIELD(mesh_history), FIELD(z0), FIELD(T_opt))
TABLE(HybridResult, FIELD(solution), FIELD(collocation))
TABLE(Result, FIELD(method), FIELD(status), FIELD(message), FIELD(problem), FIELD(z0), FIELD(cost),
      FIELD(hamiltonian_spread), FIELD(solve_time_s), FIELD(t), FIELD(z), FIELD(u),
      FIELD(hamiltonian), FIELD(shooting), FIELD(collocation))

#undef FIELD
#undef TABLE

template <typename T>
constexpr const T* kTag = nullptr;

/// The table's type: defined for the types that have one (SFINAE).
template <typename T>
using Table = decltype(table(kTag<T>));

/// How many of a type's fields (the first ones of its table) its version-0 tuples held.
template <typename T>
constexpr std::size_t kVersion0Fields = std::tuple_size_v<Table<T>>;
template <>
constexpr std::size_t kVersion0Fields<Problem> = 7;  // limits came with version 2
template <>
constexpr std::size_t kVersion0Fields<CollocationResult> = 21;  // T_opt came with version 3
template <>
constexpr std::size_t kVersion0Fields<Solution> = 17;  // second_order came with version 4

// -- errors and cross-field checks --------------------------------------------------------

std::string type_name(py::handle h) {
  return Py_TYPE(h.ptr())->tp_name;
}

/// Where a value is read: its state ("ShootingResult state 'stats'"), the state's format
/// version and the field, which every error names.
struct Where {
  const std::string& what;
  int version;
  const char* field;

  [[noreturn]] void fail(const std::string& rule) const {
    throw InvalidArgument(what + ": '" + field + "' " + rule);
  }
  std::string nested() const { return what + " '" + field + "'"; }  ///< a state in the field
};

/// `field` has `size` entries where `expected` (`why`) are needed.
void require_length(const std::string& what, const char* field, std::size_t size,
                    std::size_t expected, const char* why) {
  if (size != expected) {
    Where{what, kVersion, field}.fail("must have " + std::to_string(expected) + " entries (" + why +
                                      "), got " + std::to_string(size));
  }
}

/// A field that a state written before it existed lacks, from the fields the state has (the
/// default-constructed value's otherwise).
template <typename T>
void complete(T& /*value*/, const py::dict& /*named*/) {}

/// T_opt came with free final times: the T of an older state was fixed, the end of its mesh
/// (unknown, NaN, for one without a mesh).
void complete(CollocationResult& c, const py::dict& named) {
  if (!named.contains("T_opt") && !c.t.empty()) c.T_opt = c.t.back();
}

template <typename T>
void check(const T& /*value*/, const std::string& /*what*/) {}

void check(const Solution& s, const std::string& what) {
  // What solve_shooting produces and evaluate() relies on: N nodes at the first N of N + 1
  // node times (none after a failed solve), and z and H on the output grid t.
  require_length(what, "node_times", s.node_times.size(), s.nodes.empty() ? 0 : s.nodes.size() + 1,
                 "one more than the rows of 'nodes', or none without nodes");
  require_length(what, "z", s.z.size(), s.t.size(), "one row per entry of 't'");
  require_length(what, "hamiltonian", s.hamiltonian.size(), s.t.size(), "one per entry of 't'");
}

void check(const Result& r, const std::string& what) {
  try {
    r.check();
  } catch (const InvalidArgument& e) {
    throw InvalidArgument(what + ": " + e.what());
  }
}

void check(const CollocationResult& c, const std::string& what) {
  // The mesh has N + 1 points and N midpoints, or nothing (a failed solve, or the hybrid's
  // collocation, whose trajectory is not kept). interval_error is per interval of the final
  // mesh but outlives the trajectory in the hybrid's result, so it is not checked against t.
  const char* per_point = "one per mesh point, as in 't'";
  const char* per_midpoint = "one per midpoint, as in 't_mid'";
  require_length(what, "x", c.x.size(), c.t.size(), per_point);
  require_length(what, "u", c.u.size(), c.t.size(), per_point);
  require_length(what, "lambda", c.lambda.size(), c.t.size(), per_point);
  require_length(what, "t_mid", c.t_mid.size(), c.t.empty() ? 0 : c.t.size() - 1,
                 "one fewer than 't', or none without a mesh");
  require_length(what, "x_mid", c.x_mid.size(), c.t_mid.size(), per_midpoint);
  require_length(what, "u_mid", c.u_mid.size(), c.t_mid.size(), per_midpoint);
}

// -- the codec ----------------------------------------------------------------------------

/// Each member type's conversion: to_py writes, from_py reads and checks type, shape and
/// range. Members of one struct, which can call each other whatever their order.
struct Codec {
  using FloatArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

  /// A number, bool or str as itself, an enum as its integer value.
  template <typename V,
            std::enable_if_t<std::is_scalar_v<V> || std::is_same_v<V, std::string>, int> = 0>
  static py::object to_py(const V& v) {
    if constexpr (std::is_enum_v<V>) {
      return py::int_(static_cast<int>(v));
    } else {
      return py::cast(v);
    }
  }

  /// An optional number (a limit) as a float, or None when unset.
  static py::object to_py(const std::optional<double>& v) {
    return v ? py::object(py::float_(*v)) : py::object(py::none());
  }

  /// A std::vector<double> or a fixed-size Eigen vector, as a 1-D array.
  template <typename V,
            std::enable_if_t<std::is_same_v<decltype(std::declval<V&>().data()), double*>, int> = 0>
  static py::object to_py(const V& v) {
    return py::array_t<double>(static_cast<py::ssize_t>(v.size()), v.data());
  }

  /// Shape (len(rows), N), C order.
  template <int N>
  static py::object to_py(const std::vector<Eigen::Matrix<double, N, 1>>& rows) {
    py::array_t<double> out({static_cast<py::ssize_t>(rows.size()), static_cast<py::ssize_t>(N)});
    for (std::size_t i = 0; i < rows.size(); ++i) {
      std::copy_n(rows[i].data(), N, out.mutable_data(static_cast<py::ssize_t>(i)));
    }
    return std::move(out);
  }

  template <typename T, typename = Table<T>>
  static py::object to_py(const T& record) {
    py::dict out;
    std::apply([&](const auto&... f) { ((out[f.name] = to_py(std::invoke(f.get, record))), ...); },
               table(kTag<T>));
    return std::move(out);
  }

  /// An optional record as the dict of its fields, or None when unset.
  template <typename T, typename = Table<T>>
  static py::object to_py(const std::optional<T>& record) {
    return record ? to_py(*record) : py::object(py::none());
  }

  template <typename T, typename = Table<T>>
  static py::object to_py(const std::vector<T>& records) {
    py::tuple out(records.size());
    for (std::size_t i = 0; i < records.size(); ++i) out[i] = to_py(records[i]);
    return std::move(out);
  }

  template <typename V, std::enable_if_t<std::is_arithmetic_v<V>, int> = 0>
  static void from_py(py::handle h, V& out, const Where& w) {
    if constexpr (std::is_same_v<V, bool>) {
      if (!PyBool_Check(h.ptr())) w.fail("must be a bool, got " + type_name(h));
      out = h.ptr() == Py_True;
    } else {
      const std::string rule = std::is_integral_v<V> ? "must be an int" : "must be a float";
      // bool is an int in Python but never a number in a state.
      if (PyBool_Check(h.ptr())) w.fail(rule + ", got bool");
      try {
        out = h.cast<V>();
      } catch (const py::cast_error&) {
        w.fail(rule + ", got " + type_name(h));
      }
    }
  }

  static void from_py(py::handle h, std::optional<double>& out, const Where& w) {
    if (h.is_none()) {
      out.reset();
      return;
    }
    double value = 0.0;
    from_py(h, value, w);
    out = value;
  }

  static void from_py(py::handle h, std::string& out, const Where& w) {
    if (!py::isinstance<py::str>(h)) w.fail("must be a str, got " + type_name(h));
    out = h.cast<std::string>();
  }

  static constexpr int last(Status) { return static_cast<int>(kLastStatus); }
  static constexpr int last(Lmm) { return static_cast<int>(Lmm::Bdf); }
  static constexpr int last(Corrector) { return static_cast<int>(Corrector::FixedPoint); }
  static constexpr int last(Method) { return static_cast<int>(Method::Hybrid); }

  /// An enum stored as its integer value, in [0, last].
  template <typename E, std::enable_if_t<std::is_enum_v<E>, int> = 0>
  static void from_py(py::handle h, E& out, const Where& w) {
    int value = 0;
    from_py(h, value, w);
    if (value < 0 || value > last(E{})) {
      w.fail("must be in [0, " + std::to_string(last(E{})) + "], got " + std::to_string(value));
    }
    out = static_cast<E>(value);
  }

  static FloatArray float_array(py::handle h, int ndim, const Where& w) {
    const std::string rule = "must be a " + std::to_string(ndim) + "-D float array";
    FloatArray a = FloatArray::ensure(h);  // NULL (error cleared) when not convertible
    if (!a) w.fail(rule + ", got " + type_name(h));
    if (a.ndim() != ndim) w.fail(rule + ", got " + std::to_string(a.ndim()) + " dimension(s)");
    return a;
  }

  static void from_py(py::handle h, std::vector<double>& out, const Where& w) {
    const FloatArray a = float_array(h, 1, w);
    out.assign(a.data(), a.data() + a.shape(0));
  }

  template <int N>
  static void from_py(py::handle h, Eigen::Matrix<double, N, 1>& out, const Where& w) {
    const FloatArray a = float_array(h, 1, w);
    if (a.shape(0) != N) {
      w.fail("must have " + std::to_string(N) + " entries, got " + std::to_string(a.shape(0)));
    }
    out = Eigen::Map<const Eigen::Matrix<double, N, 1>>(a.data());
  }

  /// A 2-D float array of shape (n, N), as n vectors.
  template <int N>
  static void from_py(py::handle h, std::vector<Eigen::Matrix<double, N, 1>>& out, const Where& w) {
    const FloatArray a = float_array(h, 2, w);
    if (a.shape(1) != N) {
      w.fail("must have shape (n, " + std::to_string(N) + "), got (" + std::to_string(a.shape(0)) +
             ", " + std::to_string(a.shape(1)) + ")");
    }
    out.resize(static_cast<std::size_t>(a.shape(0)));
    for (std::size_t i = 0; i < out.size(); ++i) {
      out[i] = Eigen::Map<const Eigen::Matrix<double, N, 1>>(a.data() + i * N);
    }
  }

  template <typename T, typename = Table<T>>
  static void from_py(py::handle h, T& out, const Where& w) {
    out = read<T>(h, w.nested(), w.version);
  }

  template <typename T, typename = Table<T>>
  static void from_py(py::handle h, std::optional<T>& out, const Where& w) {
    if (h.is_none()) {
      out.reset();
    } else {
      out = read<T>(h, w.nested(), w.version);
    }
  }

  template <typename T, typename = Table<T>>
  static void from_py(py::handle h, std::vector<T>& out, const Where& w) {
    if (!py::isinstance<py::tuple>(h)) w.fail("must be a tuple, got " + type_name(h));
    const auto items = py::reinterpret_borrow<py::tuple>(h);
    out.clear();
    for (std::size_t i = 0; i < items.size(); ++i) {
      out.push_back(read<T>(items[i], w.nested() + "[" + std::to_string(i) + "]", w.version));
    }
  }

  /// A record from its state. `version`: the state's format version, or kTop for a state not
  /// nested in another, whose version is read from it.
  template <typename T>
  static T read(py::handle state, const std::string& what, int version) {
    const py::dict named = named_fields<T>(state, what, version);
    const auto field = [&](const auto& f, auto value) {
      if (named.contains(f.name)) from_py(named[f.name], value, Where{what, version, f.name});
      return value;
    };
    T out = std::apply(
        [&](const auto&... f) {
          if constexpr (std::is_same_v<T, Problem>) {
            const Problem paper;                                        // the defaults
            std::tuple values{field(f, std::invoke(f.get, paper))...};  // braced: in table order
            try {
              return std::make_from_tuple<Problem>(std::move(values));
            } catch (const InvalidArgument& e) {
              throw InvalidArgument(what + ": " + e.what());
            }
          } else {
            T record;  // the defaults, then each field in table order
            ((record.*(f.get) = field(f, record.*(f.get))), ...);
            return record;
          }
        },
        table(kTag<T>));
    complete(out, named);
    check(out, what);
    return out;
  }

  static constexpr int kTop = -1;

  /// A state as a dict of fields: a version-0 tuple with its entries named, or a dict whose
  /// every key names a field but, at the top, the version (kTop: set to the state's).
  template <typename T>
  static py::dict named_fields(py::handle state, const std::string& what, int& version) {
    const bool top = version == kTop;
    const auto names =
        std::apply([](const auto&... f) { return std::array{f.name...}; }, table(kTag<T>));
    if (version == 0 || (top && py::isinstance<py::tuple>(state))) {
      version = 0;
      const bool is_tuple = py::isinstance<py::tuple>(state);
      const std::size_t count = kVersion0Fields<T>;
      if (!is_tuple || py::len(state) != count) {
        throw InvalidArgument(what + " must be a tuple of " + std::to_string(count) +
                              " fields, got " +
                              (is_tuple ? std::to_string(py::len(state)) : type_name(state)));
      }
      py::dict named;
      for (std::size_t i = 0; i < count; ++i) named[names[i]] = state[py::int_(i)];
      return named;
    }
    if (!py::isinstance<py::dict>(state)) {
      throw InvalidArgument(what + " must be a dict of named fields, got " + type_name(state));
    }
    const auto named = py::reinterpret_borrow<py::dict>(state);
    if (top) version = version_of(named, what);
    for (const auto& item : named) {
      const std::string key = py::str(item.first);
      if (!py::isinstance<py::str>(item.first) ||
          (!(top && key == kVersionKey) &&
           std::find(names.begin(), names.end(), key) == names.end())) {
        throw InvalidArgument(what + ": unknown field " + py::repr(item.first).cast<std::string>());
      }
    }
    return named;
  }

  static int version_of(const py::dict& state, const std::string& what) {
    if (!state.contains(kVersionKey)) throw InvalidArgument(what + " has no '__version__'");
    const Where where{what, kVersion, kVersionKey};
    int version = 0;
    from_py(state[kVersionKey], version, where);
    if (version > kVersion) {
      where.fail("is " + std::to_string(version) + ", newer than the " + std::to_string(kVersion) +
                 " this build reads: load it with a newer ballbeam-cpp");
    }
    if (version < 1) where.fail("must be >= 1 in a dict, got " + std::to_string(version));
    return version;
  }
};

}  // namespace

template <typename T>
py::dict pickle_state(const T& value) {
  py::dict state;
  state[kVersionKey] = kVersion;
  state.attr("update")(Codec::to_py(value));
  return state;
}

template <typename T>
T from_pickle_state(const py::object& state) {
  // The name the bindings gave the type: "ShootingResult state".
  const auto what = py::str(py::type::of<T>().attr("__name__")).cast<std::string>() + " state";
  return Codec::read<T>(state, what, Codec::kTop);
}

#define PICKLED(Type)                          \
  template py::dict pickle_state(const Type&); \
  template Type from_pickle_state(const py::object&);
PICKLED(Problem)
PICKLED(Solution)
PICKLED(CollocationResult)
PICKLED(HybridResult)
PICKLED(Result)
#undef PICKLED

}  // namespace ballbeam::bindings
