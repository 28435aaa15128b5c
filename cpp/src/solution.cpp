#include "ballbeam/solution.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"

namespace ballbeam {

void Solution::discard_answer() {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  z0.setConstant(nan);
  cost = boundary_residual = hamiltonian_spread = nan;
  node_times.clear();
  nodes.clear();
  t.clear();
  z.clear();
  hamiltonian.clear();
}

std::vector<Vec8> Solution::evaluate(const std::vector<double>& times) const {
  if (nodes.empty() || node_times.size() != nodes.size() + 1) {
    throw InvalidArgument("this solution has no trajectory to evaluate: " + message);
  }
  const double T = node_times.back();
  for (double t : times) {
    if (!std::isfinite(t) || t < 0.0 || t > T) {
      throw InvalidArgument("t must be finite and in [0, " + std::to_string(T) + "], got " +
                            std::to_string(t));
    }
  }
  std::vector<std::size_t> order(times.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return times[a] < times[b]; });

  std::vector<Vec8> out(times.size());
  IntegratorSettings plain = integrator;
  plain.sensitivities = false;
  plain.quadrature = false;
  Integrator flow(problem, plain);
  const int n_seg = segments();
  std::size_t i = 0;
  std::vector<double> seg_times;
  while (i < order.size()) {
    // Segment k holds [t_k, t_{k+1}); the last one also holds T.
    const double t = times[order[i]];
    const int k = static_cast<int>(locate(node_times, t).k);
    std::size_t j = i;
    seg_times.clear();
    while (j < order.size() && (k == n_seg - 1 || times[order[j]] < node_times[k + 1])) {
      seg_times.push_back(times[order[j]]);
      ++j;
    }
    SegmentRequest req;
    req.t0 = node_times[k];
    req.t1 = seg_times.back();
    req.z0 = nodes[k];
    req.output_times = seg_times.data();
    req.n_output = static_cast<int>(seg_times.size());
    const SegmentResult res = flow.integrate(req);
    if (!res.ok) throw Error("dense output failed: " + res.message);
    for (std::size_t m = 0; m < seg_times.size(); ++m) out[order[i + m]] = res.outputs[m];
    i = j;
  }
  return out;
}

}  // namespace ballbeam
