// Closed-loop simulation: open-loop replay of the optimum reproduces J*, linear feedback in the
// linear regime reproduces the Lyapunov cost x0' P x0, and every way a run can go wrong
// (divergence, NaN control, a throwing controller) ends cleanly; and joining the runs of
// consecutive intervals gives the fields computed by hand.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/simulate.hpp"

namespace bb = ballbeam;

namespace {

/// Gain placing the poles of the model linearised at the origin at -1, -2, -3, -4.
/// Linearised, r'' = -c theta with c = alpha beta, so r'''' = -c u; u = -K x with
/// K = [-a0/c, -a1/c, a2, a3] gives r'''' + a3 r''' + a2 r'' + a1 r' + a0 r = 0, and
/// (s+1)(s+2)(s+3)(s+4) = s^4 + 10 s^3 + 35 s^2 + 50 s + 24.
bb::Vec4 pole_placement_gain(const bb::Problem& p) {
  const double c = p.alpha() * p.beta();
  return bb::Vec4(-24.0 / c, -50.0 / c, 35.0, 10.0);
}

/// Solve A' P + P A + M = 0 by Kronecker vectorisation (column-major vec):
/// (I (x) A' + A' (x) I) vec(P) = -vec(M).
bb::Mat4 lyapunov(const bb::Mat4& A, const bb::Mat4& M) {
  Eigen::Matrix<double, 16, 16> L = Eigen::Matrix<double, 16, 16>::Zero();
  const bb::Mat4 I = bb::Mat4::Identity();
  const bb::Mat4 At = A.transpose();
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      L.block<4, 4>(4 * i, 4 * j) += I(i, j) * At + At(i, j) * I;
    }
  }
  Eigen::Matrix<double, 16, 1> m = Eigen::Map<const Eigen::Matrix<double, 16, 1>>(M.data());
  const Eigen::Matrix<double, 16, 1> v = L.fullPivLu().solve(-m);
  return Eigen::Map<const bb::Mat4>(v.data());
}

}  // namespace

TEST(Simulate, OpenLoopReplayOfTheOptimumReproducesTheOptimalCost) {
  const bb::Problem p;
  const bb::Solution sol = bb::solve_shooting(p);
  ASSERT_TRUE(sol.converged()) << sol.message;
  const int n = 6001;
  std::vector<double> times(n);
  for (int i = 0; i < n; ++i) times[i] = p.T() * i / (n - 1);
  times.back() = p.T();
  const std::vector<bb::Vec8> z = sol.evaluate(times);
  std::vector<double> u(n), dudt(n);
  for (int i = 0; i < n; ++i) {
    u[i] = bb::optimal_control(p, z[i]);
    dudt[i] = -bb::hamiltonian_rhs(p, z[i])[7] / (2.0 * p.R());
  }

  const bb::SimulationResult cubic = bb::simulate(p, bb::open_loop_cubic(times, u, dudt));
  ASSERT_TRUE(cubic.completed()) << cubic.message;
  EXPECT_EQ(cubic.status, bb::SimulationStatus::Completed);
  EXPECT_TRUE(std::isnan(cubic.diverged_at));
  EXPECT_EQ(cubic.t.back(), p.T());
  EXPECT_EQ(cubic.t.size(), 301u);  // automatic grid: max(201, 50 T + 1)
  EXPECT_EQ(cubic.x.size(), cubic.t.size());
  EXPECT_EQ(cubic.u.size(), cubic.t.size());
  // Hermite error h^4/384 max|u''''| with h = 1e-3 is ~1e-14 |u''''|; the integrations
  // (shooting's and this one) are at 1e-10. Measured: 6e-10 relative; 1e-6 is the issue's
  // promise.
  EXPECT_NEAR(cubic.cost, sol.cost, 1e-6 * sol.cost);
  // Open loop has no correction: the 1e-10 errors grow along the trajectory (the model
  // linearised at the origin is a quadruple integrator, r'''' = -alpha beta u, so polynomially
  // in T). Measured: 2.3e-8; 1e-6 leaves a margin of 40.
  EXPECT_LT(cubic.terminal_error, 1e-6);
  EXPECT_NEAR(cubic.peak_r, 2.0, 1e-12);  // the ball starts at rest at r = 2 and moves in
  EXPECT_LT(cubic.peak_u, 1e2);

  // Piecewise-linear replay on the same grid is much worse, which is why the cubic exists: the
  // chord of a curved u is biased, by -h^2/12 u'' on average over each interval (it does not
  // average out), and the quadruple integrator r'''' = -alpha beta u accumulates the bias as
  // alpha beta T^4/24 * h^2/12 |u''| ~ 3e-5 |u''| in r(T). Measured: cost 2.5e-6 relative,
  // terminal error 2.2e-4; bounded at 1e-5 and 1e-3 (a margin of 4-5).
  const bb::SimulationResult linear = bb::simulate(p, bb::open_loop(times, u));
  ASSERT_TRUE(linear.completed()) << linear.message;
  EXPECT_NEAR(linear.cost, sol.cost, 1e-5 * sol.cost);
  EXPECT_LT(linear.terminal_error, 1e-3);
  EXPECT_GT(linear.terminal_error, cubic.terminal_error);
}

