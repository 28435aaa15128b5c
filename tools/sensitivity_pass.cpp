/**
 * @file sensitivity_pass.cpp
 * @brief What one CVODES forward-sensitivity pass costs, against a whole shooting solve.
 *
 * The shooting design takes its Newton matrix from CVODES's forward sensitivities, and a solve
 * declares convergence only after at least one such pass (docs/design-shooting.md). That pass
 * is therefore a floor under the solve's time. This program measures it on the cases of
 * tools/bench.py: each is solved at tol 1e-12 to get its trajectory, then one sensitivity pass
 * is timed over uniform meshes of N segments through that trajectory (the best of five), for
 * both CVODES correctors and two Jacobian tolerances, with the relative error of the blocks
 * G_k against a pass at 1e-12, and beside it one residual pass of the RKF78 flow at 1e-12 (what
 * a Newton iteration integrates at the default tol 1e-10). Built with the C++ tests
 * (build/ctest/tools/sensitivity_pass); it prints markdown tables.
 *
 * Usage: sensitivity_pass [case ...]   case: paper, hard6, hard20 (default: all three)
 */
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "ballbeam/flow.hpp"
#include "ballbeam/integrator.hpp"
#include "ballbeam/shooting.hpp"

namespace {

using ballbeam::Mat8;
using ballbeam::Problem;
using ballbeam::Solution;
using ballbeam::Vec4;
using Clock = std::chrono::steady_clock;

constexpr int kRepeats = 5;

struct Case {
  std::string name;
  Problem problem;
};

std::vector<Case> cases() {
  Vec4 x0, Q;
  x0 << -3.0, 0.5, 0.3, -0.5;
  Q << 10.0, 1.0, 10.0, 1.0;
  return {{"paper", Problem()},
          {"hard6", Problem(0.7143, 9.81, 6.0, x0, Vec4::Zero(), Q, 0.1)},
          {"hard20", Problem(0.7143, 9.81, 20.0, x0, Vec4::Zero(), Q, 0.1)}};
}

/// One pass over the mesh of `n` segments through the reference trajectory.
struct Pass {
  bool ok = true;
  double ms = 0.0;
  long steps = 0;
  double g_error = 0.0;  ///< max over segments of |G_k - G_k,ref| / |G_k,ref| (Frobenius)
};

template <class Integration>
Pass time_pass(Integration& integration, const Solution& ref, int n, bool sensitivities,
               const std::vector<Mat8>& g_ref) {
  const int stride = (static_cast<int>(ref.t.size()) - 1) / n;
  Pass best;
  best.ms = 1e300;
  for (int r = 0; r < kRepeats; ++r) {
    Pass pass;
    const auto start = Clock::now();
    for (int k = 0; k < n; ++k) {
      ballbeam::SegmentRequest req;
      req.t0 = ref.t[static_cast<std::size_t>(k * stride)];
      req.t1 = ref.t[static_cast<std::size_t>((k + 1) * stride)];
      req.z0 = ref.z[static_cast<std::size_t>(k * stride)];
      req.sensitivities = sensitivities;
      const ballbeam::SegmentResult res = integration.integrate(req);
      pass.ok = pass.ok && res.ok;
      pass.steps += res.steps;
      if (sensitivities && !g_ref.empty()) {
        const Mat8& g = g_ref[static_cast<std::size_t>(k)];
        pass.g_error = std::max(pass.g_error, (res.G - g).norm() / g.norm());
      }
    }
    pass.ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    if (pass.ms < best.ms) best = pass;
  }
  return best;
}

ballbeam::IntegratorSettings cvodes(double tol, ballbeam::Corrector corrector) {
  ballbeam::IntegratorSettings settings;
  settings.rtol = settings.atol = tol;
  settings.corrector = corrector;
  settings.quadrature = false;
  settings.max_steps = 20000;  // a failing pass ends quickly (a good one takes under 3000)
  return settings;
}

std::vector<Mat8> reference_blocks(const Problem& p, const Solution& ref, int n) {
  ballbeam::Integrator integ(p, cvodes(1e-12, ballbeam::Corrector::Newton));
  const int stride = (static_cast<int>(ref.t.size()) - 1) / n;
  std::vector<Mat8> g(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    ballbeam::SegmentRequest req;
    req.t0 = ref.t[static_cast<std::size_t>(k * stride)];
    req.t1 = ref.t[static_cast<std::size_t>((k + 1) * stride)];
    req.z0 = ref.z[static_cast<std::size_t>(k * stride)];
    req.sensitivities = true;
    g[static_cast<std::size_t>(k)] = integ.integrate(req).G;
  }
  return g;
}

std::string cell(const Pass& p, bool with_error) {
  char buf[96];
  if (!p.ok) return "fails (" + std::to_string(p.steps) + " steps)";
  if (with_error) {
    std::snprintf(buf, sizeof buf, "%.2f ms, %ld steps, G err %.0e", p.ms, p.steps, p.g_error);
  } else {
    std::snprintf(buf, sizeof buf, "%.3f ms, %ld steps", p.ms, p.steps);
  }
  return buf;
}

void report(const Case& c) {
  const Problem& p = c.problem;
  // The default solve, as bench.py times it, for scale.
  ballbeam::ShootingOptions defaults;
  double solve_ms = 1e300;
  Solution solved;
  for (int r = 0; r < kRepeats; ++r) {
    solved = ballbeam::solve_shooting(p, defaults);
    solve_ms = std::min(solve_ms, solved.solve_time_s * 1e3);
  }
  std::printf(
      "\n### %s (T = %g)\n\nDefault solve (tol 1e-10): %.2f ms, %s, %d Newton iterations, "
      "%d segments.\n\n",
      c.name.c_str(), p.T(), solve_ms, ballbeam::status_name(solved.status), solved.iterations,
      solved.segments());
  ballbeam::ShootingOptions tight;
  tight.tol = 1e-12;
  tight.output_points = static_cast<int>(p.T() * 160.0) + 1;  // divisible by every N below
  const Solution ref = ballbeam::solve_shooting(p, tight);
  if (!ref.converged()) {
    std::printf("reference solve failed: %s\n", ref.message.c_str());
    return;
  }
  std::printf(
      "| N | fixed point, jtol 1e-3 | fixed point, jtol 1e-5 | Newton, jtol 1e-3 | "
      "Newton, jtol 1e-5 | RKF78 residual pass, 1e-12 |\n|---|---|---|---|---|---|\n");
  for (int n : {10, 20, 40, 80, 160}) {
    const std::vector<Mat8> g_ref = reference_blocks(p, ref, n);
    std::printf("| %d |", n);
    for (ballbeam::Corrector corrector :
         {ballbeam::Corrector::FixedPoint, ballbeam::Corrector::Newton}) {
      for (double jtol : {1e-3, 1e-5}) {
        ballbeam::Integrator integ(p, cvodes(jtol, corrector));
        std::printf(" %s |", cell(time_pass(integ, ref, n, true, g_ref), true).c_str());
      }
    }
    ballbeam::FlowSettings fs;
    fs.rtol = fs.atol = 1e-12;
    ballbeam::Flow flow(p, fs);
    std::printf(" %s |\n", cell(time_pass(flow, ref, n, false, {}), false).c_str());
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> wanted(argv + 1, argv + argc);
  for (const Case& c : cases()) {
    if (wanted.empty() || std::find(wanted.begin(), wanted.end(), c.name) != wanted.end()) {
      report(c);
    }
  }
  return 0;
}
