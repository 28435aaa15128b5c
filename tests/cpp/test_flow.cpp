// The RKF78 flow of shooting's residual passes (flow.hpp): against CVODES at tight tolerance,
// CVODES's sensitivities against finite differences of it, the cost and output times, the
// work it does as counted steps, and how it fails and stops.
#include <gtest/gtest.h>

#include <memory>

#include "ballbeam/error.hpp"
#include "ballbeam/flow.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/integrator.hpp"
#include "ballbeam/stop.hpp"

#include "paper.hpp"

namespace bb = ballbeam;

namespace {

bb::SegmentRequest span(double t0, double t1, const bb::Vec8& z0) {
  bb::SegmentRequest r;
  r.t0 = t0;
  r.t1 = t1;
  r.z0 = z0;
  return r;
}

bb::Flow tight_flow(const bb::Problem& p, double tol = 1e-13) {
  bb::FlowSettings s;
  s.rtol = s.atol = tol;
  return bb::Flow(p, s);
}

double relative_gap(const bb::Vec8& a, const bb::Vec8& b) {
  return ((a - b).array().abs() / b.array().abs().max(1.0)).maxCoeff();
}

}  // namespace

TEST(Flow, AgreesWithCvodesAtTightTolerance) {
  const bb::Problem p;
  bb::Flow flow = tight_flow(p);
  bb::IntegratorSettings s;
  s.rtol = s.atol = 1e-13;
  bb::Integrator cvodes(p, s);
  // The paper's optimal trajectory, segment by segment over [0, 6] as shooting cuts it. Each
  // integrator's global error is about its tolerance times the growth over a segment
  // (exp(1.88 * 1.5) ~ 17) times the error accumulated over its steps (~10): 2e-11; a bound
  // of 1e-10 relative to max(|z|, 1) leaves a margin of 5 over both.
  bb::Vec8 z = paper_z0();
  for (int k = 0; k < 4; ++k) {
    const bb::SegmentResult a = flow.integrate(span(1.5 * k, 1.5 * (k + 1), z));
    const bb::SegmentResult b = cvodes.integrate(span(1.5 * k, 1.5 * (k + 1), z));
    ASSERT_TRUE(a.ok && b.ok) << a.message << b.message;
    EXPECT_LT(relative_gap(a.z1, b.z1), 1e-10) << "segment " << k;
    z = b.z1;
  }
  // The trajectory reaches the target: x(6) = 0 to the accuracy of the paper's z(0) (13
  // digits, amplified by the flow's growth over the horizon, exp(1.88 * 6) ~ 8e4).
  EXPECT_LT(z.head<4>().cwiseAbs().maxCoeff(), 1e-6);
}

TEST(Flow, CvodesSensitivitiesMatchItsFiniteDifferences) {
  // The Newton matrix comes from CVODES, the residuals from this flow: the two must be
  // derivatives of the same map. Central differences with h = 1e-4 (truncation ~1e-8 * O(10),
  // integration noise 1e-13 / h ~ 1e-9) against entries of G up to O(10): a relative 1e-5
  // of the largest entry is a margin of 10-100.
  const bb::Problem p;
  bb::Flow flow = tight_flow(p);
  bb::IntegratorSettings s;
  s.rtol = s.atol = 1e-12;
  bb::Integrator cvodes(p, s);
  bb::SegmentRequest r = span(0.0, 1.5, paper_z0());
  r.sensitivities = true;
  const bb::SegmentResult res = cvodes.integrate(r);
  ASSERT_TRUE(res.ok) << res.message;
  const double h = 1e-4;
  const double scale = res.G.cwiseAbs().maxCoeff();
  for (int j = 0; j < 8; ++j) {
    bb::Vec8 e = bb::Vec8::Zero();
    e[j] = h;
    const bb::SegmentResult plus = flow.integrate(span(0.0, 1.5, paper_z0() + e));
    const bb::SegmentResult minus = flow.integrate(span(0.0, 1.5, paper_z0() - e));
    ASSERT_TRUE(plus.ok && minus.ok);
    const bb::Vec8 fd = (plus.z1 - minus.z1) / (2 * h);
    EXPECT_LT((res.G.col(j) - fd).cwiseAbs().maxCoeff(), 1e-5 * scale) << "column " << j;
  }
}

