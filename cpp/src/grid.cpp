#include "ballbeam/grid.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "ballbeam/error.hpp"

namespace ballbeam {

std::vector<double> uniform_grid(double T, int points) {
  if (points < 2) {
    throw InvalidArgument("a uniform grid needs at least 2 points, got " + std::to_string(points));
  }
  std::vector<double> t(static_cast<std::size_t>(points));
  for (int i = 0; i < points; ++i) t[static_cast<std::size_t>(i)] = T * i / (points - 1);
  t.back() = T;
  return t;
}

int automatic_output_points(double T) {
  const double n = std::ceil(50.0 * T) + 1.0;
  return static_cast<int>(std::clamp(n, 201.0, static_cast<double>(kMaxAutomaticOutputPoints)));
}

GridPosition locate(const std::vector<double>& t, double time) {
  time = std::clamp(time, t.front(), t.back());
  const auto it = std::upper_bound(t.begin(), t.end(), time);
  std::size_t k = static_cast<std::size_t>(it - t.begin());
  k = std::min(k == 0 ? 0 : k - 1, t.size() - 2);
  const double h = t[k + 1] - t[k];
  return {k, (time - t[k]) / h, h};
}

}  // namespace ballbeam
