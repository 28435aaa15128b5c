#include "shooting_system.hpp"

#include <unsupported/Eigen/MatrixFunctions>

#include <algorithm>
#include <cmath>
#include <utility>

#include "ballbeam/error.hpp"
#include "ballbeam/hamiltonian.hpp"

namespace ballbeam::shooting {

ShootingSystem::ShootingSystem(const Problem& problem, std::vector<double> node_times)
    : problem_(problem),
      t_(std::move(node_times)),
      n_seg_(static_cast<int>(t_.size()) - 1),
      free_T_(problem.free_T()),
      E_(terminal_matrix(problem)) {
  if (free_T_) {
    for (double t : t_) tau_.push_back(t / t_.back());
    tau_.back() = 1.0;
  }
}

std::vector<double> ShootingSystem::times(const Vec& S) const {
  if (!free_T_) return t_;
  std::vector<double> t(tau_.size());
  const double T = S[size() - 1];
  for (std::size_t k = 0; k < t.size(); ++k) t[k] = T * tau_[k];
  return t;
}

std::vector<double> ShootingSystem::times_at(double T) const {
  Vec S = Vec::Zero(size());
  if (free_T_) S[size() - 1] = T;
  return times(S);
}

Vec ShootingSystem::pack(const std::vector<Vec8>& nodes) const {
  Vec S(size());
  S.head<4>() = nodes[0].tail<4>();
  for (int k = 1; k < n_seg_; ++k) S.segment<8>(4 + 8 * (k - 1)) = nodes[k];
  if (free_T_) S[size() - 1] = t_.back();
  return S;
}

std::vector<Vec8> ShootingSystem::unpack(const Vec& S, const Vec4& x0) const {
  std::vector<Vec8> nodes(static_cast<std::size_t>(n_seg_));
  nodes[0].head<4>() = x0;
  nodes[0].tail<4>() = S.head<4>();
  for (int k = 1; k < n_seg_; ++k) nodes[k] = S.segment<8>(4 + 8 * (k - 1));
  return nodes;
}

Vec ShootingSystem::residual(const std::vector<Vec8>& nodes, const std::vector<Vec8>& ends) const {
  Vec F(size());
  for (int k = 0; k + 1 < n_seg_; ++k) F.segment<8>(8 * k) = ends[k] - nodes[k + 1];
  F.segment<4>(8 * n_seg_ - 8) = terminal_residual(problem_, ends[n_seg_ - 1]);
  if (free_T_) F[size() - 1] = hamiltonian(problem_, nodes[0]) + problem_.time_weight();
  return F;
}

SpMat ShootingSystem::jacobian(const std::vector<Mat8>& G, const std::vector<Vec8>& nodes,
                               const std::vector<Vec8>& ends) const {
  std::vector<Eigen::Triplet<double>> trips;
  trips.reserve(static_cast<std::size_t>(81 * n_seg_ + 4));
  for (int k = 0; k < n_seg_; ++k) {
    const bool last = k + 1 == n_seg_;
    // The last block's rows are the end conditions E z(T) (rows of G where fixed).
    const Eigen::Matrix<double, 8, 8> block = last ? end_rows(G[k]) : G[k];
    add_block(trips, k, block, last ? 4 : 8);
    if (!last) {
      for (int i = 0; i < 8; ++i) trips.emplace_back(8 * k + i, col_of(k + 1) + i, -1.0);
    }
  }
  if (free_T_) add_time_terms(trips, nodes, ends);
  SpMat J(size(), size());
  J.setFromTriplets(trips.begin(), trips.end());
  return J;
}

Vec8 ShootingSystem::end_shift(int k, const Vec8& end, double dT) const {
  if (!free_T_ || dT == 0.0) return Vec8::Zero();
  return (tau_[k + 1] - tau_[k]) * dT * hamiltonian_rhs(problem_, end);
}

Eigen::Matrix<double, 8, 8> ShootingSystem::end_rows(const Mat8& G) const {
  Eigen::Matrix<double, 8, 8> out = G;
  for (int i = 0; i < 4; ++i) {
    if (problem_.free_final(i)) out.row(i) = E_.row(i) * G;
  }
  return out;
}

void ShootingSystem::add_block(std::vector<Eigen::Triplet<double>>& trips, int k, const Mat8& block,
                               int rows) const {
  const int first_col = (k == 0) ? 4 : 0;  // z_0's state part is fixed by x0
  for (int j = first_col; j < 8; ++j) {
    for (int i = 0; i < rows; ++i) {
      trips.emplace_back(8 * k + i, col_of(k) + j - first_col, block(i, j));
    }
  }
}

void ShootingSystem::add_time_terms(std::vector<Eigen::Triplet<double>>& trips,
                                    const std::vector<Vec8>& nodes,
                                    const std::vector<Vec8>& ends) const {
  const int col_T = size() - 1;
  for (int k = 0; k < n_seg_; ++k) {
    Vec8 d = end_shift(k, ends[k], 1.0);
    const int rows = k + 1 < n_seg_ ? 8 : 4;
    if (rows == 4) d.head<4>() = E_ * d;
    for (int i = 0; i < rows; ++i) trips.emplace_back(8 * k + i, col_T, d[i]);
  }
  const Vec8 gradient = hamiltonian_gradient(problem_, nodes[0]);
  for (int j = 0; j < 4; ++j) trips.emplace_back(col_T, j, gradient[4 + j]);
}

bool NewtonMatrix::factorize(const ShootingSystem& sys, const std::vector<Mat8>& G,
                             const std::vector<Vec8>& nodes, const std::vector<Vec8>& ends) {
  blocks_ = !sys.free_T();
  if (blocks_) {
    AbdLu::Rows4 initial = AbdLu::Rows4::Zero();
    initial.leftCols<4>().setIdentity();
    minus_identity_.resize(G.size(), -Mat8::Identity());
    return abd_.factorize(initial, G, minus_identity_, terminal_matrix(sys.problem()));
  }
  const SpMat J = sys.jacobian(G, nodes, ends);
  if (!analysed_) {
    lu_.analyzePattern(J);
    analysed_ = true;
  }
  lu_.factorize(J);
  return lu_.info() == Eigen::Success;
}

bool NewtonMatrix::correction(const Vec& F, Vec& out) {
  if (!blocks_) {
    out = -lu_.solve(F);
    return lu_.info() == Eigen::Success && out.allFinite();
  }
  // F's rows: 8 per segment but the last, then the 4 end conditions. The block system's: 4
  // for x_0, 8 per segment (the last one's defect w_N - phi(z_N-1) is zero), then the 4.
  const Eigen::Index n = static_cast<Eigen::Index>(minus_identity_.size());
  Vec b = Vec::Zero(8 * n + 8);
  b.segment(4, 8 * (n - 1)) = -F.head(8 * (n - 1));
  b.tail<4>() = -F.tail<4>();
  const Vec w = abd_.solve(b);
  out.resize(F.size());
  out.head<4>() = w.segment<4>(4);
  out.tail(8 * (n - 1)) = w.segment(8, 8 * (n - 1));
  return out.allFinite();
}

LqSolution lq_solution(const Problem& p, const std::vector<double>& t) {
  // With w = z - zf the linearised system is w' = M w + c; over a segment of length h,
  // exp([[M, c], [0, 0]] h) = [[Phi, psi], [0, 1]] gives w(t + h) = Phi w(t) + psi.
  // The linear multiple-shooting system is then solved exactly by one Newton step from w = 0.
  const Linearisation lin = linearise_at_target(p);
  const int n_seg = static_cast<int>(t.size()) - 1;
  Vec8 zf = Vec8::Zero();
  zf.head<4>() = p.xf();
  ShootingSystem sys(p, t);
  std::vector<Vec8> nodes(static_cast<std::size_t>(n_seg), zf);
  nodes[0].head<4>() = p.x0();
  std::vector<Vec8> ends(nodes.size());
  std::vector<Mat8> G(nodes.size());
  for (int k = 0; k < n_seg; ++k) {
    Eigen::Matrix<double, 9, 9> aug = Eigen::Matrix<double, 9, 9>::Zero();
    aug.topLeftCorner<8, 8>() = lin.M * (t[k + 1] - t[k]);
    aug.topRightCorner<8, 1>() = lin.c * (t[k + 1] - t[k]);
    const Eigen::Matrix<double, 9, 9> E = aug.exp();
    if (!E.allFinite()) {
      // Every segment of a uniform mesh has the same exponential: fail now, not after all.
      throw Error("the linear-quadratic guess overflows over a segment of " +
                  std::to_string(t[k + 1] - t[k]) + " s");
    }
    G[k] = E.topLeftCorner<8, 8>();
    ends[k] = zf + G[k] * (nodes[k] - zf) + E.topRightCorner<8, 1>();
  }
  NewtonMatrix lu;
  Vec dS;
  if (!lu.factorize(sys, G, nodes, ends) || !lu.correction(sys.residual(nodes, ends), dS)) {
    throw Error("the linear-quadratic guess is singular");
  }
  return {sys.unpack(sys.pack(nodes) + dS, p.x0()), std::move(G)};
}

double lq_nonlinearity(const Problem& p, const std::vector<double>& t,
                       const std::vector<Vec8>& nodes) {
  constexpr int kNonlinearitySamples = 16;
  const Linearisation lin = linearise_at_target(p);
  Vec8 zf = Vec8::Zero();
  zf.head<4>() = p.xf();
  double neglected = 0.0;
  double linear = 0.0;
  double h = -1.0;
  Eigen::Matrix<double, 9, 9> E;
  for (std::size_t k = 0; k < nodes.size(); ++k) {
    const double dt = (t[k + 1] - t[k]) / kNonlinearitySamples;
    if (dt != h) {  // a uniform mesh needs one exponential
      Eigen::Matrix<double, 9, 9> aug = Eigen::Matrix<double, 9, 9>::Zero();
      aug.topLeftCorner<8, 8>() = lin.M * dt;
      aug.topRightCorner<8, 1>() = lin.c * dt;
      E = aug.exp();
      h = dt;
    }
    Vec8 w = nodes[k] - zf;
    for (int i = 0; i < kNonlinearitySamples; ++i) {
      const Vec8 z = zf + w;
      neglected =
          std::max(neglected, std::abs(z[0] * z[3] * z[3] - p.beta() * (std::sin(z[2]) - z[2])));
      linear = std::max(linear, p.beta() * std::abs(z[2]));
      w = E.topLeftCorner<8, 8>() * w + E.topRightCorner<8, 1>();
    }
  }
  if (!std::isfinite(neglected) || !std::isfinite(linear)) return HUGE_VAL;
  return linear > 0.0 ? neglected / linear : 0.0;
}

bool try_lq_guess(const Problem& p, const std::vector<double>& t, std::vector<Vec8>& guess,
                  std::string& why, std::vector<Mat8>* blocks) {
  try {
    LqSolution lq = lq_solution(p, t);
    guess = std::move(lq.nodes);
    if (blocks != nullptr) *blocks = std::move(lq.G);
  } catch (const Error& error) {
    why = error.what();
    return false;
  }
  if (!std::all_of(guess.begin(), guess.end(), [](const Vec8& z) { return z.allFinite(); })) {
    why = "the linear-quadratic guess is not finite";
    return false;
  }
  return true;
}

}  // namespace ballbeam::shooting
