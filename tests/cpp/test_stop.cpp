// Stopping solves from outside: max_time, a cancel token set from another thread, a hook;
// and the iteration limits, each reported as its own status.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "ballbeam/collocation.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/hybrid.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/stop.hpp"

namespace bb = ballbeam;

namespace {

/// A hard problem: far initial state, heavy weights, long horizon. Shooting needs a
/// 183-segment mesh and about a second, collocation about 10 Ipopt iterations on 1600
/// intervals (about half a second), the hybrid about half a second.
bb::Problem hard() {
  return bb::Problem(0.7143, 9.81, 20.0, bb::Vec4(-3.0, 0.5, 0.3, -0.5), bb::Vec4::Zero(),
                     bb::Vec4(10.0, 1.0, 10.0, 1.0), 0.1);
}

/// A long shooting solve: from x0 = (6, 0, -0.75, 0) of the paper's problem (costates near
/// 1e6) the collocation seed needs a continuation in x0 and a graded mesh of 6228 intervals,
/// shooting 1038 segments: about 1.5 s in a Release build. (The map's unsolvable
/// (-6, 0, 1, 0), used before, now fails within about 0.1 s.)
bb::Problem slow_for_shooting() {
  return bb::Problem(0.7143, 9.81, 6.0, bb::Vec4(6.0, 0.0, -0.75, 0.0), bb::Vec4::Zero(),
                     bb::Vec4::Ones(), 1.0);
}

/// A condition whose hook fires at its n-th call (the n-th poll).
bb::StopCondition fire_at_poll(long n) {
  return bb::StopCondition(0.0, nullptr, [n, calls = 0L]() mutable { return ++calls >= n; });
}

/// Polls to fire at: the first three, then fractions of the `total` an uninterrupted solve
/// makes, to its last one.
std::vector<long> polls_to_fire_at(long total) {
  std::vector<long> n{1, 2, 3};
  for (const double fraction : {0.01, 0.1, 0.5}) {
    n.push_back(std::max(4L, static_cast<long>(fraction * static_cast<double>(total))));
  }
  n.push_back(total);
  return n;
}

void expect_no_answer(const bb::Solution& s) {
  EXPECT_TRUE(std::isnan(s.cost));
  EXPECT_TRUE(s.z0.array().isNaN().all());
  EXPECT_TRUE(std::isnan(s.boundary_residual));
  EXPECT_TRUE(std::isnan(s.hamiltonian_spread));
  EXPECT_TRUE(s.nodes.empty());
  EXPECT_TRUE(s.t.empty());
}

void expect_no_answer(const bb::CollocationResult& r) {
  EXPECT_TRUE(std::isnan(r.cost));
  EXPECT_TRUE(r.z0.array().isNaN().all());
  EXPECT_TRUE(std::isnan(r.max_defect));
  EXPECT_TRUE(r.t.empty());
  EXPECT_TRUE(r.x.empty());
  EXPECT_TRUE(r.lambda.empty());
}

/// Set `token` from another thread after `delay`.
class DelayedCancel {
 public:
  DelayedCancel(std::shared_ptr<bb::CancelToken> token, std::chrono::milliseconds delay)
      : thread_([token, delay] {
          std::this_thread::sleep_for(delay);
          token->set();
        }) {}
  ~DelayedCancel() { thread_.join(); }
  DelayedCancel(const DelayedCancel&) = delete;
  DelayedCancel& operator=(const DelayedCancel&) = delete;

 private:
  std::thread thread_;
};

}  // namespace

TEST(StopCondition, FiresOnceAndStaysFired) {
  bb::StopCondition never;
  EXPECT_FALSE(never.poll());
  EXPECT_FALSE(never.stopped());

  auto token = std::make_shared<bb::CancelToken>();
  bb::StopCondition cancelled(0.0, token, nullptr);
  EXPECT_FALSE(cancelled.poll());
  token->set();
  EXPECT_TRUE(cancelled.poll());
  EXPECT_EQ(cancelled.status(), bb::Status::Interrupted);
  EXPECT_EQ(cancelled.describe().rfind("cancelled after ", 0), 0u) << cancelled.describe();

  int calls = 0;
  bb::StopCondition hooked(std::numeric_limits<double>::infinity(), nullptr,
                           [&calls] { return ++calls >= 3; });
  EXPECT_FALSE(hooked.poll());
  EXPECT_FALSE(hooked.poll());
  EXPECT_TRUE(hooked.poll());
  EXPECT_TRUE(hooked.poll());  // sticky: the hook is not asked again
  EXPECT_EQ(calls, 3);
  EXPECT_EQ(hooked.status(), bb::Status::Interrupted);

  bb::StopCondition timed(1e-9, nullptr, nullptr);
  std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_TRUE(timed.poll());
  EXPECT_EQ(timed.status(), bb::Status::TimeLimit);
  EXPECT_EQ(timed.describe().rfind("time limit of 1e-09 s reached after ", 0), 0u)
      << timed.describe();
}

