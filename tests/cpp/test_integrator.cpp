// CVODES integration of the state/costate system: forward sensitivities against finite
// differences of the flow, the Hamiltonian as a first integral, the cost quadrature.
#include <gtest/gtest.h>

#include <cmath>

#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/integrator.hpp"

#include "paper.hpp"

namespace bb = ballbeam;

namespace {

bb::SegmentResult flow(bb::Integrator& integ, const bb::Vec8& z0, double t1, bool sens) {
  bb::SegmentRequest r;
  r.t0 = 0.0;
  r.t1 = t1;
  r.z0 = z0;
  r.sensitivities = sens;
  return integ.integrate(r);
}

}  // namespace

TEST(Integrator, SensitivitiesMatchFiniteDifferences) {
  const bb::Problem p;
  bb::IntegratorSettings s;
  s.rtol = s.atol = 1e-12;
  bb::Integrator integ(p, s);
  const bb::Vec8 z0 = paper_z0();
  const bb::SegmentResult res = flow(integ, z0, 1.5, true);
  ASSERT_TRUE(res.ok) << res.message;
  // Central differences of the flow with h = 1e-4: truncation O(h^2 |phi'''|) ~ 1e-8 * O(10)
  // and integration noise 1e-12 / h ~ 1e-8, against entries of G up to O(10): a relative
  // 1e-5 of the largest entry is a margin of 10-100 over both.
  const double h = 1e-4;
  const double scale = res.G.cwiseAbs().maxCoeff();
  for (int j = 0; j < 8; ++j) {
    bb::Vec8 e = bb::Vec8::Zero();
    e[j] = h;
    const bb::SegmentResult plus = flow(integ, z0 + e, 1.5, false);
    const bb::SegmentResult minus = flow(integ, z0 - e, 1.5, false);
    ASSERT_TRUE(plus.ok && minus.ok);
    const bb::Vec8 fd = (plus.z1 - minus.z1) / (2 * h);
    EXPECT_LT((res.G.col(j) - fd).cwiseAbs().maxCoeff(), 1e-5 * scale) << "column " << j;
  }
}

TEST(Integrator, SensitivitiesAtIdentityForZeroSpan) {
  const bb::Problem p;
  bb::Integrator integ(p, bb::IntegratorSettings{});
  bb::SegmentRequest r;
  r.t0 = r.t1 = 1.0;
  r.z0 = paper_z0();
  r.sensitivities = true;
  const bb::SegmentResult res = integ.integrate(r);
  ASSERT_TRUE(res.ok);
  EXPECT_EQ(res.G, bb::Mat8::Identity());
  EXPECT_EQ(res.z1, r.z0);
}

TEST(Integrator, HamiltonianIsAFirstIntegral) {
  // dH/dt = grad H . F = 0 for any solution of the canonical system, optimal or not.
  const bb::Problem p;
  bb::IntegratorSettings s;
  s.rtol = s.atol = 1e-12;
  bb::Integrator integ(p, s);
  bb::Vec8 z0 = paper_z0();
  z0[5] += 0.3;  // not the optimal costate: H is conserved all the same
  std::vector<double> times;
  for (int i = 0; i <= 20; ++i) times.push_back(0.1 * i);
  bb::SegmentRequest r;
  r.t0 = 0.0;
  r.t1 = 2.0;
  r.z0 = z0;
  r.output_times = times.data();
  r.n_output = static_cast<int>(times.size());
  const bb::SegmentResult res = integ.integrate(r);
  ASSERT_TRUE(res.ok);
  const double H0 = bb::hamiltonian(p, z0);
  for (const bb::Vec8& z : res.outputs) {
    // Integration error 1e-12 relative on |z| ~ 30, amplified by |grad H| ~ 30 and by the
    // growth exp(1.9 t) over 2 s: ~1e-8 at worst.
    EXPECT_NEAR(bb::hamiltonian(p, z), H0, 1e-7 * std::max(1.0, std::abs(H0)));
  }
}

TEST(Integrator, CostQuadratureMatchesSimpsonOnOutputs) {
  const bb::Problem p;
  bb::IntegratorSettings s;
  s.rtol = s.atol = 1e-12;
  bb::Integrator integ(p, s);
  const int n = 2001;
  std::vector<double> times(n);
  for (int i = 0; i < n; ++i) times[i] = 1.0 * i / (n - 1);
  bb::SegmentRequest r;
  r.t0 = 0.0;
  r.t1 = 1.0;
  r.z0 = paper_z0();
  r.cost = true;
  r.output_times = times.data();
  r.n_output = n;
  const bb::SegmentResult res = integ.integrate(r);
  ASSERT_TRUE(res.ok);
  double simpson = 0.0;
  const double h = 1.0 / (n - 1);
  for (int i = 0; i < n; ++i) {
    const double w = (i == 0 || i == n - 1) ? 1.0 : (i % 2 ? 4.0 : 2.0);
    simpson += w * bb::running_cost(p, res.outputs[i]);
  }
  simpson *= h / 3.0;
  // Simpson's error h^4/180 max|L''''| with h = 5e-4 and L'''' = O(1e3): ~ 4e-13.
  EXPECT_NEAR(res.cost, simpson, 1e-9);
}

TEST(Integrator, DivergingTrajectoryFailsCleanly) {
  const bb::Problem p;
  bb::IntegratorSettings s;
  s.blowup = 1e3;  // a low bound so that the unstable flow crosses it quickly
  bb::Integrator integ(p, s);
  bb::Vec8 z0 = paper_z0();
  z0[7] += 50.0;
  const bb::SegmentResult res = flow(integ, z0, 30.0, false);
  EXPECT_FALSE(res.ok);
  EXPECT_NE(res.message.find("diverged"), std::string::npos) << res.message;
}
