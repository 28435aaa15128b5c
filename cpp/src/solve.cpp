#include "ballbeam/solve.hpp"

#include <string>
#include <utility>

#include "ballbeam/hybrid.hpp"
#include "ballbeam/stop.hpp"

namespace ballbeam {
namespace {

/// Shooting, and the direct method's minimum when shooting's extremal fails the Jacobi test.
Result shoot_to_a_minimum(const Problem& problem, const ShootingOptions& shooting,
                          const CollocationOptions& collocation, StopCondition& stop) {
  Solution first = solve_shooting(problem, shooting, stop);
  if (first.status != Status::NotAMinimum || stop.stopped()) return make_result(std::move(first));
  const std::string found = "shooting: " + first.message;
  // The collocation seed first (cheap, from COLNEW's straight-line start), then the direct
  // method proper, which minimises J.
  ShootingOptions seeded = shooting;
  seeded.initial_nodes.clear();
  seeded.segments = 0;  // the seed grades its own mesh
  seeded.collocation_start = true;
  Solution second = solve_shooting(problem, seeded, stop);
  if (second.converged() || stop.stopped()) {
    second.message += "; the minimum, after " + found;
    second.solve_time_s += first.solve_time_s;
    return make_result(std::move(second));
  }
  ShootingOptions polish = shooting;
  polish.initial_nodes.clear();
  HybridResult direct = solve_hybrid(problem, polish, collocation, stop);
  const double time = first.solve_time_s + second.solve_time_s + direct.solution.solve_time_s;
  if (direct.solution.converged()) {
    direct.solution.message =
        direct.solution.message + "; the minimum from collocation, after " + found;
    direct.solution.solve_time_s = time;
    return make_result(std::move(direct));
  }
  first.message = found + "; the direct method found no minimum either: " + direct.solution.message;
  first.solve_time_s = time;
  return make_result(std::move(first));
}

}  // namespace

Result solve(const Problem& problem, Method method, const ShootingOptions& shooting,
             const CollocationOptions& collocation) {
  if (method == Method::Collocation) {
    return make_result(solve_collocation(problem, collocation), problem);
  }
  collocation.validate();
  StopCondition stop = stop_condition_of(shooting);
  if (method == Method::Hybrid) {
    return make_result(solve_hybrid(problem, shooting, collocation, stop));
  }
  return shoot_to_a_minimum(problem, shooting, collocation, stop);
}

}  // namespace ballbeam