TEST(StopCondition, MaxTimeIsValidated) {
  EXPECT_NO_THROW(bb::validate_max_time(0.0));
  EXPECT_NO_THROW(bb::validate_max_time(std::numeric_limits<double>::infinity()));
  EXPECT_THROW(bb::validate_max_time(-1.0), bb::InvalidArgument);
  EXPECT_THROW(bb::validate_max_time(std::nan("")), bb::InvalidArgument);
  bb::ShootingOptions shooting;
  shooting.max_time = -0.5;
  EXPECT_THROW(bb::solve_shooting(bb::Problem{}, shooting), bb::InvalidArgument);
  bb::CollocationOptions collocation;
  collocation.max_time = std::nan("");
  EXPECT_THROW(bb::solve_collocation(bb::Problem{}, collocation), bb::InvalidArgument);
}

// Promptness, counted in work rather than timed: a solve polls its condition at least every
// kRhsCallsPerPoll right-hand-side evaluations (shooting) or every Ipopt iteration
// (collocation), and once a poll has fired it returns without further work. The hook below
// fires at the n-th poll, for n from the first poll to far into each solve; the solver must
// then stop (status Interrupted), having done no more work than n polls allow, and never
// poll again: no integration, Newton step, Ipopt iteration or later stage runs after the stop
// (on the way out the solver only reads the condition's sticky state). What this means in
// milliseconds is measured by tools/bench_interrupt.py (README).

TEST(Promptness, ShootingStopsWithinOnePollOfWork) {
  bb::StopCondition count;  // never fires
  ASSERT_TRUE(bb::solve_shooting(hard(), bb::ShootingOptions{}, count).converged());
  ASSERT_GT(count.polls(), 1000);  // about 6 400 (200 000 evaluations)
  for (const long n : polls_to_fire_at(count.polls())) {
    bb::StopCondition stop = fire_at_poll(n);
    const bb::Solution s = bb::solve_shooting(hard(), bb::ShootingOptions{}, stop);
    EXPECT_EQ(s.status, bb::Status::Interrupted) << "n = " << n << ": " << s.message;
    EXPECT_EQ(stop.polls(), n);
    // Both integrators poll at every kRhsCallsPerPoll-th evaluation of their right-hand side.
    EXPECT_LE(s.stats.rhs_evals, static_cast<long>(bb::kRhsCallsPerPoll) * n) << "n = " << n;
    expect_no_answer(s);
  }
}

TEST(Promptness, CollocationStopsAtTheIpoptIterationThatPolled) {
  // One poll before Ipopt starts, then one per iteration from iteration 0 (10 solve it).
  bb::StopCondition count;
  ASSERT_TRUE(bb::solve_collocation(hard(), bb::CollocationOptions{}, count).converged());
  ASSERT_GT(count.polls(), 5);
  for (const long n : polls_to_fire_at(count.polls())) {
    bb::StopCondition stop = fire_at_poll(n);
    const bb::CollocationResult r = bb::solve_collocation(hard(), bb::CollocationOptions{}, stop);
    EXPECT_EQ(r.status, bb::Status::Interrupted) << "n = " << n << ": " << r.message;
    EXPECT_EQ(stop.polls(), n);
    EXPECT_EQ(r.ipopt_iterations, std::max(0L, n - 2)) << "n = " << n;
    expect_no_answer(r);
  }
}

TEST(Promptness, TheHybridStopsInEitherStage) {
  // The coarse collocation takes the first few polls (one per Ipopt iteration), shooting the
  // rest (about 2 300).
  bb::StopCondition count;
  ASSERT_TRUE(bb::solve_hybrid(hard(), bb::ShootingOptions{}, bb::CollocationOptions{}, count)
                  .solution.converged());
  ASSERT_GT(count.polls(), 100);
  // To the very last poll, which relies on the coarse collocation being reproducible bit for
  // bit (its MUMPS ordering is AMD, see make_app): with SCOTCH's randomised ordering the
  // shooting stage's poll count moved by one or two between runs (2 347 against 2 348 in CI).
  for (const long n : polls_to_fire_at(count.polls())) {
    bb::StopCondition stop = fire_at_poll(n);
    const bb::HybridResult h =
        bb::solve_hybrid(hard(), bb::ShootingOptions{}, bb::CollocationOptions{}, stop);
    EXPECT_EQ(h.solution.status, bb::Status::Interrupted)
        << "n = " << n << ": " << h.solution.message;
    EXPECT_EQ(stop.polls(), n);
    expect_no_answer(h.solution);
  }
}