TEST(Simulate, LinearFeedbackInTheLinearRegimeMatchesTheLyapunovCost) {
  const double eps = 1e-3;
  const double T = 40.0;
  const bb::Vec4 x0 = eps * bb::Vec4(1.0, -0.5, 0.3, 0.2);
  const bb::Problem p(0.7143, 9.81, T, x0, bb::Vec4::Zero(), bb::Vec4::Ones(), 1.0);
  const bb::Vec4 K = pole_placement_gain(p);
  const bb::Mat4 A = bb::dynamics_jacobian(p, p.xf());
  bb::Vec4 B = bb::Vec4::Zero();
  B[3] = 1.0;
  const bb::Mat4 Acl = A - B * K.transpose();
  const Eigen::Vector4cd eig = Acl.eigenvalues();
  for (int i = 0; i < 4; ++i) ASSERT_LT(eig[i].real(), -0.99) << eig.transpose();

  const bb::Mat4 M = bb::Mat4(p.Q().asDiagonal()) + p.R() * K * K.transpose();
  const bb::Mat4 P = lyapunov(Acl, M);
  const double residual = (Acl.transpose() * P + P * Acl + M).cwiseAbs().maxCoeff();
  ASSERT_LT(residual, 1e-10 * M.cwiseAbs().maxCoeff());
  const double J_lin = x0.dot(P * x0);

  bb::SimulationOptions o;
  // States of size 1e-3 and a cost of size ~1e-4: an absolute tolerance of 1e-16 keeps the
  // integration error relative to them at the rtol level.
  o.atol = 1e-16;
  const bb::SimulationResult res = bb::simulate(p, bb::linear_feedback(K, p.xf()), o);
  ASSERT_TRUE(res.completed()) << res.message;
  // The nonlinearities (sin x3 - x3 and x1 x4^2) are cubic, so the nonlinear cost differs from
  // the quadratic one by O(|x0|^2) = 1e-6 relative, times factors of order one (|x3| stays
  // ~3e-4, so x3^2/6 ~ 2e-8). The horizon cuts the infinite-horizon cost by about exp(-2 T)
  // (slowest pole -1): 1e-35. Integration: rtol 1e-10. Measured: 3.6e-8 relative; 1e-6 is the
  // O(|x0|^2) bound, and would expose any O(|x0|) = 1e-3 error in the model or the quadrature.
  EXPECT_NEAR(res.cost, J_lin, 1e-6 * J_lin);
  // Exponentially stable at rate 1 (polynomial factor aside) over 40 s.
  EXPECT_LT(res.terminal_error, 1e-12);
}

