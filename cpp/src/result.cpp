#include "ballbeam/result.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <utility>

#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/options.hpp"

namespace ballbeam {
namespace {

/// max |H(t) - H(0)|; NaN when an entry is NaN (a failed iterate's H may overflow) or there is
/// no grid.
double spread_of(const std::vector<double>& hamiltonian) {
  if (hamiltonian.empty()) return std::numeric_limits<double>::quiet_NaN();
  double spread = 0.0;
  for (double h : hamiltonian) {
    const double d = std::abs(h - hamiltonian.front());
    if (std::isnan(d)) return d;
    spread = std::max(spread, d);
  }
  return spread;
}

/// The fields every method's result has under the same name.
template <class Solved>
Result common(Method method, const Solved& solved, const Problem& problem) {
  Result r;
  r.method = method;
  r.status = solved.status;
  r.message = solved.message;
  r.problem = problem;
  r.z0 = solved.z0;
  r.cost = solved.cost;
  r.solve_time_s = solved.solve_time_s;
  return r;
}

/// The result of the Newton solve, whose trajectory moves into it. An extremal that failed
/// the Jacobi test is not an answer: its numbers are dropped as for any failed solve, and its
/// message says what it was.
Result from_shooting(Method method, Solution shooting) {
  if (shooting.status == Status::NotAMinimum) shooting.discard_answer();
  Result r = common(method, shooting, shooting.problem);
  r.hamiltonian_spread = shooting.hamiltonian_spread;
  r.t = std::move(shooting.t);
  r.z = std::move(shooting.z);
  r.hamiltonian = std::move(shooting.hamiltonian);
  r.u.reserve(r.z.size());
  for (const Vec8& z : r.z) r.u.push_back(optimal_control(r.problem, z));
  shooting.t.clear();
  shooting.z.clear();
  shooting.hamiltonian.clear();
  r.shooting = std::move(shooting);
  return r;
}

void require(bool ok, const std::string& what) {
  if (!ok) throw InvalidArgument("Result: " + what);
}

}  // namespace

Result make_result(Solution shooting) {
  return from_shooting(Method::Shooting, std::move(shooting));
}

Result make_result(CollocationResult collocation, const Problem& problem) {
  // A free-T answer's problem is the one at its optimal T, as shooting's is.
  const bool at_T_opt = problem.free_T() && collocation.converged();
  Result r = common(Method::Collocation, collocation,
                    at_T_opt ? problem.with_T(collocation.T_opt) : problem);
  r.t = collocation.t;
  r.u = collocation.u;
  const std::size_t n = std::min({r.t.size(), collocation.x.size(), collocation.lambda.size()});
  for (std::size_t k = 0; k < n; ++k) {
    Vec8 z;
    z << collocation.x[k], collocation.lambda[k];
    r.z.push_back(z);
    r.hamiltonian.push_back(hamiltonian(problem, z, r.u[k]));
  }
  r.hamiltonian_spread = spread_of(r.hamiltonian);
  r.collocation = std::move(collocation);
  return r;
}

Result make_result(HybridResult hybrid) {
  Result r = from_shooting(Method::Hybrid, std::move(hybrid.solution));
  r.collocation = std::move(hybrid.collocation);
  return r;
}

int Result::iterations() const {
  if (shooting) return shooting->iterations;
  return collocation ? collocation->ipopt_iterations : 0;
}

std::vector<Vec8> Result::evaluate(const std::vector<double>& times) const {
  if (shooting) return shooting->evaluate(times);
  // Collocation's mesh spans [0, T]; its evaluate() refuses a time outside it.
  if (collocation) return collocation->evaluate(problem, times);
  throw InvalidArgument("this result has no trajectory to evaluate: " + message);
}

void Result::check() const {
  require(z.size() == t.size(), "'z' must have one row per entry of 't'");
  require(u.size() == t.size(), "'u' must have one entry per entry of 't'");
  require(hamiltonian.size() == t.size(), "'hamiltonian' must have one entry per entry of 't'");
  const bool shoots = method != Method::Collocation;
  const bool collocates = method != Method::Shooting;
  require(shooting.has_value() == shoots, std::string("'shooting' must be ") +
                                              (shoots ? "set" : "None") + " for method " +
                                              method_name(method));
  require(collocation.has_value() == collocates, std::string("'collocation' must be ") +
                                                     (collocates ? "set" : "None") +
                                                     " for method " + method_name(method));
}

std::vector<Vec8> warm_start_nodes(const Result& guess, const Problem& problem, int segments) {
  if (!guess.converged()) {
    throw InvalidArgument("initial_guess must be a converged Solution (or node values)");
  }
  if (guess.problem.T() != problem.T()) {
    throw InvalidArgument(
        "initial_guess must solve a problem with T = " + format_number(problem.T()) +
        ", got a solution for T = " + format_number(guess.problem.T()));
  }
  const int own = guess.shooting ? guess.shooting->segments() : 0;
  std::vector<double> times;
  if (own > 0 && (segments == 0 || segments == own)) {
    times = guess.shooting->node_times;
  } else {
    const int fallback = own > 0 ? own : guess.collocation ? guess.collocation->intervals : 1;
    times =
        uniform_grid(problem.T(), (segments > 0 ? segments : std::min(fallback, kMaxSegments)) + 1);
  }
  times.pop_back();
  std::vector<Vec8> nodes = guess.evaluate(times);
  nodes.front().head<4>() = problem.x0();
  return nodes;
}

}  // namespace ballbeam