TEST(TimeLimit, StopsShootingWithNaNResults) {
  bb::ShootingOptions o;
  o.max_time = 0.05;
  const bb::Solution s = bb::solve_shooting(slow_for_shooting(), o);
  EXPECT_EQ(s.status, bb::Status::TimeLimit) << s.message;
  EXPECT_EQ(s.message.rfind("time limit of 0.05 s reached after ", 0), 0u) << s.message;
  // Where it stopped: on a shooting mesh, or in the collocation seed.
  EXPECT_TRUE(s.message.find(" segments") != std::string::npos ||
              s.message.find("collocation seed") != std::string::npos)
      << s.message;
  expect_no_answer(s);
  EXPECT_GE(s.solve_time_s, 0.05);  // the limit never fires early
}

TEST(TimeLimit, StopsCollocationWithNaNResults) {
  bb::CollocationOptions o;
  o.max_time = 0.01;
  const bb::CollocationResult r = bb::solve_collocation(hard(), o);
  EXPECT_EQ(r.status, bb::Status::TimeLimit) << r.message;
  EXPECT_NE(r.message.find("at Ipopt iteration"), std::string::npos) << r.message;
  EXPECT_EQ(r.ipopt_status_name, "User_Requested_Stop");
  expect_no_answer(r);
  EXPECT_LT(r.ipopt_iterations, 10);  // it converges in 10
}

TEST(Cancel, StopsMeshRefinementBetweenSolves) {
  // Count the polls of one solve on the starting mesh, then fire at the next one: the poll
  // before the first refined solve.
  bb::CollocationOptions o;
  o.intervals = 20;
  int polls = 0;
  o.interrupted = [&polls] {
    ++polls;
    return false;
  };
  ASSERT_TRUE(bb::solve_collocation(bb::Problem{}, o).converged());
  const int one_solve = polls;
  polls = 0;
  o.mesh_tol = 1e-9;  // far below the estimate on 20 intervals: refinement is needed
  o.interrupted = [&polls, one_solve] { return ++polls > one_solve; };
  const bb::CollocationResult r = bb::solve_collocation(bb::Problem{}, o);
  EXPECT_EQ(r.status, bb::Status::Interrupted) << r.message;
  EXPECT_NE(r.message.find("before solve 2"), std::string::npos) << r.message;
  EXPECT_EQ(r.mesh_history.size(), 1u);
  expect_no_answer(r);
}

TEST(TimeLimit, StopsTheHybridInEitherStage) {
  bb::ShootingOptions s;
  s.max_time = 0.01;  // within the coarse collocation (608 intervals, about 0.15 s)
  const bb::HybridResult early = bb::solve_hybrid(hard(), s);
  EXPECT_EQ(early.solution.status, bb::Status::TimeLimit) << early.solution.message;
  EXPECT_EQ(early.collocation.status, bb::Status::TimeLimit);
  EXPECT_NE(early.solution.message.find("stopped in the coarse collocation"), std::string::npos)
      << early.solution.message;
  expect_no_answer(early.solution);

  // One limit for both stages: a cancel token set once the collocation is done stops the
  // shooting polish, and no fallback runs after it.
  auto token = std::make_shared<bb::CancelToken>();
  s.max_time = 0.0;
  s.cancel = token;
  int polls = 0;
  s.interrupted = [&] {
    // The collocation polls once per Ipopt iteration; shooting polls every few microseconds,
    // so the count passes 100 only in the shooting stage.
    if (++polls == 100) token->set();
    return false;
  };
  const bb::HybridResult late = bb::solve_hybrid(hard(), s);
  EXPECT_TRUE(late.collocation.converged()) << late.collocation.message;
  EXPECT_EQ(late.solution.status, bb::Status::Interrupted) << late.solution.message;
  EXPECT_EQ(late.solution.message.find("then shooting from the LQ guess"), std::string::npos)
      << late.solution.message;
  expect_no_answer(late.solution);
}