TEST(Simulate, DestabilisingGainIsReportedAsDiverged) {
  const bb::Problem p;
  bb::SimulationOptions o;
  o.max_steps = 20000;  // "quickly": far fewer steps than the default budget
  const bb::SimulationResult res =
      bb::simulate(p, bb::linear_feedback(-bb::Vec4::Ones(), p.xf()), o);
  EXPECT_FALSE(res.completed());
  EXPECT_EQ(res.status, bb::SimulationStatus::Diverged) << res.message;
  EXPECT_GT(res.diverged_at, 0.0);
  EXPECT_LT(res.diverged_at, p.T());
  EXPECT_EQ(res.t.back(), res.diverged_at);
  // Root finding stops the run on the boundary of the box, to its tolerance.
  EXPECT_NEAR((res.x.back() - p.xf()).cwiseAbs().maxCoeff(), o.divergence_bound,
              1e-6 * o.divergence_bound);
  EXPECT_NE(res.message.find("left"), std::string::npos) << res.message;
  EXPECT_TRUE(std::isfinite(res.cost));
  EXPECT_LT(res.steps, o.max_steps);
}

TEST(Simulate, NonFiniteControlEndsTheRunCleanly) {
  const bb::Problem p;
  const bb::Controller lqrish = bb::linear_feedback(pole_placement_gain(p), p.xf());
  const bb::Controller nan_after_one = [&](double t, const bb::Vec4& x) {
    return t < 1.0 ? lqrish(t, x) : std::nan("");
  };
  const bb::SimulationResult res = bb::simulate(p, nan_after_one);
  EXPECT_FALSE(res.completed());
  EXPECT_EQ(res.status, bb::SimulationStatus::NonFiniteControl) << res.message;
  // The first NaN comes from a trial evaluation at or past t = 1, within one step of it.
  EXPECT_GE(res.diverged_at, 1.0);
  EXPECT_LT(res.diverged_at, 1.1);
  EXPECT_NE(res.message.find("non-finite"), std::string::npos) << res.message;
}

TEST(Simulate, ControllerExceptionIsRethrownUnchanged) {
  const bb::Problem p;
  const bb::Controller boom = [](double t, const bb::Vec4& x) {
    if (t > 0.5) throw std::runtime_error("user controller failed");
    return -x[0];
  };
  try {
    bb::simulate(p, boom);
    FAIL() << "simulate did not rethrow";
  } catch (const bb::Error&) {
    FAIL() << "the controller's exception was wrapped in a project error";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "user controller failed");
  }
}

TEST(Simulate, SaturationBoundsTheControl) {
  const bb::Problem p;
  bb::SimulationOptions o;
  o.umax = 0.5;
  const bb::Vec4 K = pole_placement_gain(p);
  // Unsaturated, u(0) = -K x0 = 48/c ~ 6.9, so the bound is active at the start.
  ASSERT_GT(std::abs(K.dot(p.x0())), 1.0);
  const bb::SimulationResult res = bb::simulate(p, bb::linear_feedback(K, p.xf()), o);
  ASSERT_FALSE(res.u.empty());
  EXPECT_LE(res.peak_u, *o.umax);
  EXPECT_EQ(res.peak_u, *o.umax);  // exactly the clamp value where active
  for (double u : res.u) EXPECT_LE(std::abs(u), *o.umax);
}

TEST(Simulate, TimeVaryingFeedbackWithConstantTableEqualsLinearFeedback) {
  const bb::Problem p;
  const bb::Vec4 K = pole_placement_gain(p);
  const bb::Controller tv = bb::time_varying_feedback({0.0, 3.0, 6.0}, {K, K, K}, p.xf());
  const bb::SimulationResult a = bb::simulate(p, tv);
  const bb::SimulationResult b = bb::simulate(p, bb::linear_feedback(K, p.xf()));
  ASSERT_TRUE(a.completed() && b.completed());
  // Interpolating equal gains gives the same K up to one rounding per entry: the runs agree
  // to the integration tolerance.
  EXPECT_NEAR(a.cost, b.cost, 1e-9 * b.cost);
}

TEST(Simulate, InvalidInputsAreRejected) {
  const bb::Problem p;
  const bb::Controller zero = [](double, const bb::Vec4&) { return 0.0; };
  bb::SimulationOptions o;
  o.rtol = 0.0;
  EXPECT_THROW(bb::simulate(p, zero, o), bb::InvalidArgument);
  o = {};
  o.output_points = 1;
  EXPECT_THROW(bb::simulate(p, zero, o), bb::InvalidArgument);
  o = {};
  o.umax = -1.0;
  EXPECT_THROW(bb::simulate(p, zero, o), bb::InvalidArgument);
  EXPECT_THROW(bb::simulate(p, bb::Controller{}), bb::InvalidArgument);
  EXPECT_THROW(bb::open_loop({0.0, 1.0}, {1.0}), bb::InvalidArgument);
  EXPECT_THROW(bb::open_loop({0.0, 0.0}, {1.0, 2.0}), bb::InvalidArgument);
  EXPECT_THROW(bb::time_varying_feedback({0.0}, {bb::Vec4::Zero()}, p.xf()), bb::InvalidArgument);
}

