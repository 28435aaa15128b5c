#include "ballbeam/hamiltonian.hpp"

#include <cmath>

namespace ballbeam {

Vec4 dynamics(const Problem& p, const Vec4& x, double u) {
  const double a = p.alpha();
  return Vec4(x[1], a * (x[0] * x[3] * x[3] - p.beta() * std::sin(x[2])), x[3], u);
}

Mat4 dynamics_jacobian(const Problem& p, const Vec4& x) {
  const double a = p.alpha();
  Mat4 A = Mat4::Zero();
  A(0, 1) = 1.0;
  A(1, 0) = a * x[3] * x[3];
  A(1, 2) = -a * p.beta() * std::cos(x[2]);
  A(1, 3) = 2.0 * a * x[0] * x[3];
  A(2, 3) = 1.0;
  return A;
}

Vec8 hamiltonian_rhs(const Problem& p, const Vec8& z) {
  const double a = p.alpha();
  const double ab = a * p.beta();
  const Vec4& Q = p.Q();
  const Vec4& xf = p.xf();
  const double x1 = z[0], x2 = z[1], x3 = z[2], x4 = z[3];
  const double l1 = z[4], l2 = z[5], l3 = z[6], l4 = z[7];
  const double s3 = std::sin(x3), c3 = std::cos(x3);
  Vec8 F;
  F[0] = x2;
  F[1] = a * x1 * x4 * x4 - ab * s3;
  F[2] = x4;
  F[3] = -l4 / (2.0 * p.R());
  F[4] = -2.0 * Q[0] * (x1 - xf[0]) - a * x4 * x4 * l2;
  F[5] = -2.0 * Q[1] * (x2 - xf[1]) - l1;
  F[6] = -2.0 * Q[2] * (x3 - xf[2]) + ab * c3 * l2;
  F[7] = -2.0 * Q[3] * (x4 - xf[3]) - 2.0 * a * x1 * x4 * l2 - l3;
  return F;
}

Mat8 hamiltonian_jacobian(const Problem& p, const Vec8& z) {
  const double a = p.alpha();
  const double ab = a * p.beta();
  const Vec4& Q = p.Q();
  const double x1 = z[0], x3 = z[2], x4 = z[3];
  const double l2 = z[5];
  const double s3 = std::sin(x3), c3 = std::cos(x3);
  Mat8 J = Mat8::Zero();
  J(0, 1) = 1.0;
  J(1, 0) = a * x4 * x4;
  J(1, 2) = -ab * c3;
  J(1, 3) = 2.0 * a * x1 * x4;
  J(2, 3) = 1.0;
  J(3, 7) = -1.0 / (2.0 * p.R());
  J(4, 0) = -2.0 * Q[0];
  J(4, 3) = -2.0 * a * x4 * l2;
  J(4, 5) = -a * x4 * x4;
  J(5, 1) = -2.0 * Q[1];
  J(5, 4) = -1.0;
  J(6, 2) = -2.0 * Q[2] - ab * s3 * l2;
  J(6, 5) = ab * c3;
  J(7, 0) = -2.0 * a * x4 * l2;
  J(7, 3) = -2.0 * Q[3] - 2.0 * a * x1 * l2;
  J(7, 5) = -2.0 * a * x1 * x4;
  J(7, 6) = -1.0;
  return J;
}

double running_cost(const Problem& p, const Vec4& x, double u) {
  return (p.Q().array() * (x - p.xf()).array().square()).sum() + p.R() * u * u;
}

double running_cost(const Problem& p, const Vec8& z) {
  return running_cost(p, z.head<4>(), optimal_control(p, z));
}

double terminal_cost(const Problem& p, const Vec4& xT, double T) {
  const double phi = p.S().dot((xT - p.xf()).cwiseAbs2());  // S_i = 0 where fixed
  return p.free_T() ? phi + p.time_weight() * T : phi;
}

Eigen::Matrix<double, 4, 8> terminal_matrix(const Problem& p) {
  Eigen::Matrix<double, 4, 8> E = Eigen::Matrix<double, 4, 8>::Zero();
  for (int i = 0; i < 4; ++i) {
    if (p.free_final(i)) {
      E(i, 4 + i) = 1.0;
      E(i, i) = -2.0 * p.S()[i];
    } else {
      E(i, i) = 1.0;
    }
  }
  return E;
}

Vec4 terminal_residual(const Problem& p, const Vec8& zT) {
  Vec4 out;
  for (int i = 0; i < 4; ++i) {
    const double dx = zT[i] - p.xf()[i];
    out[i] = p.free_final(i) ? zT[4 + i] - 2.0 * p.S()[i] * dx : dx;
  }
  return out;
}

Vec8 hamiltonian_gradient(const Problem& p, const Vec8& z) {
  const Vec8 F = hamiltonian_rhs(p, z);
  Vec8 g;
  g.head<4>() = -F.tail<4>();
  g.tail<4>() = F.head<4>();
  return g;
}

double hamiltonian(const Problem& p, const Vec8& z, double u) {
  const Vec4 x = z.head<4>();
  return running_cost(p, x, u) + z.tail<4>().dot(dynamics(p, x, u));
}

double hamiltonian(const Problem& p, const Vec8& z) {
  return hamiltonian(p, z, optimal_control(p, z));
}

Linearisation linearise_at_target(const Problem& p) {
  Vec8 zf = Vec8::Zero();
  zf.head<4>() = p.xf();
  // F is affine in lambda and, at lambda = 0, its x-derivative is the Hamiltonian matrix; so
  // the Jacobian of F at zf is exactly M, and c = F(zf) = [f(xf, 0), 0].
  return Linearisation{hamiltonian_jacobian(p, zf), hamiltonian_rhs(p, zf),
                       dynamics_jacobian(p, p.xf()), Vec4::UnitW()};
}

}  // namespace ballbeam
