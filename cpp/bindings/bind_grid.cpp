#include "arrays.hpp"
#include "ballbeam/grid.hpp"
#include "pybind.hpp"

namespace ballbeam::bindings {

void bind_grid(py::module_& m) {
  m.def(
      "uniform_grid", [](double T, int points) { return to_array(uniform_grid(T, points)); },
      py::arg("T"), py::arg("points"), R"doc(
The uniform grid ``t_i = T i / (points - 1)`` with the last point ``T`` exactly.

The grid of shooting's nodes and output, collocation's starting mesh and the simulation's
output. Raises ValueError for fewer than 2 points.
)doc");
  m.def("automatic_output_points", &automatic_output_points, py::arg("T"),
        "Points of an automatic output grid on [0, T]: ceil(50 T) + 1 in [201, 20001].");
}

}  // namespace ballbeam::bindings