TEST(Simulate, StepBudgetEndsTheRunAsAnIntegrationFailure) {
  const bb::Problem p;
  bb::SimulationOptions o;
  o.max_steps = 10;
  const bb::SimulationResult res =
      bb::simulate(p, bb::linear_feedback(pole_placement_gain(p), p.xf()), o);
  EXPECT_FALSE(res.completed());
  EXPECT_EQ(res.status, bb::SimulationStatus::IntegrationFailure) << res.message;
  EXPECT_LE(res.steps, o.max_steps);
  EXPECT_GT(res.diverged_at, 0.0);
  EXPECT_LT(res.diverged_at, p.T());
}

TEST(Simulate, StatusNamesAreTheTablesInOrder) {
  EXPECT_STREQ(bb::simulation_status_name(bb::SimulationStatus::Completed), "completed");
  EXPECT_STREQ(bb::simulation_status_name(bb::SimulationStatus::Diverged), "diverged");
  EXPECT_STREQ(bb::simulation_status_name(bb::SimulationStatus::NonFiniteControl),
               "non_finite_control");
  EXPECT_STREQ(bb::simulation_status_name(bb::SimulationStatus::IntegrationFailure),
               "integration_failure");
  EXPECT_STREQ(bb::simulation_status_name(static_cast<bb::SimulationStatus>(4)), "unknown");
  EXPECT_EQ(bb::kSimulationStatusNames.size(), 4u);
}

namespace {

/// The paper's problem with another horizon and initial state: one sampling interval.
bb::Problem interval(const bb::Problem& p, double T, const bb::Vec4& x0) {
  return bb::Problem(p.alpha(), p.beta(), T, x0, p.xf(), p.Q(), p.R());
}

}  // namespace

TEST(JoinSimulations, TwoPartsAreStitchedIntoOne) {
  const bb::Problem p;
  const bb::Controller k = bb::linear_feedback(pole_placement_gain(p), p.xf());
  const double start = 2.0;
  const bb::SimulationResult a = bb::simulate(interval(p, start, p.x0()), k);
  ASSERT_TRUE(a.completed()) << a.message;
  const bb::SimulationResult b = bb::simulate(interval(p, p.T() - start, a.x.back()), k);
  ASSERT_TRUE(b.completed()) << b.message;

  const bb::SimulationResult j = bb::join_simulations({a, b}, {0.0, start});
  // b's first point repeats a's last one, and is dropped.
  ASSERT_EQ(j.t.size(), a.t.size() + b.t.size() - 1);
  ASSERT_EQ(j.x.size(), j.t.size());
  ASSERT_EQ(j.u.size(), j.t.size());
  for (std::size_t i = 0; i < a.t.size(); ++i) {
    EXPECT_EQ(j.t[i], a.t[i]);
    EXPECT_EQ(j.x[i], a.x[i]);
    EXPECT_EQ(j.u[i], a.u[i]);
  }
  for (std::size_t i = 1; i < b.t.size(); ++i) {
    const std::size_t at = a.t.size() + i - 1;
    EXPECT_EQ(j.t[at], start + b.t[i]);
    EXPECT_EQ(j.x[at], b.x[i]);
    EXPECT_EQ(j.u[at], b.u[i]);
  }
  EXPECT_EQ(j.t.back(), p.T());
  EXPECT_EQ(j.cost, a.cost + b.cost);
  EXPECT_EQ(j.steps, a.steps + b.steps);
  EXPECT_EQ(j.status, bb::SimulationStatus::Completed);
  EXPECT_EQ(j.message, b.message);
  EXPECT_EQ(j.terminal_error, b.terminal_error);
  EXPECT_TRUE(std::isnan(j.diverged_at));
  // A time-invariant law: the dropped point's control equals a's last one, so the peaks are the
  // parts' largest.
  EXPECT_EQ(j.peak_u, std::max(a.peak_u, b.peak_u));
  EXPECT_EQ(j.peak_theta, std::max(a.peak_theta, b.peak_theta));
  EXPECT_EQ(j.peak_r, std::max(a.peak_r, b.peak_r));
}

