#include <string>
#include <tuple>

#include "arrays.hpp"
#include "ballbeam/controllers.hpp"
#include "ballbeam/error.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {
namespace {

/// What a gains argument must be: "must be 4 finite numbers (k1, k2, k3, k4)".
std::string gains_rule(const GainTable& table) {
  std::string names;
  for (const GainSpec& gain : table) names += (names.empty() ? "" : ", ") + std::string(gain.name);
  return "must be 4 finite numbers (" + names + ")";
}

/// Four real numbers from Python; the settings' validate() then names a non-finite one.
Vec4 gains_of(const py::handle& value, const std::string& controller, const GainTable& table) {
  const std::string name = controller + " gains";
  const std::string rule = gains_rule(table);
  const py::array_t<double> a = real_array(value, name, rule);
  if (a.ndim() != 1 || a.shape(0) != 4) {
    throw InvalidArgument(name + " " + rule + ", got " + py::repr(value).cast<std::string>());
  }
  return Vec4(a.data()[0], a.data()[1], a.data()[2], a.data()[3]);
}

/// A Vec4 as a tuple of 4 floats (typed so in the stubs).
std::tuple<double, double, double, double> tuple_of(const Vec4& v) {
  return {v[0], v[1], v[2], v[3]};
}

/// What one controller's settings binding needs: its names, gain table and its one number
/// besides the gains.
template <class Settings>
struct SettingsBinding {
  const char* class_name;
  const char* controller;  ///< as the messages name it
  const GainTable& table;
  double Settings::*extra;
  const char* extra_name;
  const char* extra_doc;
  const char* doc;
};

template <class Settings>
void bind_settings(py::module_& m, const SettingsBinding<Settings>& b) {
  const std::tuple<std::string, std::string, std::string, std::string> names{
      b.table[0].name, b.table[1].name, b.table[2].name, b.table[3].name};
  const std::string controller = b.controller;
  const GainTable& table = b.table;
  const auto extra = b.extra;
  const std::string extra_name = b.extra_name;
  const std::string class_name = b.class_name;
  py::class_<Settings>(m, b.class_name, b.doc)
      .def(py::init([controller, &table, extra](const py::object& gains, double value) {
             Settings s;
             if (!gains.is_none()) s.gains = gains_of(gains, controller, table);
             s.*extra = value;
             s.validate();
             return s;
           }),
           py::arg("gains") = py::none(), py::arg(b.extra_name) = Settings{}.*extra)
      .def_property_readonly(
          "gains", [](const Settings& s) { return tuple_of(s.gains); },
          "The gains, in the order of gain_names.")
      .def_property_readonly(
          b.extra_name, [extra](const Settings& s) { return s.*extra; }, b.extra_doc)
      .def_property_readonly_static(
          "gain_names", [names](const py::object&) { return names; }, "The gains' names.")
      .def("__repr__", [class_name, extra, extra_name](const Settings& s) {
        std::string gains;
        for (int i = 0; i < 4; ++i) gains += (i ? ", " : "") + format_number(s.gains[i]);
        return class_name + "(gains=(" + gains + "), " + extra_name + "=" +
               format_number(s.*extra) + ")";
      });
}

}  // namespace

void bind_literature_controllers(py::module_& m) {
  bind_settings<HauserSettings>(
      m, {"HauserSettings", "hauser", kHauserGains, &HauserSettings::cos_min, "cos_min",
          "Smallest |cos x3| the law divides by, in (0, 1].",
          "Gains (k1, k2, k3, k4) and cos_min of hauser; checked when made (ValueError)."});
  bind_settings<CascadePdSettings>(
      m, {"CascadePdSettings", "cascade-pd", kCascadePdGains, &CascadePdSettings::theta_ref_max,
          "theta_ref_max", "Largest |theta_ref| of the outer loop, rad, > 0.",
          "Gains (kp_r, kd_r, kp_t, kd_t) and theta_ref_max of cascade_pd; checked when made "
          "(ValueError)."});
  m.def(
      "hauser_coordinates",
      [](const Problem& problem, const Eigen::Ref<const Eigen::VectorXd>& x) {
        return hauser_coordinates(problem, to_vec4(x, "x"));
      },
      py::arg("problem"), py::arg("x"),
      "hauser's approximate coordinates psi(x) = (x1, x2, -c sin x3, -c cos x3 x4), "
      "c = alpha beta.");
  m.def("hauser", &hauser, py::arg("problem"),
        py::arg_v("settings", HauserSettings{}, "HauserSettings()"),
        R"doc(
Hauser, Sastry & Kokotovic's approximate input-output linearisation (IEEE TAC 37(3), 1992).

``u = (c sin x3 x4^2 - v) / (c cos_c x3)`` with ``v = -k . (psi(x) - psi(xf))``,
``c = alpha beta``, ``psi`` from :func:`hauser_coordinates` and ``cos_c x3`` the cosine moved
to ``|cos_c x3| >= cos_min``, its sign kept. Unsaturated: the simulation saturates it.
)doc");
  m.def("cascade_pd", &cascade_pd, py::arg("problem"),
        py::arg_v("settings", CascadePdSettings{}, "CascadePdSettings()"), R"doc(
The cascade PD of teaching labs, in the deviations ``e = x - xf``.

``theta_ref = clip((kp_r e1 + kd_r e2) / (alpha beta), +-theta_ref_max)`` and
``u = kp_t (theta_ref - e3) - kd_t e4``. Unsaturated: the simulation saturates it.
)doc");
}

}  // namespace ballbeam::bindings