TEST(Flow, CostAndOutputTimesMatchCvodes) {
  const bb::Problem p;
  bb::Flow flow = tight_flow(p);
  bb::IntegratorSettings s;
  s.rtol = s.atol = 1e-13;
  bb::Integrator cvodes(p, s);
  const std::vector<double> times = {0.0, 0.1, 0.7, 1.2, 1.5};
  bb::SegmentRequest r = span(0.0, 1.5, paper_z0());
  r.cost = true;
  r.output_times = times.data();
  r.n_output = static_cast<int>(times.size());
  const bb::SegmentResult a = flow.integrate(r);
  const bb::SegmentResult b = cvodes.integrate(r);
  ASSERT_TRUE(a.ok && b.ok) << a.message << b.message;
  ASSERT_EQ(a.outputs.size(), times.size());
  EXPECT_EQ(a.outputs.front(), paper_z0());
  for (std::size_t i = 0; i < times.size(); ++i) {
    EXPECT_LT(relative_gap(a.outputs[i], b.outputs[i]), 1e-10) << "t = " << times[i];
  }
  // The cost over [0, 1.5] is about 6 of J* = 8.36: both quadratures to ~1e-12 relative.
  EXPECT_NEAR(a.cost, b.cost, 1e-10 * b.cost);
  EXPECT_GT(a.cost, 1.0);
  // The cost rides along: the state is the same as without it, to the error test's noise.
  const bb::SegmentResult plain = flow.integrate(span(0.0, 1.5, paper_z0()));
  EXPECT_LT(relative_gap(a.z1, plain.z1), 1e-11);
}

TEST(Flow, SegmentBoundariesCostNoRestart) {
  // The last step size of a segment starts the next one, so a pass over n segments costs one
  // pass over the whole horizon plus at most the clipped last step of each segment and a few
  // rejected first steps; CVODES restarts at order 1 at every boundary (about 15 extra steps
  // each, docs/design-shooting.md). Counted, never timed.
  const bb::Problem p;
  bb::Flow whole = tight_flow(p, 1e-12);
  ASSERT_TRUE(whole.integrate(span(0.0, 6.0, paper_z0())).ok);
  const long one_pass = whole.stats().steps;
  EXPECT_LT(one_pass, 150);  // about 74 steps of 7th order at 1e-12 for the paper's horizon
  for (const int n : {4, 16, 64}) {
    bb::Flow flow = tight_flow(p, 1e-12);
    bb::Vec8 z = paper_z0();
    for (int k = 0; k < n; ++k) {
      const bb::SegmentResult r = flow.integrate(span(6.0 * k / n, 6.0 * (k + 1) / n, z));
      ASSERT_TRUE(r.ok) << r.message;
      z = r.z1;
    }
    EXPECT_LE(flow.stats().steps, one_pass + n) << n << " segments";
    EXPECT_LE(flow.stats().error_test_fails, 3) << n << " segments";
    EXPECT_EQ(flow.stats().integrations, n);
    // 13 evaluations of F per attempted step, nothing else.
    EXPECT_EQ(flow.stats().rhs_evals, 13 * (flow.stats().steps + flow.stats().error_test_fails));
  }
}

TEST(Flow, ADivergingTrajectoryFailsWithinItsBudget) {
  const bb::Problem p;
  bb::FlowSettings s;
  s.max_steps = 5000;
  bb::Flow flow(p, s);
  // A costate far from the optimal one spins the beam ever faster: x4' = -lambda4 / 2.
  bb::Vec8 z = paper_z0();
  z[7] = 1e4;
  const bb::SegmentResult r = flow.integrate(span(0.0, 6.0, z));
  EXPECT_FALSE(r.ok);
  EXPECT_FALSE(r.stopped);
  EXPECT_FALSE(r.message.empty());
  EXPECT_LE(r.steps, 5000);
  EXPECT_LT(r.t_reached, 6.0);
}

TEST(Flow, AStopConditionEndsItAtOnce) {
  const bb::Problem p;
  bb::Flow flow = tight_flow(p);
  auto token = std::make_shared<bb::CancelToken>();
  token->set();
  bb::StopCondition stop(0.0, token, nullptr);
  flow.set_stop(&stop);
  const bb::SegmentResult r = flow.integrate(span(0.0, 6.0, paper_z0()));
  EXPECT_FALSE(r.ok);
  EXPECT_TRUE(r.stopped);
  EXPECT_LE(flow.stats().rhs_evals, static_cast<long>(bb::kRhsCallsPerPoll));
}

TEST(Flow, RefusesSensitivitiesAndBackwardSpans) {
  const bb::Problem p;
  bb::Flow flow = tight_flow(p);
  bb::SegmentRequest r = span(0.0, 1.0, paper_z0());
  r.sensitivities = true;
  EXPECT_THROW(flow.integrate(r), bb::Error);
  EXPECT_THROW(flow.integrate(span(1.0, 0.0, paper_z0())), bb::Error);
  // A zero span is the identity.
  const bb::SegmentResult same = flow.integrate(span(2.0, 2.0, paper_z0()));
  ASSERT_TRUE(same.ok);
  EXPECT_EQ(same.z1, paper_z0());
  EXPECT_EQ(same.steps, 0);
}