TEST(JoinSimulations, PeaksAreThoseOfTheJoinedTrajectory) {
  const bb::Problem p;
  const bb::Controller k = bb::linear_feedback(pole_placement_gain(p), p.xf());
  const bb::SimulationResult a = bb::simulate(interval(p, 1.0, p.x0()), k);
  // Part b's control is largest at its first point, which the join drops: the joined peak_u is
  // that of what remains, not b's.
  const bb::Controller kick = [&](double t, const bb::Vec4& x) { return t == 0.0 ? 1e3 : k(t, x); };
  const bb::SimulationResult b = bb::simulate(interval(p, 1.0, a.x.back()), kick);
  ASSERT_TRUE(a.completed() && b.completed());
  ASSERT_EQ(b.peak_u, 1e3);
  const bb::SimulationResult j = bb::join_simulations({a, b}, {0.0, 1.0});
  double peak_u = 0.0;
  for (double u : j.u) peak_u = std::max(peak_u, std::abs(u));
  EXPECT_LT(j.peak_u, 1e3);
  EXPECT_EQ(j.peak_u, peak_u);
}

TEST(JoinSimulations, OnePartIsUnchanged) {
  const bb::Problem p;
  const bb::SimulationResult a =
      bb::simulate(p, bb::linear_feedback(pole_placement_gain(p), p.xf()));
  const bb::SimulationResult j = bb::join_simulations({a}, {0.0});
  EXPECT_EQ(j.t, a.t);
  EXPECT_EQ(j.x, a.x);
  EXPECT_EQ(j.u, a.u);
  EXPECT_EQ(j.cost, a.cost);
  EXPECT_EQ(j.steps, a.steps);
  EXPECT_EQ(j.status, a.status);
  EXPECT_EQ(j.message, a.message);
  EXPECT_EQ(j.terminal_error, a.terminal_error);
  EXPECT_TRUE(std::isnan(j.diverged_at));
  EXPECT_EQ(j.peak_u, a.peak_u);
  EXPECT_EQ(j.peak_theta, a.peak_theta);
  EXPECT_EQ(j.peak_r, a.peak_r);
}

TEST(JoinSimulations, AnEarlyEndedLastPartKeepsItsStatus) {
  const bb::Problem p;
  const double start = 1.5;
  const bb::SimulationResult a =
      bb::simulate(interval(p, start, p.x0()), bb::linear_feedback(pole_placement_gain(p), p.xf()));
  ASSERT_TRUE(a.completed()) << a.message;
  const bb::SimulationResult b = bb::simulate(interval(p, p.T() - start, a.x.back()),
                                              bb::linear_feedback(-bb::Vec4::Ones(), p.xf()));
  ASSERT_EQ(b.status, bb::SimulationStatus::Diverged) << b.message;

  const bb::SimulationResult j = bb::join_simulations({a, b}, {0.0, start});
  EXPECT_FALSE(j.completed());
  EXPECT_EQ(j.status, bb::SimulationStatus::Diverged);
  EXPECT_EQ(j.message, b.message);
  EXPECT_EQ(j.diverged_at, start + b.diverged_at);
  EXPECT_EQ(j.t.back(), j.diverged_at);
  EXPECT_EQ(j.terminal_error, b.terminal_error);
  EXPECT_EQ(j.cost, a.cost + b.cost);
}

TEST(JoinSimulations, InvalidInputsAreRejected) {
  const bb::Problem p;
  const bb::SimulationResult a =
      bb::simulate(p, bb::linear_feedback(pole_placement_gain(p), p.xf()));
  EXPECT_THROW(bb::join_simulations({}, {}), bb::InvalidArgument);
  EXPECT_THROW(bb::join_simulations({a, a}, {0.0}), bb::InvalidArgument);
}
