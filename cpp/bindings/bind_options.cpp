#include <map>
#include <string>
#include <utility>

#include "ballbeam/options.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {
namespace {

const char* scope_name(OptionScope scope) {
  return scope == OptionScope::Shooting ? "shooting" : "collocation";
}

const char* kind_name(OptionKind kind) {
  switch (kind) {
    case OptionKind::Real:
      return "real";
    case OptionKind::Integer:
      return "integer";
    case OptionKind::Flag:
      break;
  }
  return "flag";
}

py::object text_or_none(const char* text) {
  return text != nullptr ? py::object(py::str(text)) : py::object(py::none());
}

py::dict as_dict(const OptionSpec& spec) {
  py::dict d;
  d["name"] = spec.name;
  d["scope"] = scope_name(spec.scope);
  d["kind"] = kind_name(spec.kind);
  d["default"] = spec.default_value;
  d["lowest"] = spec.lowest;
  d["highest"] = spec.highest;
  d["lowest_open"] = spec.lowest_open;
  d["unset"] = text_or_none(spec.unset);
  d["unit"] = text_or_none(spec.unit);
  d["doc"] = spec.doc;
  d["range_text"] = spec.range_text();
  d["rule"] = spec.rule();
  return d;
}

}  // namespace

const char* option_doc(OptionScope scope, const char* name) {
  // pybind11 keeps a pointer to a member's docstring: the texts live as long as the module.
  static std::map<std::pair<OptionScope, std::string>, std::string> docs;
  const OptionSpec& spec = option_spec(scope, name);
  std::string& doc = docs[{scope, name}];
  if (doc.empty()) doc = std::string(spec.doc) + "; " + spec.rule() + ".";
  return doc.c_str();
}

void bind_options(py::module_& m) {
  m.def(
      "option_table",
      [] {
        py::list table;
        for (const OptionSpec& spec : kOptionTable) table.append(as_dict(spec));
        return table;
      },
      R"doc(
The solvers' numeric options, each declared once in the core (options.hpp).

Returns
-------
list of dict
    One dict per option, shooting's first: ``name``, ``scope`` ("shooting" or
    "collocation": the options struct), ``kind`` ("real", "integer" or "flag"), ``default``,
    ``lowest``, ``highest`` (inf: no upper bound), ``lowest_open``, ``unset`` (what the value 0
    means when it is outside the range, e.g. "automatic"; None: 0 is not special), ``unit``,
    ``doc`` (one line), ``range_text`` ("an integer in [1, 20000]") and ``rule`` (the core's
    message: "must be 0 (automatic) or an integer in [1, 20000]").
)doc");
  m.def(
      "option_allows",
      [](const std::string& scope, const std::string& name, double value) {
        for (const OptionSpec& spec : kOptionTable) {
          if (scope == scope_name(spec.scope) && name == spec.name) return spec.allows(value);
        }
        throw py::key_error(scope + "." + name);
      },
      py::arg("scope"), py::arg("name"), py::arg("value"),
      "Whether the core accepts ``value`` for the option (0 included where it is ``unset``).");
}

}  // namespace ballbeam::bindings
