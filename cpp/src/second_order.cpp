#include "ballbeam/second_order.hpp"

#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <boost/numeric/odeint/stepper/controlled_runge_kutta.hpp>
#include <boost/numeric/odeint/stepper/generation.hpp>
#include <boost/numeric/odeint/stepper/runge_kutta_fehlberg78.hpp>
#include <cmath>
#include <string>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"

namespace ballbeam {
namespace {

namespace odeint = boost::numeric::odeint;

/// z (8 numbers) and the 8 x 4 basis Y of the linearised system, column-major.
using State = std::array<double, 8 + 32>;
using Basis = Eigen::Matrix<double, 8, 4>;

/// Accepted steps a segment may take (the residual passes' default limit).
constexpr long kMaxSteps = 100000;
/// A base trajectory beyond this magnitude has diverged (as the flow's default blow-up).
constexpr double kBlowup = 1e10;
/// The bisection locating a conjugate point stops at this fraction of T.
constexpr double kLocateTol = 1e-9;
/// The screening pass: a test at kScreenTol with its own floor (kScreenFloor, the same
/// hundredfold margin over the tolerance as kJacobiFloor's). Its answer stands when it finds a
/// minimum with every sample after the first trusted one trusted; anything else (a sign
/// change, a sample below its floor) is decided by the test at the caller's tolerance.
constexpr double kScreenTol = 1e-7;
constexpr double kScreenFloor = 100.0 * kScreenTol;

// odeint copies the stepper into its controller, std::array work space and all, before the
// work space is first written; GCC takes the copy for a use of uninitialised values (as in
// flow.cpp). Kept out of line so that the warning, if any, is raised here and nowhere else.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
[[gnu::noinline]]
#endif
auto make_stepper(double tol) {
  return odeint::make_controlled(tol, tol, odeint::runge_kutta_fehlberg78<State>());
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
using Stepper = decltype(make_stepper(1.0));

Eigen::Map<const Vec8> z_of(const State& y) {
  return Eigen::Map<const Vec8>(y.data());
}
Eigen::Map<Basis> basis_of(State& y) {
  return Eigen::Map<Basis>(y.data() + 8);
}

/// The state/costate system and its linearisation, in reversed time s = -t:
/// dz/ds = -F(z), dY/ds = -(dF/dz)(z) Y.
struct BackwardRhs {
  const Problem* problem;
  void operator()(const State& y, State& dy, double /*s*/) const {
    const auto z = z_of(y);
    Eigen::Map<Vec8>(dy.data()) = -hamiltonian_rhs(*problem, z);
    const Eigen::Map<const Basis> Y(y.data() + 8);
    Eigen::Map<Basis>(dy.data() + 8) = -hamiltonian_jacobian(*problem, z) * Y;
  }
};

/// One sample of the test: det X_Q and the smallest singular value of X_Q, or a lower bound
/// of it above kJacobiFloor (enough to trust the sample).
struct Sample {
  double det = 0.0;
  double sigma_min = 0.0;
  double floor = kJacobiFloor;
  bool trusted() const { return sigma_min > floor; }
  int sign() const { return det > 0.0 ? 1 : -1; }
};

/// Replace Y by the orthonormal Q of Y = Q R with diag(R) > 0 (same span, same sign of
/// det X) and sample it, trusting it above `floor`.
Sample normalise(State& y, double floor) {
  auto Y = basis_of(y);
  const Eigen::HouseholderQR<Basis> qr(Y);
  Basis Q = qr.householderQ() * Basis::Identity();
  for (int j = 0; j < 4; ++j) {
    if (qr.matrixQR()(j, j) < 0.0) Q.col(j) = -Q.col(j);
  }
  Y = Q;
  const Mat4 X = Q.topRows<4>();
  const double det = X.determinant();
  // X's singular values are at most 1 (Q is orthonormal), so |det| <= sigma_min: a
  // determinant above the floor already trusts the sample, and the SVD is needed only below.
  if (std::abs(det) > floor) return {det, std::abs(det), floor};
  return {det, Eigen::JacobiSVD<Mat4>(X).singularValues()(3), floor};
}

/// The terminal Lagrangian subspace: (0, e_i) for a fixed component, (e_i, 2 S_i e_i) for a
/// free one (phi_xx = diag(2 S_i)).
Basis terminal_basis(const Problem& p) {
  Basis Y = Basis::Zero();
  for (int i = 0; i < 4; ++i) {
    if (p.free_final(i)) {
      Y(i, i) = 1.0;
      Y(4 + i, i) = 2.0 * p.S()[i];
    } else {
      Y(4 + i, i) = 1.0;
    }
  }
  return Y;
}

/// Integrates the backward system with RKF78 (Boost.Odeint, as the flow) and keeps the
/// sign bookkeeping of the test.
class Marcher {
 public:
  Marcher(const Problem& problem, double tol, double floor)
      : problem_(problem), stepper_(make_stepper(tol)), floor_(floor) {}

  /// Integrate y from s0 to s1 > s0 (reversed time), normalising y after every accepted step
  /// and passing its sample to observe(s, sample); false, with failure() set, when the
  /// integration fails.
  template <class Observe>
  bool march(State& y, double s0, double s1, Observe&& observe) {
    double s = s0, dt = std::min(dt_, s1 - s0);
    for (long steps = 0; s1 - s > 1e-14 * std::max(1.0, std::abs(s1));) {
      if (steps >= kMaxSteps) return fail("too many steps", s);
      dt = std::min(dt, s1 - s);
      if (stepper_.try_step(BackwardRhs{&problem_}, y, s, dt) == odeint::fail) {
        if (dt < 1e-14 * std::max(1.0, std::abs(s))) return fail("the step size underflowed", s);
        continue;
      }
      ++steps;
      if (!(z_of(y).cwiseAbs().maxCoeff() <= kBlowup) ||
          !Eigen::Map<const Eigen::Matrix<double, 40, 1>>(y.data()).allFinite()) {
        return fail("the extremal diverged", s);
      }
      dt_ = dt;
      observe(s, normalise(y, floor_));
    }
    return true;
  }

  /// Bisect [sa, sb] for the sign change of det X_Q, from the state ya at sa whose sample
  /// has sign `sign_a`; returns the time t = -s of the change.
  double locate(double sa, const State& ya, int sign_a, double sb) {
    State a = ya;
    const double width = kLocateTol * problem_.T();
    while (sb - sa > width) {
      const double sm = 0.5 * (sa + sb);
      State m = a;
      Sample sample;
      if (!march(m, sa, sm, [&](double, Sample s) { sample = s; })) break;
      if (sample.sign() == sign_a) {
        sa = sm;
        a = m;
      } else {
        sb = sm;
      }
    }
    return -0.5 * (sa + sb);
  }

  const std::string& failure() const { return failure_; }

 private:
  bool fail(const std::string& what, double s) {
    failure_ = "RKF78 " + what + " at t = " + format_number(-s);
    return false;
  }

  Problem problem_;
  Stepper stepper_;
  double floor_;
  double dt_ = 1e-2;
  std::string failure_;
};

/// The test at one tolerance and floor; `gaps` counts the samples below the floor after the
/// first trusted one (and a last sample below it).
SecondOrderCheck run_test(const Problem& p, const std::vector<double>& node_times,
                          const std::vector<Vec8>& nodes, const Vec8& zT, double tol, double floor,
                          int& gaps) {
  const std::size_t n = nodes.size();
  SecondOrderCheck check;
  Marcher marcher(p, tol, floor);
  gaps = 0;
  State y{};
  basis_of(y) = terminal_basis(p);
  int reference = 0;  // the sign of det X_Q at the first trusted sample, 0 before it
  double s_trusted = 0.0;
  State y_trusted{};
  const auto observe = [&](double s, Sample sample) {
    if (!sample.trusted()) {
      gaps += reference != 0;
      return;
    }
    if (reference == 0) {
      reference = sample.sign();
    } else if (sample.sign() != reference * (check.conjugate_times.size() % 2 ? -1 : 1)) {
      const int sign_before = -sample.sign();
      check.conjugate_times.push_back(marcher.locate(s_trusted, y_trusted, sign_before, s));
    }
    s_trusted = s;
    y_trusted = y;
  };
  // Segment k backward from z(t_{k+1}) (a node, or z(T)) to t_k: each restart on a node keeps
  // the base trajectory within the growth of one segment of the converged extremal.
  for (std::size_t k = n; k-- > 0;) {
    Eigen::Map<Vec8>(y.data()) = (k + 1 < n) ? nodes[k + 1] : zT;
    if (!marcher.march(y, -node_times[k + 1], -node_times[k], observe)) {
      check.message = "the Jacobi test could not integrate the extremal: " + marcher.failure();
      return check;
    }
  }
  check.checked = true;
  const Sample last = normalise(y, floor);
  if (reference == 0 || !last.trusted()) {
    check.conjugate_times.push_back(0.0);
    ++gaps;
  }
  const Mat4 X0 = basis_of(y).topRows<4>();
  check.margin = Eigen::JacobiSVD<Mat4>(X0).singularValues()(3);
  check.minimum = check.conjugate_times.empty();
  check.message = describe(check);
  return check;
}

}  // namespace

SecondOrderCheck check_second_order(const Problem& p, const std::vector<double>& node_times,
                                    const std::vector<Vec8>& nodes, const Vec8& zT, double tol) {
  if (nodes.empty() || node_times.size() != nodes.size() + 1) {
    throw InvalidArgument("check_second_order: node_times must have one entry more than nodes");
  }
  int gaps = 0;
  if (tol < kScreenTol) {
    SecondOrderCheck screen = run_test(p, node_times, nodes, zT, kScreenTol, kScreenFloor, gaps);
    if (screen.minimum && gaps == 0) return screen;
  }
  return run_test(p, node_times, nodes, zT, tol, kJacobiFloor, gaps);
}

std::string describe(const SecondOrderCheck& check) {
  if (!check.checked) return check.message.empty() ? "second-order test not run" : check.message;
  if (check.minimum) {
    return "a local minimum (Jacobi test: no conjugate point)";
  }
  std::string times;
  for (double t : check.conjugate_times) times += (times.empty() ? "" : ", ") + format_number(t);
  return "not a minimum (Jacobi test: " + std::to_string(check.conjugate_times.size()) + " point" +
         (check.conjugate_times.size() == 1 ? "" : "s") + " conjugate to T, at t = " + times + ")";
}

}  // namespace ballbeam