TEST(Cancel, TokenSetFromAnotherThreadStopsALongShootingSolve) {
  auto token = std::make_shared<bb::CancelToken>();
  bb::ShootingOptions o;
  o.cancel = token;
  bb::Solution s;
  {
    const DelayedCancel cancel(token, std::chrono::milliseconds(200));
    s = bb::solve_shooting(slow_for_shooting(), o);
  }
  // Interrupted, not converged: it stopped.
  EXPECT_EQ(s.status, bb::Status::Interrupted) << s.message;
  EXPECT_EQ(s.message.rfind("cancelled after ", 0), 0u) << s.message;
  expect_no_answer(s);
}

TEST(Cancel, TokenSetFromAnotherThreadStopsCollocation) {
  auto token = std::make_shared<bb::CancelToken>();
  bb::CollocationOptions o;
  o.cancel = token;
  bb::CollocationResult r;
  {
    const DelayedCancel cancel(token, std::chrono::milliseconds(100));
    r = bb::solve_collocation(hard(), o);
  }
  EXPECT_EQ(r.status, bb::Status::Interrupted) << r.message;
  expect_no_answer(r);
  EXPECT_LT(r.ipopt_iterations, 10);
}

TEST(Cancel, ATokenSetBeforehandStopsEverySolverAtOnce) {
  auto token = std::make_shared<bb::CancelToken>();
  token->set();
  bb::ShootingOptions s;
  s.cancel = token;
  bb::CollocationOptions c;
  c.cancel = token;
  EXPECT_EQ(bb::solve_shooting(bb::Problem{}, s).status, bb::Status::Interrupted);
  EXPECT_EQ(bb::solve_collocation(bb::Problem{}, c).status, bb::Status::Interrupted);
  EXPECT_EQ(bb::solve_hybrid(bb::Problem{}, s).solution.status, bb::Status::Interrupted);
}

TEST(Cancel, AnExceptionFromTheHookCrossesCvodesAndIpoptUnchanged) {
  // A hook that throws at its n-th call. Shooting polls once before the mesh and once before
  // the initial guess's integration, then inside CVODES's right-hand side: call 10 is there.
  // Collocation polls once before the solve, then in Ipopt's intermediate callback: call 2.
  // Either way the exception is carried across the C code and rethrown after it returns.
  const auto throw_at = [](int n) {
    return [n, calls = 0]() mutable -> bool {
      if (++calls == n) throw std::runtime_error("hook failed at call " + std::to_string(n));
      return false;
    };
  };
  const auto message = [](const auto& solve) {
    try {
      solve();
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("nothing thrown");
  };
  bb::ShootingOptions s;
  s.interrupted = throw_at(10);
  EXPECT_EQ(message([&] { bb::solve_shooting(bb::Problem{}, s); }), "hook failed at call 10");
  bb::CollocationOptions c;
  c.interrupted = throw_at(2);
  EXPECT_EQ(message([&] { bb::solve_collocation(bb::Problem{}, c); }), "hook failed at call 2");
}

TEST(Cancel, ASolveAfterAStoppedOneGivesTheSameAnswer) {
  const bb::Solution before = bb::solve_shooting(bb::Problem{});
  bb::ShootingOptions o;
  o.max_time = 1e-4;
  EXPECT_EQ(bb::solve_shooting(hard(), o).status, bb::Status::TimeLimit);
  const bb::Solution after = bb::solve_shooting(bb::Problem{});
  ASSERT_TRUE(after.converged()) << after.message;
  EXPECT_EQ(after.z0, before.z0);  // bit for bit: no state survives a solve
  EXPECT_EQ(after.cost, before.cost);
}

TEST(IterationLimit, EachSolverReportsMaxIterations) {
  bb::ShootingOptions s;
  s.max_iter = 1;
  s.continuation = false;
  s.segments = 6;  // a user's mesh is tried alone
  const bb::Solution shooting = bb::solve_shooting(bb::Problem{}, s);
  EXPECT_EQ(shooting.status, bb::Status::MaxIterations) << shooting.message;
  expect_no_answer(shooting);

  bb::CollocationOptions c;
  c.max_iter = 1;
  const bb::CollocationResult collocation = bb::solve_collocation(bb::Problem{}, c);
  EXPECT_EQ(collocation.status, bb::Status::MaxIterations) << collocation.message;
  EXPECT_EQ(collocation.ipopt_iterations, 1);

  // The hybrid with both limits at one iteration: the collocation stops at its limit, then
  // the fallback shooting at its own.
  const bb::HybridResult hybrid = bb::solve_hybrid(bb::Problem{}, s, c);
  EXPECT_EQ(hybrid.collocation.status, bb::Status::MaxIterations);
  EXPECT_EQ(hybrid.solution.status, bb::Status::MaxIterations) << hybrid.solution.message;
}
