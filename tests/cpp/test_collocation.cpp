// Hermite-Simpson collocation + Ipopt: exact derivatives, the paper's answer, the scheme's
// order, bounds and an infeasible problem.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "ballbeam/collocation.hpp"
#include "ballbeam/error.hpp"
#include "ballbeam/flow.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/shooting.hpp"
#include "collocation_reference.hpp"

namespace bb = ballbeam;

namespace {

// Palmer & Feng (1999), Section 4: COLNEW's lambda(0).
bb::Vec4 paper_lambda0() {
  return bb::Vec4(8.525772371443, 6.960732795714, -22.53455679375, -4.002366083995);
}

// A problem off the paper's special case: a non-zero, non-equilibrium target, unequal weights.
bb::Problem general_problem() {
  return bb::Problem(0.7143, 9.81, 3.0, bb::Vec4(1.0, 0.5, -0.2, 0.1),
                     bb::Vec4(0.5, -0.1, 0.05, 0.2), bb::Vec4(2.0, 0.5, 3.0, 1.5), 0.7);
}

// The shooting optimum of a problem, computed once per process (the reference for J and lambda).
const bb::Solution& paper_shooting() {
  static const bb::Solution sol = bb::solve_shooting(bb::Problem{});
  return sol;
}

// The problem with limits set (they are part of the problem, not of the options).
bb::Problem limited(const bb::Problem& p, const bb::Limits& limits) {
  return bb::Problem(p.alpha(), p.beta(), p.T(), p.x0(), p.xf(), p.Q(), p.R(), limits);
}

// The problem with other final conditions (and limits).
bb::Problem ending(const bb::Problem& p, const bb::FinalConditions& ends,
                   const bb::Limits& limits = {}) {
  return bb::Problem(p.alpha(), p.beta(), p.T(), p.x0(), p.xf(), p.Q(), p.R(), limits, ends);
}

// Components of x(T) free (0-based mask) with terminal weights S.
bb::FinalConditions free_final(int mask, const bb::Vec4& S) {
  bb::FinalConditions ends;
  ends.free_mask = mask;
  ends.S = S;
  return ends;
}

// T free at the price w (and, optionally, components of x(T) free).
bb::FinalConditions free_time(double w, bb::FinalConditions ends = {}) {
  ends.free_T = true;
  ends.time_weight = w;
  return ends;
}

// x3(T) and x4(T) free with S = (0, 0, 1, 1) (0-based components 2 and 3).
constexpr int kFree34 = 0b1100;

bb::CollocationResult solve_with(int intervals, const bb::Problem& problem = {}) {
  bb::CollocationOptions o;
  o.intervals = intervals;
  return bb::solve_collocation(problem, o);
}

double max_abs(const std::vector<double>& v) {
  double m = 0.0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

}  // namespace

// Ipopt's checker compares every gradient, Jacobian and Hessian entry with a forward difference
// (step 1e-8, derivative_test_perturbation) of the function or of the analytic first
// derivatives. For correct derivatives the largest relative deviation measured is 1.5e-7 (a
// rounding effect), so 1e-6 leaves a margin of about 7, while a wrong term (sign, factor,
// missing entry) errs by O(1). The check is at a randomly perturbed starting point
// (point_perturbation_radius 1, see check_derivatives), so states are generic.
TEST(Collocation, DerivativeCheckerFindsNoErrors) {
  struct Case {
    const char* tag;
    bb::Problem problem;
  };
  for (const Case& c : {Case{"paper", bb::Problem{}}, Case{"general", general_problem()}}) {
    bb::Limits bounds;
    bounds.umax = 5.0;  // bounds must not disturb the check
    const int errors = bb::check_derivatives(limited(c.problem, bounds), 10, 1e-6);
    EXPECT_EQ(errors, 0) << c.tag;
  }
}

// The same check on the terminal penalty (free components of x(T)) and the unknown T (free
// final time), with the bounds. Largest deviations measured: below 3e-7 with free components;
// with a free T its gradient sums L over every point, and the forward difference's rounding
// grows with that sum: from the starting point shooting's LQ guess gives since it honours
// the free ends, the general problem's T entries deviate by up to 1e-5 with T free (46
// flagged at 1e-6, 15 at 3e-6, none at 1e-5) and by up to 1e-4 with x3, x4 and T free (48
// flagged at 1e-5, 2 at 1e-4, none at 1e-3), so a free T is checked at 1e-3. A wrong term
// deviates by O(1) relative and is flagged at any of these: the control part of T's Hessian
// row halved (tried) in 42 entries, a wrong terminal Hessian (S_i for 2 S_i, tried) in 2 to 4.
TEST(Collocation, DerivativeCheckerFindsNoErrorsWithFreeEnds) {
  struct Case {
    const char* tag;
    bb::FinalConditions ends;
  };
  bb::Limits bounds;
  bounds.umax = 5.0;
  const bb::FinalConditions f34 = free_final(kFree34, bb::Vec4(0, 0, 1, 1));
  for (const Case& c :
       {Case{"x3, x4 free", f34}, Case{"all free", free_final(0b1111, bb::Vec4(1, 0.5, 2, 1))},
        Case{"T free", free_time(1.0)}, Case{"x3, x4, T free", free_time(0.5, f34)}}) {
    const double tol = c.ends.free_T ? 1e-3 : 1e-6;
    EXPECT_EQ(bb::check_derivatives(ending(bb::Problem{}, c.ends, bounds), 10, tol), 0) << c.tag;
    EXPECT_EQ(bb::check_derivatives(ending(general_problem(), c.ends), 10, tol), 0) << c.tag;
  }
}

// The count is the checker's own: at a tolerance below the finite differences' rounding
// error (relative deviations up to 1.5e-7, see above) it flags entries, and it flags no more
// of them at a looser one. N = 2 keeps the check small (25 unknowns, 24 constraints).
TEST(Collocation, DerivativeCheckerCountsWhatItFlags) {
  const int strict = bb::check_derivatives(general_problem(), 2, 1e-12);
  const int loose = bb::check_derivatives(general_problem(), 2, 1e-9);
  EXPECT_GT(strict, 0);
  EXPECT_LE(loose, strict);
  EXPECT_EQ(bb::check_derivatives(general_problem(), 2, 1e-6), 0);
  // Options and arguments are validated as before.
  bb::CollocationOptions bad;
  bad.linear_solver = "";
  EXPECT_THROW(bb::check_derivatives(general_problem(), 2, 1e-6, bad), bb::InvalidArgument);
  EXPECT_THROW(bb::check_derivatives(general_problem(), 0, 1e-6), bb::InvalidArgument);
}

// print_level > 0 sends Ipopt's log through a journal to stderr (print_level 0: nothing).
TEST(Collocation, VerboseLogGoesToStderr) {
  bb::CollocationOptions o;
  o.intervals = 10;
  testing::internal::CaptureStderr();
  const bb::CollocationResult quiet = bb::solve_collocation(bb::Problem{}, o);
  const std::string nothing = testing::internal::GetCapturedStderr();
  o.print_level = 5;
  testing::internal::CaptureStderr();
  const bb::CollocationResult verbose = bb::solve_collocation(bb::Problem{}, o);
  const std::string log = testing::internal::GetCapturedStderr();
  ASSERT_TRUE(quiet.converged()) << quiet.message;
  ASSERT_TRUE(verbose.converged()) << verbose.message;
  EXPECT_EQ(nothing, "");
  EXPECT_NE(log.find("EXIT: Optimal Solution Found."), std::string::npos) << log;
  EXPECT_EQ(verbose.z0, quiet.z0);  // the log changes nothing else
}

TEST(Collocation, ReproducesTheShootingCostAndThePapersCostate) {
  const bb::Solution& sh = paper_shooting();
  ASSERT_TRUE(sh.converged()) << sh.message;
  const bb::CollocationResult r = bb::solve_collocation(bb::Problem{});
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_EQ(r.intervals, bb::automatic_intervals(bb::Problem{}));
  ASSERT_EQ(r.t.size(), static_cast<std::size_t>(r.intervals) + 1);
  ASSERT_EQ(r.x.size(), r.t.size());
  ASSERT_EQ(r.u.size(), r.t.size());
  ASSERT_EQ(r.lambda.size(), r.t.size());
  ASSERT_EQ(r.x_mid.size(), r.t.size() - 1);
  ASSERT_EQ(r.u_mid.size(), r.t.size() - 1);
  EXPECT_EQ(r.t.back(), 6.0);
  // Measured 2e-9 relative on the automatic mesh (h^4 error, see automatic_intervals).
  EXPECT_NEAR(r.cost, sh.cost, 1e-8 * sh.cost);
  // Ipopt stops at tol = 1e-10 on the scaled KKT error; the defects are then at rounding level.
  EXPECT_LT(r.max_defect, 1e-9);
  EXPECT_LT((r.x.back() - bb::Problem{}.xf()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((r.z0.head<4>() - bb::Problem{}.x0()).cwiseAbs().maxCoeff(), 1e-12);
  const bb::Vec4 lam0 = r.z0.tail<4>();
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(lam0[i], paper_lambda0()[i], 1e-4 * std::abs(paper_lambda0()[i])) << i;
  }
  EXPECT_EQ(lam0, r.lambda.front());
}

// The costate estimates at all mesh points, and the control u = -lambda4 / (2R) they imply,
// against the shooting trajectory: the estimates converge at the scheme's order too.
TEST(Collocation, CostateEstimatesMatchShootingOnTheWholeMesh) {
  const bb::Solution& sh = paper_shooting();
  ASSERT_TRUE(sh.converged()) << sh.message;
  std::vector<double> err;
  for (int N : {20, 40, 80}) {
    const bb::CollocationResult r = solve_with(N);
    ASSERT_TRUE(r.converged()) << r.message;
    const std::vector<bb::Vec8> z = sh.evaluate(r.t);
    double e = 0.0;
    for (std::size_t k = 0; k < z.size(); ++k) {
      e = std::max(e, (r.lambda[k] - z[k].tail<4>()).cwiseAbs().maxCoeff());
      e = std::max(e, (r.x[k] - z[k].head<4>()).cwiseAbs().maxCoeff());
    }
    err.push_back(e);
  }
  // Measured 6.4e-2, 4.7e-3, 3.1e-4: orders 3.8 and 3.9.
  for (std::size_t i = 0; i + 1 < err.size(); ++i) {
    const double order = std::log2(err[i] / err[i + 1]);
    EXPECT_GT(order, 3.5) << i;
    EXPECT_LT(order, 4.5) << i;
  }
  EXPECT_LT(err.back(), 1e-3);
}

// Hermite-Simpson is fourth order, and Simpson's rule on its nodes keeps J at that order.
// Measured errors 4.5e-3, 3.3e-4, 2.1e-5 for N = 20, 40, 80 (orders 3.77, 3.94); N = 10 is
// not yet asymptotic (order 3.2 from 10 to 20), so it is left out.
TEST(Collocation, CostErrorFallsAtFourthOrder) {
  const bb::Solution& sh = paper_shooting();
  ASSERT_TRUE(sh.converged()) << sh.message;
  std::vector<double> err;
  for (int N : {20, 40, 80}) {
    const bb::CollocationResult r = solve_with(N);
    ASSERT_TRUE(r.converged()) << r.message;
    err.push_back(std::abs(r.cost - sh.cost));
  }
  for (std::size_t i = 0; i + 1 < err.size(); ++i) {
    const double order = std::log2(err[i] / err[i + 1]);
    EXPECT_GT(order, 3.5) << i;
    EXPECT_LT(order, 4.5) << i;
  }
}

// The dense output is the scheme's own interpolant: at a mesh point it is the mesh state and
// costate exactly (the cubic's other basis functions vanish there), and at a midpoint the
// cubic differs from the midpoint state by the Hermite defect xi_k, so by at most max_defect
// (plus rounding: the midpoint's s is 1/2 to a few ulps, and the terms are of size ~50).
TEST(Collocation, DenseOutputInterpolatesTheMesh) {
  const bb::Problem p = general_problem();
  bb::CollocationOptions o;
  o.intervals = 30;
  const bb::CollocationResult r = bb::solve_collocation(p, o);
  ASSERT_TRUE(r.converged()) << r.message;
  const std::vector<bb::Vec8> at_mesh = r.evaluate(p, r.t);
  const std::vector<bb::Vec8> at_mid = r.evaluate(p, r.t_mid);
  for (std::size_t k = 0; k < r.t.size(); ++k) {
    EXPECT_EQ(bb::Vec4(at_mesh[k].head<4>()), r.x[k]) << k;
    EXPECT_EQ(bb::Vec4(at_mesh[k].tail<4>()), r.lambda[k]) << k;
  }
  for (std::size_t k = 0; k < r.t_mid.size(); ++k) {
    EXPECT_LT((at_mid[k].head<4>() - r.x_mid[k]).cwiseAbs().maxCoeff(), r.max_defect + 1e-12) << k;
    // s = (t_mid - t_k) / h is 1/2 up to rounding: the costate is the mean to a few ulps.
    const bb::Vec4 mean = 0.5 * (r.lambda[k] + r.lambda[k + 1]);
    EXPECT_LT((at_mid[k].tail<4>() - mean).cwiseAbs().maxCoeff(), 1e-12) << k;
  }
  EXPECT_THROW(r.evaluate(p, {p.T() * (1.0 + 1e-12)}), bb::InvalidArgument);
  EXPECT_THROW(r.evaluate(p, {std::nan("")}), bb::InvalidArgument);
  bb::CollocationResult stopped = r;
  stopped.discard_answer();
  EXPECT_THROW(stopped.evaluate(p, {0.0}), bb::InvalidArgument);
}

TEST(Collocation, ControlBoundIsActiveAndMet) {
  constexpr int kN = 100;
  const bb::CollocationResult free = solve_with(kN);
  ASSERT_TRUE(free.converged()) << free.message;
  constexpr double kUmax = 1.5;
  ASSERT_GT(std::max(max_abs(free.u), max_abs(free.u_mid)), kUmax) << "bound would be inactive";
  bb::Limits bounds;
  bounds.umax = kUmax;
  const bb::CollocationResult r = solve_with(kN, limited(bb::Problem{}, bounds));
  ASSERT_TRUE(r.converged()) << r.message;
  // Ipopt projects its final point into the original bounds (honor_original_bounds), so
  // only rounding may exceed them.
  EXPECT_LE(max_abs(r.u), kUmax + 1e-8);
  EXPECT_LE(max_abs(r.u_mid), kUmax + 1e-8);
  EXPECT_GT(r.cost, free.cost);
  EXPECT_LT((r.x.back() - bb::Problem{}.xf()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT(r.max_defect, 1e-9);
}

TEST(Collocation, BeamAngleBoundIsActiveAndMet) {
  constexpr int kN = 100;
  const bb::CollocationResult free = solve_with(kN);
  ASSERT_TRUE(free.converged()) << free.message;
  constexpr double kThetaMax = 0.1;
  double theta = 0.0;
  for (const bb::Vec4& x : free.x) theta = std::max(theta, std::abs(x[2]));
  ASSERT_GT(theta, kThetaMax) << "bound would be inactive";
  bb::Limits bounds;
  bounds.theta_max = kThetaMax;
  const bb::CollocationResult r = solve_with(kN, limited(bb::Problem{}, bounds));
  ASSERT_TRUE(r.converged()) << r.message;
  for (const auto* xs : {&r.x, &r.x_mid}) {
    for (const bb::Vec4& x : *xs) EXPECT_LE(std::abs(x[2]), kThetaMax + 1e-8);
  }
  EXPECT_GT(r.cost, free.cost);
  EXPECT_LT((r.x.back() - bb::Problem{}.xf()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT(r.max_defect, 1e-9);
}

TEST(Collocation, BallPositionBoundBelowX0IsInfeasible) {
  bb::Limits bounds;
  bounds.r_max = 1.5;  // |x1(0)| = 2
  const bb::CollocationResult r = solve_with(40, limited(bb::Problem{}, bounds));
  EXPECT_EQ(r.status, bb::Status::Infeasible) << r.message;
  EXPECT_EQ(std::string(bb::status_name(r.status)), "infeasible");
  EXPECT_FALSE(r.message.empty());
}

TEST(Collocation, GeneralProblemConvergesAndMeetsItsTarget) {
  const bb::Problem p = general_problem();
  const bb::Solution sh = bb::solve_shooting(p);
  ASSERT_TRUE(sh.converged()) << sh.message;
  // This problem's faster transients give 2e-8 relative error in J on the automatic mesh
  // (240 intervals, measured); 1000 intervals bring the h^4 error to about 1e-10.
  bb::CollocationOptions o;
  o.intervals = 1000;
  const bb::CollocationResult r = bb::solve_collocation(p, o);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_NEAR(r.cost, sh.cost, 1e-8 * sh.cost);
  EXPECT_LT((r.x.back() - p.xf()).cwiseAbs().maxCoeff(), 1e-9);
  // Costate: both methods approximate the same lambda(0); 1e-4 relative as for the paper.
  EXPECT_LT((r.z0 - sh.z0).cwiseAbs().maxCoeff(), 1e-4 * sh.z0.cwiseAbs().maxCoeff());
}

TEST(Collocation, OptionsAreValidated) {
  const auto rejects = [](bb::CollocationOptions o, const std::string& field) {
    try {
      o.validate();
    } catch (const bb::InvalidArgument& e) {
      return std::string(e.what()).rfind(field, 0) == 0;
    }
    return false;
  };
  bb::CollocationOptions o;
  EXPECT_NO_THROW(o.validate());
  o.intervals = -1;
  EXPECT_TRUE(rejects(o, "intervals"));
  o = {};
  o.tol = 0.0;
  EXPECT_TRUE(rejects(o, "tol"));
  o = {};
  o.max_iter = -1;
  EXPECT_TRUE(rejects(o, "max_iter"));
  o = {};
  o.print_level = 13;
  EXPECT_TRUE(rejects(o, "print_level"));
  o = {};
  o.linear_solver.clear();
  EXPECT_TRUE(rejects(o, "linear_solver"));
  EXPECT_THROW(bb::solve_collocation(bb::Problem{}, o), bb::InvalidArgument);
}

// The limits are validated with the problem, naming the limit.
TEST(Collocation, LimitsAreValidatedWithTheProblem) {
  const auto rejects = [](const bb::Limits& limits, const std::string& field) {
    try {
      limited(bb::Problem{}, limits);
    } catch (const bb::InvalidArgument& e) {
      return std::string(e.what()).rfind(field + " must be a finite number > 0", 0) == 0;
    }
    return false;
  };
  bb::Limits l;
  l.umax = -1.0;
  EXPECT_TRUE(rejects(l, "umax"));
  l = {};
  l.theta_max = std::nan("");
  EXPECT_TRUE(rejects(l, "theta_max"));
  l = {};
  l.r_max = 0.0;
  EXPECT_TRUE(rejects(l, "r_max"));
  l = {};
  l.r_max = 3.0;
  EXPECT_EQ(limited(bb::Problem{}, l).limits().r_max, 3.0);
}

// Found by the Python fuzz tests: Ipopt ignores an option value it does not know and keeps its
// default, so linear_solver = "garbage" solved with MUMPS and reported success.
TEST(Collocation, UnknownOrUnavailableLinearSolverIsAnError) {
  bb::CollocationOptions o;
  o.intervals = 10;
  o.linear_solver = "garbage";
  try {
    bb::solve_collocation(bb::Problem{}, o);
    ADD_FAILURE() << "an unknown linear solver was accepted";
  } catch (const bb::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("linear_solver"), std::string::npos) << e.what();
  }
  // MA27 is a valid name; without the HSL library (Debian's Ipopt) Ipopt returns
  // Invalid_Option, which is a usage error too. With HSL installed it simply solves.
  o.linear_solver = "ma27";
  try {
    EXPECT_TRUE(bb::solve_collocation(bb::Problem{}, o).converged());
  } catch (const bb::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("linear_solver 'ma27'"), std::string::npos) << e.what();
  }
}

// Found by the Python stress test: MUMPS (Debian 12, 5.5.1, sequential) keeps global state,
// and two Ipopt solves in parallel threads aborted the process ("PB allocation in
// DMUMPS_LOAD_INIT", MPI_ABORT). Collocation now holds a process-wide lock around each Ipopt
// application; the solves must then also give exactly the serial results.
TEST(Collocation, ConcurrentSolvesAreSafeAndGiveTheSerialResults) {
  constexpr int kThreads = 8;
  constexpr int kPerThread = 4;
  std::vector<bb::Problem> problems;
  for (int i = 0; i < kThreads * kPerThread; ++i) {
    problems.emplace_back(0.7143, 9.81, 3.0 + 0.1 * i, bb::Vec4(2.0 - 0.1 * i, 0.0, 0.0, 0.0),
                          bb::Vec4::Zero(), bb::Vec4::Ones(), 1.0);
  }
  bb::CollocationOptions o;
  o.intervals = 30;
  std::vector<bb::CollocationResult> serial, parallel(problems.size());
  for (const bb::Problem& p : problems) serial.push_back(bb::solve_collocation(p, o));
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int j = 0; j < kPerThread; ++j) {
        const std::size_t i = static_cast<std::size_t>(t * kPerThread + j);
        parallel[i] = bb::solve_collocation(problems[i], o);
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (std::size_t i = 0; i < problems.size(); ++i) {
    ASSERT_TRUE(serial[i].converged()) << serial[i].message;
    EXPECT_EQ(parallel[i].status, serial[i].status);
    EXPECT_EQ(parallel[i].ipopt_iterations, serial[i].ipopt_iterations);
    EXPECT_EQ(parallel[i].cost, serial[i].cost);  // bit for bit
    EXPECT_EQ(parallel[i].z0, serial[i].z0);
  }
}

// The same solve, repeated, gives the same answer bit for bit. Before MUMPS's ordering was
// fixed to AMD (see make_app), its automatic choice (SCOTCH or METIS, both randomised in
// Debian 12) gave 5 different z0 in 8 repeats of this case, differing in the last 1-3 bits.
// The paper's default mesh was already reproducible, hence the larger, harder problem.
TEST(Collocation, RepeatedSolvesAgreeBitForBit) {
  const bb::Problem hard(0.7143, 9.81, 20.0, bb::Vec4(-3.0, 0.5, 0.3, -0.5), bb::Vec4::Zero(),
                         bb::Vec4(10.0, 1.0, 10.0, 1.0), 0.1);
  bb::CollocationOptions o;
  o.intervals = 608;
  const bb::CollocationResult reference = bb::solve_collocation(hard, o);
  ASSERT_TRUE(reference.converged()) << reference.message;
  for (int repeat = 0; repeat < 7; ++repeat) {
    const bb::CollocationResult r = bb::solve_collocation(hard, o);
    EXPECT_EQ(r.ipopt_iterations, reference.ipopt_iterations) << "repeat " << repeat;
    EXPECT_EQ(r.cost, reference.cost) << "repeat " << repeat;
    EXPECT_EQ(r.z0, reference.z0) << "repeat " << repeat;
  }
}

// The fixed-end problems (every component of x(T) fixed, T fixed) solve as the build of commit
// d4d86b6 did, before collocation learnt free final conditions: the same NLP (unknowns, rows,
// values), with the same iteration counts, to the answers that build wrote into
// collocation_reference.hpp (write_collocation_reference.py). Bit for bit until the Jacobian and
// Hessian were stored as dense blocks (collocation.cpp, kJacPattern) and Ipopt started from the
// linear-quadratic guess's multipliers: MUMPS then orders and factors the KKT matrix
// differently, Ipopt's first iterate differs, and the answers move by a few units in the last
// place (largest difference measured: 1.9e-15 relative to max(|v|, 1) over cost, z0 and
// lambda(T); x_0 itself meets x_0 - x0 = 0 to 5e-20 instead of 1e-33), far below Ipopt's tol of
// 1e-10, which bounds how far any converged answer may be from the NLP's solution. kRounding is
// that with a margin of about 50. The reference is this machine's (Debian 12's Ipopt, MUMPS with
// AMD, OpenBLAS): another BLAS or compiler may round differently.
TEST(Collocation, FixedEndAnswersAreUnchangedToRounding) {
  constexpr double kRounding = 1e-13;
  const auto near = [](double v, double reference) {
    return std::abs(v - reference) <= kRounding * std::max(std::abs(reference), 1.0);
  };
  const auto problem = [](const std::string& name) {
    if (name == "paper_umax") {
      bb::Limits l;
      l.umax = 1.5;
      return limited(bb::Problem{}, l);
    }
    return name == "general" ? general_problem() : bb::Problem{};
  };
  for (const reference::FixedEnd& ref : reference::kFixedEnd) {
    bb::CollocationOptions o;
    o.intervals = ref.intervals;
    o.mesh_tol = ref.mesh_tol;
    const bb::Problem p = problem(ref.name);
    const bb::CollocationResult r = bb::solve_collocation(p, o);
    ASSERT_TRUE(r.converged()) << ref.name << ": " << r.message;
    EXPECT_EQ(r.intervals, ref.final_intervals) << ref.name;
    EXPECT_EQ(r.ipopt_iterations, ref.ipopt_iterations) << ref.name;
    EXPECT_PRED2(near, r.cost, ref.cost) << ref.name;
    for (int i = 0; i < 8; ++i) EXPECT_PRED2(near, r.z0[i], ref.z0[i]) << ref.name << " z0 " << i;
    for (int i = 0; i < 4; ++i) {
      EXPECT_PRED2(near, r.lambda.back()[i], ref.lambda_T[i]) << ref.name << " lambda(T) " << i;
    }
    EXPECT_EQ(r.T_opt, p.T()) << ref.name;  // the fixed T, exactly
    EXPECT_EQ(r.t.back(), p.T()) << ref.name;
  }
}

// Ipopt reads an options file "ipopt.opt" from the working directory unless told not to; a
// stray one must not change our solves. Here it would stop Ipopt after one iteration.
TEST(Collocation, IgnoresAnIpoptOptionsFileInTheWorkingDirectory) {
  const bb::CollocationResult reference = solve_with(60);
  ASSERT_TRUE(reference.converged()) << reference.message;
  ASSERT_GT(reference.ipopt_iterations, 1);
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("ballbeam_ipopt_opt_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  { std::ofstream(dir / "ipopt.opt") << "max_iter 1\nmumps_pivot_order 3\n"; }
  const std::filesystem::path cwd = std::filesystem::current_path();
  std::filesystem::current_path(dir);
  const bb::CollocationResult r = solve_with(60);
  std::filesystem::current_path(cwd);
  std::filesystem::remove_all(dir);
  EXPECT_TRUE(r.converged()) << r.message;
  EXPECT_EQ(r.ipopt_iterations, reference.ipopt_iterations);
  EXPECT_EQ(r.z0, reference.z0);
}

// Mesh refinement from 20 intervals to mesh_tol = 1e-8 on the paper's problem. Measured:
// estimates 6.4e-4, 5.0e-6, 1.1e-8, 9.9e-9 on 20, 100, 237, 239 intervals (3 re-solves, 1-3
// Ipopt iterations each from the interpolated warm start); cost error 4.5e-3 -> 3.8e-8;
// lambda(0) within 1e-8 relative of the paper.
TEST(Collocation, MeshRefinementMeetsItsToleranceAndImprovesTheAnswer) {
  const bb::Solution& sh = paper_shooting();
  ASSERT_TRUE(sh.converged()) << sh.message;
  bb::CollocationOptions o;
  o.intervals = 20;
  o.mesh_tol = 1e-8;
  const bb::CollocationResult r = bb::solve_collocation(bb::Problem{}, o);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_NE(r.message.find("mesh tolerance"), std::string::npos) << r.message;
  EXPECT_EQ(r.message.find("NOT met"), std::string::npos) << r.message;
  EXPECT_LE(r.error_estimate, o.mesh_tol);
  EXPECT_GE(r.mesh_iterations, 1);
  ASSERT_EQ(r.mesh_history.size(), static_cast<std::size_t>(r.mesh_iterations) + 1);
  EXPECT_EQ(r.mesh_history.front().intervals, 20);
  EXPECT_EQ(r.mesh_history.back().intervals, r.intervals);
  EXPECT_EQ(r.mesh_history.back().error_estimate, r.error_estimate);
  ASSERT_EQ(r.interval_error.size(), static_cast<std::size_t>(r.intervals));
  EXPECT_EQ(*std::max_element(r.interval_error.begin(), r.interval_error.end()), r.error_estimate);

  // The reported mesh is the refined, non-uniform one, and the arrays follow it.
  ASSERT_EQ(r.t.size(), static_cast<std::size_t>(r.intervals) + 1);
  ASSERT_EQ(r.x.size(), r.t.size());
  ASSERT_EQ(r.lambda.size(), r.t.size());
  ASSERT_EQ(r.t_mid.size(), r.t.size() - 1);
  EXPECT_EQ(r.t.front(), 0.0);
  EXPECT_EQ(r.t.back(), 6.0);
  double hmin = 1e300, hmax = 0.0;
  for (std::size_t k = 0; k + 1 < r.t.size(); ++k) {
    const double h = r.t[k + 1] - r.t[k];
    ASSERT_GT(h, 0.0) << k;
    EXPECT_NEAR(r.t_mid[k], r.t[k] + 0.5 * h, 1e-15) << k;
    hmin = std::min(hmin, h);
    hmax = std::max(hmax, h);
  }
  EXPECT_GT(hmax, 2.0 * hmin) << "mesh should be non-uniform";

  EXPECT_LT(std::abs(r.cost - sh.cost), std::abs(r.mesh_history.front().cost - sh.cost));
  // Measured 3.8e-8 absolute (4.5e-9 relative); 1e-7 relative leaves a margin of 20.
  EXPECT_NEAR(r.cost, sh.cost, 1e-7 * sh.cost);
  EXPECT_NEAR(sh.cost, 8.36495000092, 1e-9);  // the paper's J*, to its digits
  EXPECT_LT(r.max_defect, 1e-9);
  const bb::Vec4 lam0 = r.z0.tail<4>();
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(lam0[i], paper_lambda0()[i], 1e-4 * std::abs(paper_lambda0()[i])) << i;
  }
  // The costate on the non-uniform mesh still matches shooting everywhere (measured 4e-6).
  const std::vector<bb::Vec8> z = sh.evaluate(r.t);
  double e = 0.0;
  for (std::size_t k = 0; k < z.size(); ++k) {
    e = std::max(e, (r.lambda[k] - z[k].tail<4>()).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(e, 1e-4);
}

// The estimate is consistent with the true error on uniform meshes: both fall like h^4
// (estimate measured 9.0e-5, 1.1e-5, 9.0e-7, 6.5e-8 for N = 40..320, orders 3.0, 3.6, 3.8:
// it reaches its asymptotic order 4 more slowly than the cost error, 3.7, 3.9, 4.0), and it
// tracks the cost error within a small factor (dJ / eta = 3.7, 2.0, 1.5, 1.3).
TEST(Collocation, ErrorEstimateFallsLikeTheCostError) {
  const bb::Solution& sh = paper_shooting();
  ASSERT_TRUE(sh.converged()) << sh.message;
  std::vector<double> eta, dJ;
  for (int N : {80, 160, 320}) {
    const bb::CollocationResult r = solve_with(N);
    ASSERT_TRUE(r.converged()) << r.message;
    EXPECT_EQ(r.mesh_iterations, 0);  // mesh_tol = 0: no refinement, but an estimate
    EXPECT_GT(r.error_estimate, 0.0);
    eta.push_back(r.error_estimate);
    dJ.push_back(std::abs(r.cost - sh.cost));
  }
  for (std::size_t i = 0; i + 1 < eta.size(); ++i) {
    const double order_eta = std::log2(eta[i] / eta[i + 1]);
    const double order_J = std::log2(dJ[i] / dJ[i + 1]);
    EXPECT_GT(order_eta, 3.3) << i;
    EXPECT_LT(order_eta, 4.5) << i;
    EXPECT_GT(order_J, 3.5) << i;
    EXPECT_LT(order_J, 4.5) << i;
    EXPECT_GT(dJ[i] / eta[i], 0.3) << i;
    EXPECT_LT(dJ[i] / eta[i], 10.0) << i;
  }
}

// A refinement that is stopped early keeps the last converged solve and says so.
TEST(Collocation, MeshRefinementStopsAtMaxMeshIterations) {
  bb::CollocationOptions o;
  o.intervals = 20;
  o.mesh_tol = 1e-8;
  o.max_mesh_iterations = 1;
  const bb::CollocationResult r = bb::solve_collocation(bb::Problem{}, o);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_EQ(r.mesh_iterations, 1);
  EXPECT_GT(r.error_estimate, o.mesh_tol);
  EXPECT_NE(r.message.find("NOT met"), std::string::npos) << r.message;
  EXPECT_EQ(r.intervals, r.mesh_history.back().intervals);
  EXPECT_GT(r.intervals, 20);
}

TEST(Collocation, MeshOptionsAreValidated) {
  bb::CollocationOptions o;
  o.mesh_tol = -1e-8;
  EXPECT_THROW(o.validate(), bb::InvalidArgument);
  o.mesh_tol = std::nan("");
  EXPECT_THROW(o.validate(), bb::InvalidArgument);
  o = {};
  o.max_mesh_iterations = -1;
  EXPECT_THROW(o.validate(), bb::InvalidArgument);
}

// -- free final states and free final time --------------------------------------------------

namespace {

// The Simpson sum of L over a result's mesh (the objective without phi), recomputed.
double simpson_running_cost(const bb::Problem& p, const bb::CollocationResult& r) {
  double J = 0.0;
  for (std::size_t k = 0; k + 1 < r.t.size(); ++k) {
    J += (r.t[k + 1] - r.t[k]) / 6.0 *
         (bb::running_cost(p, r.x[k], r.u[k]) + 4.0 * bb::running_cost(p, r.x_mid[k], r.u_mid[k]) +
          bb::running_cost(p, r.x[k + 1], r.u[k + 1]));
  }
  return J;
}

// max |H_k + w| over the mesh, H = L + lambda^T f at the collocation's own control.
double hamiltonian_deviation(const bb::Problem& p, const bb::CollocationResult& r, double w) {
  double worst = 0.0;
  for (std::size_t k = 0; k < r.t.size(); ++k) {
    bb::Vec8 z;
    z << r.x[k], r.lambda[k];
    worst = std::max(worst, std::abs(bb::hamiltonian(p, z, r.u[k]) + w));
  }
  return worst;
}

// z(T) of the state/costate system integrated from a collocation's z0 (tight tolerances).
bb::Vec8 flow_from(const bb::Problem& p, const bb::Vec8& z0) {
  bb::Flow flow(p, bb::FlowSettings{});
  bb::SegmentRequest request;
  request.t1 = p.T();
  request.z0 = z0;
  const bb::SegmentResult s = flow.integrate(request);
  EXPECT_TRUE(s.ok) << s.message;
  return s.z1;
}

}  // namespace

// x3(T), x4(T) free with S = (0, 0, 1, 1): the fixed x1, x2 end at xf, the free ones do not,
// the cost is J_h + phi, and the costate estimate at t_N meets the transversality condition
// lambda_i(T) = 2 S_i (x_i(T) - xf_i) (collocation.hpp, "Costate estimate").
TEST(Collocation, FreeFinalStatesMeetTheTransversalityCondition) {
  const bb::Problem p = ending(bb::Problem{}, free_final(kFree34, bb::Vec4(0, 0, 1, 1)));
  const bb::CollocationResult r = solve_with(480, p);
  ASSERT_TRUE(r.converged()) << r.message;
  const bb::Vec4 xT = r.x.back(), lT = r.lambda.back();
  // Ipopt's tol = 1e-10 bounds the constraint violation: the fixed ends are met (measured 0).
  EXPECT_LT(std::abs(xT[0] - p.xf()[0]) + std::abs(xT[1] - p.xf()[1]), 1e-9);
  // The free ones are not pinned: x3(T) = -9.9e-3, x4(T) = -7.2e-3 (measured).
  EXPECT_GT(std::abs(xT[2]), 1e-3);
  EXPECT_GT(std::abs(xT[3]), 1e-3);
  // The discrete transversality condition is the stationarity in x_N, met to Ipopt's tol
  // (measured 3.5e-18); lambda_3, 4 are of order 1e-2, so 1e-9 is a relative 1e-7.
  for (int i = 2; i < 4; ++i) {
    EXPECT_NEAR(lT[i], 2.0 * p.S()[i] * (xT[i] - p.xf()[i]), 1e-9) << i;
  }
  // The cost includes phi = x3(T)^2 + x4(T)^2: the Simpson sum recomputed plus phi, equal up
  // to the rounding of the summation order (1e-13 relative on J ~ 8).
  const double phi = bb::terminal_cost(p, xT, p.T());
  EXPECT_GT(phi, 1e-5);  // 1.5e-4: not negligible against the tolerance
  EXPECT_NEAR(r.cost, simpson_running_cost(p, r) + phi, 1e-12 * r.cost);
  EXPECT_LT(r.max_defect, 1e-9);
  // And its relaxed end makes it cheaper than the fixed end (8.36224 against 8.36495).
  EXPECT_LT(r.cost, solve_with(480, bb::Problem{}).cost - 1e-3);
}

// The continuous transversality condition, to the discretisation error: the state/costate
// system integrated from the collocation's z0 misses the end conditions (terminal_residual)
// by 3.5e-2, 2.2e-3 and 1.4e-4 for N = 240, 480, 960 (measured): the h^4 error of z0,
// amplified by the system's growth over [0, T]. Each halving of h must gain at least 10 of
// the 16 that h^4 predicts.
TEST(Collocation, TransversalityHoldsToTheDiscretisationError) {
  const bb::Problem p = ending(bb::Problem{}, free_final(kFree34, bb::Vec4(0, 0, 1, 1)));
  std::vector<double> miss;
  for (int N : {240, 480, 960}) {
    const bb::CollocationResult r = solve_with(N, p);
    ASSERT_TRUE(r.converged()) << r.message;
    miss.push_back(bb::terminal_residual(p, flow_from(p, r.z0)).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(miss[0] / miss[1], 10.0);
  EXPECT_GT(miss[1] / miss[2], 10.0);
  EXPECT_LT(miss[2], 1e-3);
}

// A penalty S (x(T) - xf)^2 on every component tends to the fixed end as S grows, at the rate
// theory gives: with the transversality condition x(T) - xf = lambda(T) / (2 S) and lambda(T)
// tending to the fixed-end costate, S (x(T) - xf) -> lambda_fixed(T) / 2 and |x(T) - xf| falls
// like 1/S. The rate is asymptotic: it holds once 2 S dominates the curvature of the
// fixed-end cost in x(T); measured ratios of successive |x(T) - xf| are 2.8, 3.3, 7.3, 9.6 for
// S = 1 -> 10 -> 100 -> 1000 -> 10000, and the relative distance of S (x(T) - xf) from
// lambda_fixed(T) / 2 is 4.3e-2 at S = 1000 and 4.5e-3 at S = 10000 (itself O(1/S)).
TEST(Collocation, TerminalPenaltyApproachesTheFixedEndLikeOneOverS) {
  const bb::CollocationResult fixed = solve_with(480, bb::Problem{});
  ASSERT_TRUE(fixed.converged()) << fixed.message;
  const bb::Vec4 half_lambda = 0.5 * fixed.lambda.back();
  std::vector<double> error, distance, cost;
  for (double S : {1.0, 10.0, 100.0, 1000.0, 10000.0}) {
    const bb::Problem p = ending(bb::Problem{}, free_final(0b1111, bb::Vec4::Constant(S)));
    const bb::CollocationResult r = solve_with(480, p);
    ASSERT_TRUE(r.converged()) << r.message;
    const bb::Vec4 e = r.x.back() - p.xf();
    error.push_back(e.norm());
    distance.push_back((S * e - half_lambda).norm() / half_lambda.norm());
    cost.push_back(r.cost);
  }
  for (std::size_t i = 0; i + 1 < error.size(); ++i) {
    EXPECT_GT(error[i] / error[i + 1], 2.0) << i;  // always falling, by at least 2.8
    EXPECT_LT(cost[i], cost[i + 1]) << i;          // a relaxation: cheaper, ever less so
    EXPECT_LT(cost[i + 1], fixed.cost) << i;
  }
  // The last ratio within 20% of the 10 of 1/S (measured 9.6).
  EXPECT_NEAR(error[3] / error[4], 10.0, 2.0);
  // S (x(T) - xf) -> lambda_fixed(T) / 2, the distance falling like 1/S too (measured 9.6).
  EXPECT_LT(distance[4], 1e-2);
  EXPECT_NEAR(distance[3] / distance[4], 10.0, 3.0);
}

// Free final time at the price w: T_opt minimises J*(T) + w T. Fixed-T solves at T_opt and
// T_opt +- 0.05 on the same mesh: at T_opt the NLP's answer is the free-T one (the same
// uniform mesh in tau, the same equations), and the neighbours cost more by about
// V''(T_opt) dT^2 / 2 (measured 4.2e-3 and 3.8e-3 for w = 1, 5.0e-4 and 4.4e-4 for w = 0.1),
// asserted above 1e-5, a thousand times the mesh's h^4 error of J (~1e-8). Their central difference
// is dJ*/dT = -w to O(dT^2) (measured -1.0039 and -0.10057). H = L + lambda^T f is -w along the
// trajectory to the costate estimate's h^4 error (measured max |H + w| 5.4e-8 and 8.0e-8).
TEST(Collocation, FreeFinalTimeBeatsItsNeighboursAndHasHEqualToMinusW) {
  for (double w : {1.0, 0.1}) {
    const bb::Problem p = ending(bb::Problem{}, free_time(w));
    const bb::CollocationResult r = solve_with(480, p);
    ASSERT_TRUE(r.converged()) << r.message;
    EXPECT_GT(r.T_opt, 3.0) << w;  // 3.8166 (w = 1), 4.4809 (w = 0.1)
    EXPECT_LT(r.T_opt, 5.0) << w;
    EXPECT_EQ(r.t.front(), 0.0);
    EXPECT_EQ(r.t.back(), r.T_opt);  // the mesh spans [0, T_opt] exactly
    // Bracketed, Ipopt converges in 9 and 8 iterations (27 and more without, collocation.hpp).
    EXPECT_LE(r.ipopt_iterations, 20) << w;
    EXPECT_LT(hamiltonian_deviation(p, r, w), 1e-6) << w;
    EXPECT_NEAR(r.cost, simpson_running_cost(p, r) + w * r.T_opt, 1e-12 * r.cost) << w;

    const auto fixed_at = [&](double T) {
      const bb::CollocationResult s = solve_with(480, bb::Problem{}.with_T(T));
      EXPECT_TRUE(s.converged()) << s.message;
      return s.cost + w * T;
    };
    const double dT = 0.05;
    const double at = fixed_at(r.T_opt), below = fixed_at(r.T_opt - dT),
                 above = fixed_at(r.T_opt + dT);
    EXPECT_NEAR(at, r.cost, 1e-9 * r.cost) << w;  // measured 4e-15 apart
    EXPECT_GT(below - r.cost, 1e-5) << w;
    EXPECT_GT(above - r.cost, 1e-5) << w;
    const double slope = (above - w * (r.T_opt + dT) - (below - w * (r.T_opt - dT))) / (2 * dT);
    EXPECT_NEAR(slope, -w, 0.02 * w) << w;
  }
}

// The bracket moves: from guesses far above the optimum (20, 100 for 3.8166) the answer is the
// same as from T = 6, after 2 and 4 re-centrings (measured), to the mesh's precision; from a
// fine mesh (N = 960, where the unbracketed NLP wandered) in 9 iterations.
TEST(Collocation, FreeFinalTimeDoesNotDependOnTheGuess) {
  const bb::Problem paper = ending(bb::Problem{}, free_time(1.0));
  const bb::CollocationResult reference = solve_with(480, paper);
  ASSERT_TRUE(reference.converged()) << reference.message;
  for (double guess : {20.0, 100.0}) {
    const bb::CollocationResult r = solve_with(480, paper.with_T(guess));
    ASSERT_TRUE(r.converged()) << r.message;
    EXPECT_NE(r.message.find("bracket moved"), std::string::npos) << r.message;
    // The same NLP solution from another start, to Ipopt's tol = 1e-10 (measured 1.4e-12
    // apart in T_opt, 2e-14 in J).
    EXPECT_NEAR(r.T_opt, reference.T_opt, 1e-8) << guess;
    EXPECT_NEAR(r.cost, reference.cost, 1e-9) << guess;
  }
  const bb::CollocationResult fine = solve_with(960, paper);
  ASSERT_TRUE(fine.converged()) << fine.message;
  EXPECT_LE(fine.ipopt_iterations, 20);
  // T_opt's mesh error: 2.0e-10 between N = 480 and 960 (measured, h^4).
  EXPECT_NEAR(fine.T_opt, reference.T_opt, 1e-7);
}

// With |u| <= 1 a growing price of time shortens the manoeuvre towards the minimum time: T_opt
// falls (measured 3.8716, 3.3422, 3.2962, 3.2957 for w = 1, 10, 100, 1000), the control
// saturates, and a fixed T 1% shorter than T_opt(w = 1000) is infeasible. H = -w to the
// costate estimate's error, larger where u switches between the bound and the interior
// (measured max |H + w| / w: 8.7e-5, 8.7e-6, 1.0e-4 for w = 1, 10, 100).
TEST(Collocation, FreeFinalTimeWithAControlLimitTendsToTheMinimumTime) {
  bb::Limits limits;
  limits.umax = 1.0;
  constexpr double kBoundSlack = 1e-7;  // Ipopt's bound_relax_factor 1e-8, times ten
  double previous = 6.0;
  for (double w : {1.0, 10.0, 100.0, 1000.0}) {
    const bb::Problem p = ending(bb::Problem{}, free_time(w), limits);
    const bb::CollocationResult r = solve_with(480, p);
    ASSERT_TRUE(r.converged()) << r.message;
    EXPECT_LT(r.T_opt, previous) << w;
    previous = r.T_opt;
    const double peak = std::max(max_abs(r.u), max_abs(r.u_mid));
    EXPECT_LE(peak, 1.0 + kBoundSlack) << w;
    EXPECT_GE(peak, 1.0 - kBoundSlack) << w;
    if (w <= 100.0) {
      EXPECT_LT(hamiltonian_deviation(p, r, w), 1e-3 * w) << w;
    }
  }
  const bb::CollocationResult shorter =
      solve_with(480, limited(bb::Problem{}.with_T(0.99 * previous), limits));
  EXPECT_EQ(shorter.status, bb::Status::Infeasible) << shorter.message;
  EXPECT_TRUE(solve_with(480, limited(bb::Problem{}.with_T(previous), limits)).converged());
}

// Mesh refinement with a free T refines in tau and keeps T: from 20 intervals to mesh_tol
// 1e-8 (3 refinements, 218 intervals, measured) it ends on the uniform fine answer to the
// mesh's error (measured 2.6e-10 relative in T_opt, 2.9e-9 in J from N = 960). H = -w to
// 1.0e-5 (measured; the non-uniform mesh's coarser intervals, as for a fixed T, where H
// spreads by 1.3e-5 on the refined mesh of the paper's problem).
TEST(Collocation, MeshRefinementWithAFreeFinalTime) {
  const bb::Problem p = ending(bb::Problem{}, free_time(1.0));
  bb::CollocationOptions o;
  o.intervals = 20;
  o.mesh_tol = 1e-8;
  const bb::CollocationResult r = bb::solve_collocation(p, o);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_GT(r.mesh_iterations, 0);
  EXPECT_LE(r.error_estimate, o.mesh_tol);
  EXPECT_EQ(r.t.back(), r.T_opt);
  const bb::CollocationResult fine = solve_with(960, p);
  ASSERT_TRUE(fine.converged()) << fine.message;
  EXPECT_NEAR(r.T_opt, fine.T_opt, 1e-8 * fine.T_opt);
  EXPECT_NEAR(r.cost, fine.cost, 1e-8 * fine.cost);
  EXPECT_LT(hamiltonian_deviation(p, r, 1.0), 1e-4);
}

// Free components and a free T together: both transversality conditions hold.
TEST(Collocation, FreeFinalStatesAndTimeTogether) {
  const bb::Problem p =
      ending(bb::Problem{}, free_time(1.0, free_final(kFree34, bb::Vec4(0, 0, 1, 1))));
  const bb::CollocationResult r = solve_with(480, p);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_LT(r.T_opt, 3.8166);  // 3.0381: the relaxed end is reached sooner than the fixed one
  for (int i = 2; i < 4; ++i) {
    EXPECT_NEAR(r.lambda.back()[i], 2.0 * (r.x.back()[i] - p.xf()[i]), 1e-9) << i;
  }
  EXPECT_LT(hamiltonian_deviation(p, r, 1.0), 1e-6);  // measured 2.2e-8
  EXPECT_NEAR(r.cost, simpson_running_cost(p, r) + bb::terminal_cost(p, r.x.back(), r.T_opt),
              1e-12 * r.cost);
}

// T_opt is the problem's T when T is fixed, and NaN for a free T without an answer.
TEST(Collocation, TOptOfAStoppedSolve) {
  bb::CollocationOptions o;
  o.intervals = 40;
  o.cancel = std::make_shared<bb::CancelToken>();
  o.cancel->set();
  const bb::CollocationResult fixed = bb::solve_collocation(bb::Problem{}, o);
  EXPECT_EQ(fixed.status, bb::Status::Interrupted) << fixed.message;
  EXPECT_EQ(fixed.T_opt, 6.0);
  const bb::CollocationResult free =
      bb::solve_collocation(ending(bb::Problem{}, free_time(1.0)), o);
  EXPECT_EQ(free.status, bb::Status::Interrupted) << free.message;
  EXPECT_TRUE(std::isnan(free.T_opt));
  EXPECT_TRUE(free.t.empty());
}
