#include "ballbeam/collocation.hpp"

#include <coin/IpIpoptApplication.hpp>
#include <coin/IpSolveStatistics.hpp>
#include <coin/IpTNLP.hpp>

#include <unsupported/Eigen/MatrixFunctions>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <exception>
#include <iostream>
#include <limits>
#include <mutex>
#include <numeric>
#include <sstream>
#include <string>
#include <utility>

#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/hamiltonian.hpp"
#include "ballbeam/shooting.hpp"
#include "ballbeam/stop.hpp"
#include "ipopt_journal.hpp"

namespace ballbeam {
namespace {

using Ipopt::Index;
using Ipopt::Number;
using Clock = std::chrono::steady_clock;

/// Ipopt's default nlp_upper_bound_inf is 1e19: anything beyond it is "no bound".
constexpr double kInf = 2e19;
constexpr int kVarsPerPoint = 5;  // x1..x4, u
constexpr int kDefectRows = 8;    // 4 Simpson + 4 Hermite rows per interval

/// One entry of a sparsity pattern, within a point's block.
struct Entry {
  int row;
  int col;
};

/// The entries of a dense block of `Rows` x 5 (the five unknowns of a point), row by row; with
/// `lower`, only those on or below the diagonal.
template <int Rows, bool lower>
constexpr auto dense_block() {
  constexpr int count = lower ? Rows * (Rows + 1) / 2 : Rows * kVarsPerPoint;
  std::array<Entry, count> entries{};
  int e = 0;
  for (int i = 0; i < Rows; ++i) {
    for (int j = 0; j < (lower ? i + 1 : kVarsPerPoint); ++j) entries[e++] = Entry{i, j};
  }
  return entries;
}

/// The Jacobian's block of one (defect, point) pair: all of the 4 x 5 [df/dx | df/du] (+ the
/// identity), the same for every pair so the Jacobian code is one loop. Ten of its twenty
/// entries are zero at every point; they are stored anyway (and a point's Hessian block dense,
/// see kHessPattern) because the pattern is all that MUMPS's AMD ordering sees: with every
/// unknown of a point alike and every row of an interval alike, they become supervariables,
/// the elimination tree has a quarter of the nodes, and MUMPS's time on these small fronts
/// goes by nodes, not flops. Twice the flops, half the time of a factorisation (measured in
/// docs/design-collocation.md, "Where the time goes").
constexpr auto kJacPattern = dense_block<4, false>();
/// Lower triangle of one point's Hessian block, dense (see kJacPattern); its non-zeros are the
/// diagonal of the objective and the second derivatives of f2 = alpha (x1 x4^2 - beta sin x3),
/// the only nonlinear component: (2, 2), (3, 0), (3, 3).
constexpr auto kHessPattern = dense_block<kVarsPerPoint, true>();

std::string format(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

const char* return_status_name(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Solve_Succeeded:
      return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level:
      return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected:
      return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small:
      return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates:
      return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop:
      return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found:
      return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded:
      return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed:
      return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation:
      return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded:
      return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom:
      return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition:
      return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option:
      return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected:
      return "Invalid_Number_Detected";
    case Ipopt::Unrecoverable_Exception:
      return "Unrecoverable_Exception";
    case Ipopt::NonIpopt_Exception_Thrown:
      return "NonIpopt_Exception_Thrown";
    case Ipopt::Insufficient_Memory:
      return "Insufficient_Memory";
    case Ipopt::Internal_Error:
      return "Internal_Error";
  }
  return "Unknown_Ipopt_Status";
}

/**
 * The linear-quadratic guess (lq_guess) at the points t[0 .. n-2] of the uniform grid t with
 * spacing dt, solved at every m-th point only, on about automatic_segments segments (over which
 * the linearised flow grows by at most e^3; 4 on the paper's problem), and carried to the
 * points between by the exact flow of the linear system, w(t + dt) = Phi(dt) w(t) + psi(dt)
 * with w = z - zf ([[Phi, psi], [0, 1]] = exp([[M, c], [0, 0]] dt), as lq_guess does per
 * segment): the same values to rounding, for one matrix exponential and a small linear solve
 * instead of 2N exponentials and a 2N-segment one. Empty if a value is not finite.
 * @throws Error as lq_guess does.
 */
std::vector<Vec8> lq_guess_carried(const Problem& p, const std::vector<double>& t, double dt) {
  const int steps = static_cast<int>(t.size()) - 1;
  const int coarse = std::clamp(automatic_segments(p), 1, steps);
  const int stride = (steps + coarse - 1) / coarse;
  std::vector<double> nodes_t;
  for (int k = 0; k < steps; k += stride) nodes_t.push_back(t[static_cast<std::size_t>(k)]);
  nodes_t.push_back(t.back());
  const std::vector<Vec8> nodes = lq_guess(p, nodes_t);
  const Linearisation lin = linearise_at_target(p);
  Eigen::Matrix<double, 9, 9> aug = Eigen::Matrix<double, 9, 9>::Zero();
  aug.topLeftCorner<8, 8>() = lin.M * dt;
  aug.topRightCorner<8, 1>() = lin.c * dt;
  const Eigen::Matrix<double, 9, 9> E = aug.exp();
  const Mat8 Phi = E.topLeftCorner<8, 8>();
  const Vec8 psi = E.topRightCorner<8, 1>();
  Vec8 zf = Vec8::Zero();
  zf.head<4>() = p.xf();
  std::vector<Vec8> out;
  out.reserve(static_cast<std::size_t>(steps));
  for (const Vec8& node : nodes) {
    Vec8 w = node - zf;
    for (int i = 0; i < stride && static_cast<int>(out.size()) < steps; ++i) {
      out.push_back(zf + w);
      w = Phi * w + psi;
    }
  }
  const bool finite =
      std::all_of(out.begin(), out.end(), [](const Vec8& z) { return z.allFinite(); });
  return finite ? out : std::vector<Vec8>{};
}

/// The linear-quadratic guess at the points t[0 .. n-2] of the grid t: lq_guess_carried on a
/// uniform grid, else (or where that fails) lq_guess at every point; empty when neither can be
/// formed (a singular LQ system or an overflowing flow: the caller then starts from the
/// straight line).
std::vector<Vec8> lq_guess_at(const Problem& p, const std::vector<double>& t) {
  const int steps = static_cast<int>(t.size()) - 1;
  const double dt = (t.back() - t.front()) / steps;
  bool uniform = steps >= 1;
  for (int k = 0; k < steps && uniform; ++k) {
    uniform = std::abs(t[k + 1] - t[k] - dt) <= 1e-9 * dt;
  }
  try {
    if (uniform) {
      std::vector<Vec8> carried = lq_guess_carried(p, t, dt);
      if (!carried.empty()) return carried;
    }
  } catch (const Error&) {
    // the coarse segments' flow overflowed or their system was singular: try every point
  }
  try {
    return lq_guess(p, t);
  } catch (const Error&) {
    return {};
  }
}

/// Where a solve starts: the unknowns (empty: the linear-quadratic guess) and, for a free T,
/// the bounds of T (a bracket, see solve_free_time).
struct NlpStart {
  std::vector<double> unknowns;
  double T_low = kMinFreeTime;
  double T_high = kMaxHorizon;
};

/// The Hermite-Simpson NLP of collocation.hpp. Point q = 0..2N is mesh point k = q/2 for even
/// q and midpoint k + 1/2 = (q-1)/2 + 1/2 for odd q; its unknowns are x[5q .. 5q+3], u[5q+4].
/// With a free final time, T is one more unknown, the last (time_index()), and the mesh is the
/// fractions tau_k of T, so h_k = T dtau_k; with T fixed the mesh is in time and the factor T
/// of every h_k and Simpson weight is 1 (exactly, so that nothing changes for a fixed T).
/// Rows 8k..8k+3 are zeta_k, 8k+4..8k+7 xi_k, then x_0 - x0 (4 rows) and x_N,i - xf_i for
/// each fixed component i, in increasing i.
class HermiteSimpsonNlp : public Ipopt::TNLP {
 public:
  /// @param mesh   0 = t_0 < t_1 < ... < t_N = T (any spacing), or 0 = tau_0 < ... < tau_N = 1
  ///               when T is free
  /// @param start  starting point (n() numbers, or none for the linear-quadratic guess) and
  ///               the bounds of a free T
  /// @param stop   polled at every iteration (null: never)
  HermiteSimpsonNlp(const Problem& problem, std::vector<double> mesh,
                    const CollocationOptions& options, NlpStart start = {},
                    StopCondition* stop = nullptr)
      : p_(problem),
        opt_(options),
        N_(static_cast<int>(mesh.size()) - 1),
        mesh_(std::move(mesh)),
        start_(std::move(start)),
        stop_(stop) {
    dtau_.resize(static_cast<std::size_t>(N_));
    for (int k = 0; k < N_; ++k) dtau_[k] = mesh_[k + 1] - mesh_[k];
    // Simpson weights of the points in J_h (per unit of T): 4 dtau_k / 6 at a midpoint,
    // (dtau_{k-1} + dtau_k) / 6 at an interior mesh point.
    wtau_.assign(static_cast<std::size_t>(points()), 0.0);
    for (int k = 0; k < N_; ++k) {
      wtau_[2 * k] += dtau_[k] / 6.0;
      wtau_[2 * k + 1] = 4.0 * dtau_[k] / 6.0;
      wtau_[2 * k + 2] += dtau_[k] / 6.0;
    }
    for (int i = 0; i < 4; ++i) {
      if (!p_.free_final(i)) fixed_.push_back(i);
    }
    multipliers_.resize(wtau_.size());
  }

  int points() const { return 2 * N_ + 1; }
  int n() const { return kVarsPerPoint * points() + (p_.free_T() ? 1 : 0); }
  int m() const { return kDefectRows * N_ + 4 + static_cast<int>(fixed_.size()); }
  /// The index of the unknown T (when it is free).
  int time_index() const { return kVarsPerPoint * points(); }
  /// The factor T of the mesh at the unknowns v: the unknown itself, or 1 for a fixed T.
  double time_scale(const Number* v) const { return p_.free_T() ? v[time_index()] : 1.0; }
  /// Length h_k = T dtau_k of interval k.
  double h(int k, double T) const { return T * dtau_[static_cast<std::size_t>(k)]; }
  /// Time of point q (mesh point or midpoint) for the factor T.
  double point_time(int q, double T) const {
    const int k = q / 2;
    return T * (q % 2 == 0 ? mesh_[k] : mesh_[k] + 0.5 * dtau_[k]);
  }
  /// The row of x_N,i - xf_i for a fixed component i.
  int end_row(int i) const {
    const auto at = std::find(fixed_.begin(), fixed_.end(), i);
    if (at == fixed_.end()) throw Error("internal: no end row for a free component");
    return kDefectRows * N_ + 4 + static_cast<int>(at - fixed_.begin());
  }

  /// An exception thrown inside a callback, rethrown by the caller after OptimizeTNLP.
  std::exception_ptr error;

  /// The iteration at which the stop condition fired (-1: it did not).
  int stopped_at = -1;

  // Results, filled by finalize_solution.
  Ipopt::SolverReturn solver_return = Ipopt::UNASSIGNED;
  std::vector<double> x_sol, lambda_sol, g_sol;
  double obj = 0.0;

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = this->n();
    m = this->m();
    const Index time_column = p_.free_T() ? kDefectRows * N_ : 0;  // d(defect)/dT
    nnz_jac_g = N_ * 2 * 3 * static_cast<Index>(kJacPattern.size()) + 4 +
                static_cast<Index>(fixed_.size()) + time_column;
    const Index time_row = p_.free_T() ? kVarsPerPoint * points() : 0;  // d2/dT d(x_q, u_q)
    nnz_h_lag = points() * static_cast<Index>(kHessPattern.size()) + time_row;
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l,
                       Number* g_u) override {
    return guard([&] {
      std::fill(x_l, x_l + n, -kInf);
      std::fill(x_u, x_u + n, kInf);
      const Limits& limits = p_.limits();
      for (int q = 0; q < points(); ++q) {
        const int o = kVarsPerPoint * q;
        for (const auto& [offset, limit] :
             {std::pair{0, limits.r_max}, std::pair{2, limits.theta_max},
              std::pair{4, limits.umax}}) {
          if (limit) {
            x_l[o + offset] = -*limit;
            x_u[o + offset] = *limit;
          }
        }
      }
      if (p_.free_T()) {
        x_l[time_index()] = start_.T_low;
        x_u[time_index()] = start_.T_high;
      }
      std::fill(g_l, g_l + m, 0.0);
      std::fill(g_u, g_u + m, 0.0);
    });
  }

  /// Make the starting point (once: Ipopt 3.11 asks for it twice, for its gradient-based
  /// scaling and for its first iterate, and the linear-quadratic guess is the costly part).
  /// @return whether it comes with the constraints' multipliers (start_multipliers_).
  bool prepare_start() {
    if (start_point_.empty()) {
      start_point_.resize(static_cast<std::size_t>(n()));
      starting_point(start_point_.data());
    }
    return !start_multipliers_.empty();
  }

  /// The point of prepare_start, and its multipliers when Ipopt asks for them (it does with
  /// warm_start_init_point, set only when prepare_start has them; no unknown has bounds then,
  /// so the bounds' multipliers are never read).
  bool get_starting_point(Index, bool init_x, Number* x, bool init_z, Number* z_L, Number* z_U,
                          Index m, bool init_lambda, Number* lambda) override {
    if (!init_x) return false;
    return guard([&] {
      const bool has_multipliers = prepare_start();
      std::copy(start_point_.begin(), start_point_.end(), x);
      if (init_z) {
        std::fill(z_L, z_L + n(), 0.0);
        std::fill(z_U, z_U + n(), 0.0);
      }
      if (init_lambda) {
        if (!has_multipliers || static_cast<Index>(start_multipliers_.size()) != m) {
          throw Error("internal: no starting multipliers for this NLP");
        }
        std::copy(start_multipliers_.begin(), start_multipliers_.end(), lambda);
      }
    });
  }

  /// J_h = sum_q T wtau_q L_q + phi(x_N, T).
  bool eval_f(Index, const Number* v, bool, Number& obj_value) override {
    return guard([&] {
      const double T = time_scale(v);
      double J = 0.0;
      for (int q = 0; q < points(); ++q) J += weight(q, T) * running(v, q);
      if (p_.final_conditions().any()) J += terminal_cost(p_, state(v, 2 * N_), T);
      obj_value = J;
    });
  }

  bool eval_grad_f(Index, const Number* v, bool, Number* grad) override {
    return guard([&] {
      const Vec4& Q = p_.Q();
      const Vec4& xf = p_.xf();
      const double T = time_scale(v);
      double dJdT = 0.0;  // sum_q wtau_q L_q + w
      for (int q = 0; q < points(); ++q) {
        const int o = kVarsPerPoint * q;
        const double w = weight(q, T);
        for (int i = 0; i < 4; ++i) grad[o + i] = w * 2.0 * Q[i] * (v[o + i] - xf[i]);
        grad[o + 4] = w * 2.0 * p_.R() * v[o + 4];
        if (p_.free_T()) dJdT += wtau_[static_cast<std::size_t>(q)] * running(v, q);
      }
      const int o = kVarsPerPoint * 2 * N_;
      for (int i = 0; i < 4; ++i) {
        if (p_.free_final(i)) grad[o + i] += 2.0 * p_.S()[i] * (v[o + i] - xf[i]);
      }
      if (p_.free_T()) grad[time_index()] = dJdT + p_.time_weight();
    });
  }

  bool eval_g(Index, const Number* v, bool, Index, Number* g) override {
    return guard([&] {
      const double T = time_scale(v);
      Vec4 fb = f(v, 0);
      for (int k = 0; k < N_; ++k) {
        const int a = 2 * k, mid = a + 1, b = a + 2;
        const Vec4 fa = fb, fm = f(v, mid);
        fb = f(v, b);
        const double h = this->h(k, T);
        const Vec4 zeta = state(v, b) - state(v, a) - h / 6.0 * (fa + 4.0 * fm + fb);
        const Vec4 xi = state(v, mid) - 0.5 * (state(v, a) + state(v, b)) - h / 8.0 * (fa - fb);
        for (int i = 0; i < 4; ++i) {
          g[kDefectRows * k + i] = zeta[i];
          g[kDefectRows * k + 4 + i] = xi[i];
        }
      }
      const Vec4 e0 = state(v, 0) - p_.x0();
      for (int i = 0; i < 4; ++i) g[kDefectRows * N_ + i] = e0[i];
      const int o = kVarsPerPoint * 2 * N_;
      for (std::size_t j = 0; j < fixed_.size(); ++j) {
        g[kDefectRows * N_ + 4 + static_cast<int>(j)] = v[o + fixed_[j]] - p_.xf()[fixed_[j]];
      }
    });
  }

  bool eval_jac_g(Index, const Number* v, bool, Index, Index nele, Index* iRow, Index* jCol,
                  Number* values) override {
    return guard([&] {
      const Index e =
          values == nullptr ? jacobian_structure(iRow, jCol) : jacobian_values(v, values);
      if (e != nele) throw Error("internal: Jacobian entry count mismatch");
    });
  }

  bool eval_h(Index, const Number* v, bool, Number sigma, Index, const Number* lam, bool,
              Index nele, Index* iRow, Index* jCol, Number* values) override {
    return guard([&] {
      const Index e =
          values == nullptr ? hessian_structure(iRow, jCol) : hessian_values(v, sigma, lam, values);
      if (e != nele) throw Error("internal: Hessian entry count mismatch");
    });
  }

  /// Called by Ipopt after every iteration; false stops it (User_Requested_Stop). A throwing
  /// stop hook stops it too, and solve_on_mesh rethrows what it threw.
  bool intermediate_callback(Ipopt::AlgorithmMode, Index iter, Number, Number, Number, Number,
                             Number, Number, Number, Number, Index, const Ipopt::IpoptData*,
                             Ipopt::IpoptCalculatedQuantities*) override {
    bool carry_on = true;
    const bool ok = guard([&] {
      if (stop_ != nullptr && stop_->poll()) {
        stopped_at = iter;
        carry_on = false;
      }
    });
    return ok && carry_on;
  }

  void finalize_solution(Ipopt::SolverReturn status, Index n, const Number* x, const Number*,
                         const Number*, Index m, const Number* g, const Number* lambda,
                         Number obj_value, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    guard([&] {
      solver_return = status;
      x_sol.assign(x, x + n);
      g_sol.assign(g, g + m);
      lambda_sol.assign(lambda, lambda + m);
      obj = obj_value;
    });
  }

  static Vec4 state(const Number* v, int q) {
    return Eigen::Map<const Vec4>(v + kVarsPerPoint * q);
  }

 private:
  template <class Body>
  bool guard(Body&& body) {
    try {
      body();
      return true;
    } catch (...) {
      if (!error) error = std::current_exception();
      return false;
    }
  }

  /// Simpson weight T wtau_q of point q in J_h.
  double weight(int q, double T) const { return T * wtau_[static_cast<std::size_t>(q)]; }

  /// (coefficient of the identity, coefficient of f) of point `role` (0: t_k, 1: midpoint,
  /// 2: t_{k+1}) in the Simpson (type 0) or Hermite (type 1) defect of interval k, for the
  /// factor T; with T = 1 the coefficient of f is its derivative with respect to T.
  std::pair<double, double> coefficients(int type, int role, int k, double T) const {
    if (type == 0) {
      static constexpr std::array<double, 3> id{-1.0, 0.0, 1.0};
      static constexpr std::array<double, 3> cf{-1.0 / 6.0, -4.0 / 6.0, -1.0 / 6.0};
      return {id[role], cf[role] * h(k, T)};
    }
    static constexpr std::array<double, 3> id{-0.5, 1.0, -0.5};
    static constexpr std::array<double, 3> cf{-1.0 / 8.0, 0.0, 1.0 / 8.0};
    return {id[role], cf[role] * h(k, T)};
  }

  /// The Jacobian's pattern: the defects' blocks, the ends' identities, then (free T) the
  /// column of T. Returns the entry count.
  Index jacobian_structure(Index* iRow, Index* jCol) const {
    Index e = 0;
    for (int k = 0; k < N_; ++k) {
      for (int type = 0; type < 2; ++type) {
        for (int role = 0; role < 3; ++role) {
          const int q = 2 * k + role;
          for (const auto& [i, c] : kJacPattern) {
            iRow[e] = kDefectRows * k + 4 * type + i;
            jCol[e] = kVarsPerPoint * q + c;
            ++e;
          }
        }
      }
    }
    for (int i = 0; i < 4; ++i, ++e) {
      iRow[e] = kDefectRows * N_ + i;
      jCol[e] = i;
    }
    for (std::size_t j = 0; j < fixed_.size(); ++j, ++e) {
      iRow[e] = kDefectRows * N_ + 4 + static_cast<Index>(j);
      jCol[e] = kVarsPerPoint * 2 * N_ + fixed_[j];
    }
    if (p_.free_T()) {
      for (int r = 0; r < kDefectRows * N_; ++r, ++e) {
        iRow[e] = r;
        jCol[e] = time_index();
      }
    }
    return e;
  }

  /// The Jacobian's values in the order of jacobian_structure. d(zeta_k)/dT =
  /// -dtau_k/6 (f_k + 4 f_{k+1/2} + f_{k+1}) and d(xi_k)/dT = -dtau_k/8 (f_k - f_{k+1}): the
  /// coefficients of f at T = 1.
  Index jacobian_values(const Number* v, Number* values) const {
    const double T = time_scale(v);
    Index e = 0;
    for (int k = 0; k < N_; ++k) {
      std::array<Eigen::Matrix<double, 4, 5>, 3> D;
      for (int role = 0; role < 3; ++role) D[role] = fjac(v, 2 * k + role);
      for (int type = 0; type < 2; ++type) {
        for (int role = 0; role < 3; ++role) {
          const auto [cid, cf] = coefficients(type, role, k, T);
          for (const auto& [i, c] : kJacPattern) {
            values[e++] = cf * D[role](i, c) + (i == c ? cid : 0.0);
          }
        }
      }
    }
    for (std::size_t j = 0; j < 4 + fixed_.size(); ++j) values[e++] = 1.0;
    if (p_.free_T()) {
      for (int k = 0; k < N_; ++k) {
        const std::array<Vec4, 3> fk{f(v, 2 * k), f(v, 2 * k + 1), f(v, 2 * k + 2)};
        for (int type = 0; type < 2; ++type) {
          Vec4 d = Vec4::Zero();
          for (int role = 0; role < 3; ++role)
            d += coefficients(type, role, k, 1.0).second * fk[role];
          for (int i = 0; i < 4; ++i) values[e++] = d[i];
        }
      }
    }
    return e;
  }

  /// The Hessian's pattern (lower triangle): each point's block, then (free T) the row of T
  /// against each point's five unknowns. There is no (T, T) entry: the objective and the
  /// defects are linear in T.
  Index hessian_structure(Index* iRow, Index* jCol) const {
    Index e = 0;
    for (int q = 0; q < points(); ++q) {
      for (const auto& [r, c] : kHessPattern) {
        iRow[e] = kVarsPerPoint * q + r;
        jCol[e] = kVarsPerPoint * q + c;
        ++e;
      }
    }
    if (p_.free_T()) {
      for (int q = 0; q < points(); ++q) {
        for (int j = 0; j < kVarsPerPoint; ++j, ++e) {
          iRow[e] = time_index();
          jCol[e] = kVarsPerPoint * q + j;
        }
      }
    }
    return e;
  }

  /// multipliers_[q] = sum over the defect rows that evaluate f at point q of their multiplier
  /// times the coefficient of f at T = 1 (so T times it is the coefficient's own).
  void sum_multipliers(const Number* lam) {
    std::fill(multipliers_.begin(), multipliers_.end(), Vec4::Zero());
    for (int k = 0; k < N_; ++k) {
      for (int type = 0; type < 2; ++type) {
        const Eigen::Map<const Vec4> l(lam + kDefectRows * k + 4 * type);
        for (int role = 0; role < 3; ++role) {
          multipliers_[static_cast<std::size_t>(2 * k + role)] +=
              coefficients(type, role, k, 1.0).second * l;
        }
      }
    }
  }

  /// The Hessian's values in the order of hessian_structure: sigma times the objective's
  /// (Simpson's diagonal, 2 S_i at the free components of x_N) plus the multipliers times
  /// the defects' (the second derivatives of f2 = alpha (x1 x4^2 - beta sin x3)); in T's row,
  /// sigma wtau_q dL/d(x_q, u_q) + [df/dx | df/du]_q^T multipliers_[q].
  Index hessian_values(const Number* v, double sigma, const Number* lam, Number* values) {
    sum_multipliers(lam);
    const double T = time_scale(v);
    const double a = p_.alpha(), ab = p_.alpha() * p_.beta();
    const Vec4& Q = p_.Q();
    Index e = 0;
    for (int q = 0; q < points(); ++q) {
      const int o = kVarsPerPoint * q;
      const double so = sigma * weight(q, T) * 2.0;
      const double w = T * multipliers_[static_cast<std::size_t>(q)][1];  // weight of f2
      Eigen::Matrix<double, kVarsPerPoint, kVarsPerPoint> B;
      B.setZero();
      B(0, 0) = so * Q[0];
      B(1, 1) = so * Q[1];
      B(2, 2) = so * Q[2] + w * ab * std::sin(v[o + 2]);
      B(3, 0) = w * 2.0 * a * v[o + 3];
      B(3, 3) = so * Q[3] + w * 2.0 * a * v[o];
      B(4, 4) = so * p_.R();
      if (q == 2 * N_) {
        for (int i = 0; i < 4; ++i) {
          if (p_.free_final(i)) B(i, i) += sigma * 2.0 * p_.S()[i];
        }
      }
      for (const auto& [r, c] : kHessPattern) values[e++] = B(r, c);
    }
    if (p_.free_T()) {
      for (int q = 0; q < points(); ++q) {
        const Eigen::Matrix<double, 5, 1> c = time_row(v, q, sigma);
        for (int j = 0; j < kVarsPerPoint; ++j) values[e++] = c[j];
      }
    }
    return e;
  }

  /// d2 Lagrangian / dT d(x_q, u_q) (multipliers_ summed).
  Eigen::Matrix<double, 5, 1> time_row(const Number* v, int q, double sigma) const {
    const auto i = static_cast<std::size_t>(q);
    Eigen::Matrix<double, 5, 1> c = fjac(v, q).transpose() * multipliers_[i];
    const int o = kVarsPerPoint * q;
    const double s = sigma * wtau_[i] * 2.0;
    for (int j = 0; j < 4; ++j) c[j] += s * p_.Q()[j] * (v[o + j] - p_.xf()[j]);
    c[4] += s * p_.R() * v[o + 4];
    return c;
  }

  Vec4 f(const Number* v, int q) const {
    return dynamics(p_, state(v, q), v[kVarsPerPoint * q + 4]);
  }

  /// [df/dx | df/du] at point q.
  Eigen::Matrix<double, 4, 5> fjac(const Number* v, int q) const {
    Eigen::Matrix<double, 4, 5> D = Eigen::Matrix<double, 4, 5>::Zero();
    D.leftCols<4>() = dynamics_jacobian(p_, state(v, q));
    D(3, 4) = 1.0;
    return D;
  }

  double running(const Number* v, int q) const {
    return running_cost(p_, state(v, q), v[kVarsPerPoint * q + 4]);
  }

  /// The linear-quadratic solution about (xf, 0) over the problem's T (for a free T, its
  /// guess, which is also T's starting value); linear interpolation from x0 to xf with u = 0
  /// if it cannot be formed.
  void starting_point(Number* v) const {
    if (!start_.unknowns.empty()) {
      const std::vector<double>& start = start_.unknowns;
      if (static_cast<int>(start.size()) != n()) throw Error("internal: bad starting point");
      std::copy(start.begin(), start.end(), v);
      return;
    }
    const double T = p_.free_T() ? p_.T() : 1.0;
    std::vector<double> t(static_cast<std::size_t>(points()));
    for (int q = 0; q < points(); ++q) t[static_cast<std::size_t>(q)] = point_time(q, T);
    t.back() = p_.T();
    std::vector<Vec8> lq = lq_guess_at(p_, t);  // values at t[0 .. points()-2]
    const bool use_lq =
        lq.size() + 1 == static_cast<std::size_t>(points()) &&
        std::all_of(lq.begin(), lq.end(), [](const Vec8& z) { return z.allFinite(); });
    for (int q = 0; q < points(); ++q) {
      const int o = kVarsPerPoint * q;
      const double s = static_cast<double>(q) / (points() - 1);
      Vec4 x = (1.0 - s) * p_.x0() + s * p_.xf();
      double u = 0.0;
      if (use_lq && q + 1 < points()) {
        x = lq[static_cast<std::size_t>(q)].head<4>();
        u = optimal_control(p_, lq[static_cast<std::size_t>(q)]);
      } else if (use_lq) {
        x = p_.xf();
        u = optimal_control(p_, lq.back());
      }
      for (int i = 0; i < 4; ++i) v[o + i] = x[i];
      v[o + 4] = u;
    }
    if (p_.free_T()) v[time_index()] = p_.T();
    if (use_lq && !p_.free_T() && !p_.limits().any()) start_multipliers_ = lq_multipliers(lq);
  }

  /// The constraints' multipliers that the linear-quadratic costates lambda at the points
  /// (lq, as starting_point has them) predict, by the relations of "Costate estimate" in
  /// collocation.hpp to leading order: nu_k = -lambda(t_{k+1/2}) for the Simpson rows, mu_k = 0
  /// (it is O(h)) for the Hermite rows, pi_0 = -lambda(0), pi_N,i = lambda_i at the last point
  /// of lq (t_{N-1/2}). They replace Ipopt's least-squares estimate, whose factorisation of
  /// [I J^T; J 0] was one of the solve's four.
  std::vector<double> lq_multipliers(const std::vector<Vec8>& lq) const {
    std::vector<double> y(static_cast<std::size_t>(m()), 0.0);
    for (int k = 0; k < N_; ++k) {
      const Vec4 lambda = lq[static_cast<std::size_t>(2 * k + 1)].tail<4>();
      for (int i = 0; i < 4; ++i) y[static_cast<std::size_t>(kDefectRows * k + i)] = -lambda[i];
    }
    for (int i = 0; i < 4; ++i)
      y[static_cast<std::size_t>(kDefectRows * N_ + i)] = -lq.front()[4 + i];
    for (int i : fixed_) y[static_cast<std::size_t>(end_row(i))] = lq.back()[4 + i];
    return y;
  }

  Problem p_;
  CollocationOptions opt_;
  int N_;
  std::vector<double> mesh_;  // t_0 .. t_N, or tau_0 .. tau_N for a free T
  NlpStart start_;
  StopCondition* stop_;              // or null
  std::vector<double> dtau_;         // mesh_[k + 1] - mesh_[k]
  std::vector<double> wtau_;         // Simpson weight of each point in J_h per unit of T
  std::vector<int> fixed_;           // the fixed components of x(T), in increasing order
  std::vector<Vec4> multipliers_;    // eval_h workspace, see sum_multipliers
  std::vector<double> start_point_;  // made by prepare_start
  mutable std::vector<double> start_multipliers_;  // by starting_point, when it can
};

std::pair<Status, std::string> map_status(Ipopt::ApplicationReturnStatus s) {
  const std::string name = return_status_name(s);
  switch (s) {
    case Ipopt::Solve_Succeeded:
      return {Status::Converged, "Ipopt converged (" + name + ")"};
    case Ipopt::Solved_To_Acceptable_Level:
      return {Status::Converged, "Ipopt converged to its acceptable tolerance (" + name + ")"};
    case Ipopt::Infeasible_Problem_Detected:
      return {Status::Infeasible,
              "Ipopt converged to a point of local infeasibility: the bounds cannot be met "
              "together with x(0) = x0, x(T) = xf and the dynamics (" +
                  name + ")"};
    case Ipopt::Maximum_Iterations_Exceeded:
      return {Status::MaxIterations, "Ipopt stopped at its iteration limit (" + name + ")"};
    case Ipopt::Maximum_CpuTime_Exceeded:
      return {Status::TimeLimit, "Ipopt stopped at its CPU time limit (" + name + ")"};
    case Ipopt::Search_Direction_Becomes_Too_Small:
    case Ipopt::Restoration_Failed:
    case Ipopt::Diverging_Iterates:
      return {Status::LineSearchFailure, "Ipopt failed: " + name};
    case Ipopt::Error_In_Step_Computation:
      return {Status::SingularJacobian, "Ipopt failed: " + name};
    default:
      return {Status::LineSearchFailure, "Ipopt failed: " + name};
  }
}

/**
 * Held for the whole life of every IpoptApplication (creation, solve, destruction): Ipopt 3.11
 * calls MUMPS, and MUMPS is not thread-safe. Its sequential build keeps module-level (global)
 * state in its load-balancing code (DMUMPS_LOAD_INIT / DMUMPS_LOAD_MEM_UPDATE): two solves in
 * parallel threads abort the whole process ("PB allocation in DMUMPS_LOAD_INIT ... MPI_ABORT
 * called"; reproduced here with 8 threads on Debian 12's MUMPS 5.5.1, see the tests). Ipopt
 * 3.14 and later serialise the MUMPS calls themselves with a mutex of their own; 3.11 does
 * not, so this lock does it one level up. The lock must also cover the application's
 * destruction, since MUMPS is finalised (job = -2) in the linear solver's destructor.
 * Collocation solves therefore run one at a time per process; shooting never takes it.
 */
std::mutex& ipopt_mutex() {
  static std::mutex mutex;
  return mutex;
}

/// Throw InvalidArgument when Ipopt refuses an option value (it would otherwise keep its
/// default silently, e.g. solve with MUMPS when asked for an unknown linear solver).
void require_option(bool accepted, const std::string& name, const std::string& value) {
  if (!accepted) {
    throw InvalidArgument(name + " is not accepted by Ipopt, got '" + value + "'");
  }
}

/// The journal of the verbose log: with print_level > 0, Ipopt's output on std::cerr at that
/// level, like the shooting solver's verbose log; null (no journal) at print_level 0.
Ipopt::SmartPtr<ipopt::TextJournal> log_journal(const CollocationOptions& o) {
  if (o.print_level <= 0) return nullptr;
  return new ipopt::OstreamJournal(std::cerr, static_cast<Ipopt::EJournalLevel>(o.print_level));
}

/// A fresh application per solve (re-entrant) whose one journal, if any, is `journal`. No
/// console journal is created: Ipopt's console is stdout, which belongs to the caller (the
/// CLI's --json document goes there). Call with ipopt_mutex() held.
Ipopt::SmartPtr<Ipopt::IpoptApplication> make_app(
    const CollocationOptions& o, const Ipopt::SmartPtr<ipopt::TextJournal>& journal) {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = new Ipopt::IpoptApplication(false);
  if (IsValid(journal) && !app->Jnlst()->AddJournal(GetRawPtr(journal))) {
    throw Error("Ipopt refused the journal '" + journal->Name() + "'");
  }
  Ipopt::OptionsList& options = *app->Options();
  require_option(options.SetNumericValue("tol", o.tol), "tol", format(o.tol));
  require_option(options.SetIntegerValue("max_iter", o.max_iter), "max_iter",
                 std::to_string(o.max_iter));
  require_option(options.SetIntegerValue("print_level", o.print_level), "print_level",
                 std::to_string(o.print_level));
  options.SetStringValue("sb", "yes");
  // Iterative refinement only where the step's residual asks for it (ratio above Ipopt's
  // residual_ratio_max, 1e-10), not one forced step per solve (Ipopt's default): on this
  // well-scaled KKT system the forced step cost a back-solve per iteration and changed no
  // answer beyond rounding nor any iteration count (the paper's problem, limited and refined,
  // and the benchmark's cases; docs/design-collocation.md).
  options.SetIntegerValue("min_refinement_steps", 0);
  require_option(options.SetStringValue("linear_solver", o.linear_solver),
                 "linear_solver (one of Ipopt's linear solvers, e.g. 'mumps')", o.linear_solver);
  if (o.linear_solver == "mumps") {
    // The KKT matrix is already well scaled (states and multipliers O(1), Jacobian entries
    // O(1) or O(h)), so MUMPS's own row/column scaling and its maximum-transversal permuting
    // scaling only cost time: without them the paper's problem at N = 400 solves in about
    // 43 ms instead of 55 ms (median of 21, same 3 iterations, identical cost and costate).
    options.SetIntegerValue("mumps_scaling", 0);
    options.SetIntegerValue("mumps_permuting_scaling", 0);
    // A deterministic fill-reducing ordering (AMD), so that a solve is reproducible bit for
    // bit. MUMPS's automatic choice (mumps_pivot_order 7) takes SCOTCH or METIS on the larger
    // KKT matrices, and Debian 12's builds of both randomise: the same solve repeated in one
    // process gave z0 differing in the last 1-3 bits (5 values in 8 runs of T = 20 on 608
    // intervals), which moved the hybrid's shooting stage by a few CVODES steps. AMD gave one
    // value in every run, at the same speed on the paper's problem and 3-10% slower on 1600
    // intervals of a hard one (tests/cpp/test_collocation.cpp).
    options.SetIntegerValue("mumps_pivot_order", 0);
  }
  return app;
}

/// Ipopt returns Invalid_Option for an option value it accepted but cannot honour, such as an
/// HSL linear solver this build does not have: a usage error, not an outcome of the solve.
void require_valid_options(Ipopt::ApplicationReturnStatus s, const CollocationOptions& o) {
  if (s == Ipopt::Invalid_Option) {
    throw InvalidArgument("linear_solver '" + o.linear_solver +
                          "' is not available in this Ipopt build (Ipopt: Invalid_Option)");
  }
}

/// Whether OptimizeTNLP got past the derivative checker (which runs first, while Ipopt sets
/// up the problem): every status but those of a failure to set up or an exception.
bool checker_finished(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Invalid_Problem_Definition:
    case Ipopt::Invalid_Option:
    case Ipopt::Unrecoverable_Exception:
    case Ipopt::NonIpopt_Exception_Thrown:
    case Ipopt::Insufficient_Memory:
    case Ipopt::Internal_Error:
      return false;
    default:
      return true;
  }
}

/// "" reads no options file: Ipopt's default would read an ipopt.opt in the caller's working
/// directory, and a stray one would silently change every solve (all options come from
/// CollocationOptions).
void initialize(Ipopt::IpoptApplication& app) {
  const Ipopt::ApplicationReturnStatus s = app.Initialize("");
  if (s != Ipopt::Solve_Succeeded) {
    throw Error(std::string("Ipopt initialisation failed: ") + return_status_name(s));
  }
}

/// The final time of a result without an answer: the problem's when it is fixed, else NaN.
double fixed_time(const Problem& problem) {
  return problem.free_T() ? std::numeric_limits<double>::quiet_NaN() : problem.T();
}

/// A stopped solve reports no answer (CollocationResult::discard_answer), T_opt only if fixed.
void discard(CollocationResult& res, const Problem& problem) {
  res.discard_answer();
  res.T_opt = fixed_time(problem);
}

/// The uniform starting mesh of N intervals: in time over [0, T], or in tau over [0, 1] when
/// T is free.
std::vector<double> starting_mesh(const Problem& problem, int N) {
  return uniform_grid(problem.free_T() ? 1.0 : problem.T(), N + 1);
}

/// Interval k's part of the Lagrangian's stationarity in one of its mesh points (collocation.hpp,
/// "Costate estimate"): at x_k (start) it is lambda_k, at x_{k+1} minus lambda_{k+1}.
Vec4 interval_part(const Problem& problem, const HermiteSimpsonNlp& nlp, const std::vector<Vec4>& x,
                   int k, double T, bool start) {
  const auto block = [&](int row) { return Eigen::Map<const Vec4>(nlp.lambda_sol.data() + row); };
  const double h = nlp.h(k, T);
  const Vec4 nu = block(kDefectRows * k);
  const Vec4 mu = block(kDefectRows * k + 4);
  const Vec4& at = x[static_cast<std::size_t>(start ? k : k + 1)];
  const Mat4 A = dynamics_jacobian(problem, at);
  const Vec4 Lx = 2.0 * problem.Q().cwiseProduct(at - problem.xf());
  if (start) {
    return -nu - 0.5 * mu + h / 6.0 * (Lx - A.transpose() * nu) - h / 8.0 * (A.transpose() * mu);
  }
  return nu - 0.5 * mu + h / 6.0 * (Lx - A.transpose() * nu) + h / 8.0 * (A.transpose() * mu);
}

/// The costate estimates of collocation.hpp at the mesh points x of a solved NLP with time
/// factor T: lambda_k from interval k's part of the stationarity in x_k (k < N); at t_N the
/// multiplier pi_N,i of x_N,i - xf_i where x_N,i is fixed, and where it is free minus interval
/// N-1's part, which the stationarity in x_N makes dphi/dx_N,i = 2 S_i (x_N,i - xf_i).
std::vector<Vec4> costate_estimates(const Problem& problem, const HermiteSimpsonNlp& nlp,
                                    const std::vector<Vec4>& x, double T) {
  const int N = static_cast<int>(x.size()) - 1;
  std::vector<Vec4> out;
  for (int k = 0; k < N; ++k) out.push_back(interval_part(problem, nlp, x, k, T, true));
  const Vec4 last_part = interval_part(problem, nlp, x, N - 1, T, false);
  Vec4 end;
  for (int i = 0; i < 4; ++i) {
    end[i] = problem.free_final(i) ? -last_part[i]
                                   : nlp.lambda_sol[static_cast<std::size_t>(nlp.end_row(i))];
  }
  out.push_back(end);
  return out;
}

/// The answer of a solved NLP: the mesh in time (t = T tau for a free T), the unknowns, the
/// costate estimates, T_opt, the cost J_h + phi and the largest constraint violation.
void read_answer(const Problem& problem, const HermiteSimpsonNlp& nlp, CollocationResult& res) {
  const std::vector<double>& v = nlp.x_sol;
  const double T = nlp.time_scale(v.data());
  const int N = res.intervals;
  for (int k = 0; k <= N; ++k) {
    res.t.push_back(nlp.point_time(2 * k, T));
    res.x.push_back(HermiteSimpsonNlp::state(v.data(), 2 * k));
    res.u.push_back(v[static_cast<std::size_t>(kVarsPerPoint * 2 * k + 4)]);
  }
  for (int k = 0; k < N; ++k) {
    res.t_mid.push_back(nlp.point_time(2 * k + 1, T));
    res.x_mid.push_back(HermiteSimpsonNlp::state(v.data(), 2 * k + 1));
    res.u_mid.push_back(v[static_cast<std::size_t>(kVarsPerPoint * (2 * k + 1) + 4)]);
  }
  res.lambda = costate_estimates(problem, nlp, res.x, T);
  res.T_opt = problem.free_T() ? T : problem.T();
  res.cost = nlp.obj;
  res.max_defect = 0.0;
  for (double g : nlp.g_sol) res.max_defect = std::max(res.max_defect, std::abs(g));
  res.z0.head<4>() = res.x.front();
  res.z0.tail<4>() = res.lambda.front();
}

/// One Ipopt solve on a given mesh; fills everything of the result but the mesh-refinement
/// fields and solve_time_s (the arrays stay empty if Ipopt returned no point).
CollocationResult solve_on_mesh(const Problem& problem, const std::vector<double>& mesh,
                                const CollocationOptions& options, NlpStart start,
                                StopCondition& stop) {
  Ipopt::SmartPtr<HermiteSimpsonNlp> nlp =
      new HermiteSimpsonNlp(problem, mesh, options, std::move(start), &stop);
  const Ipopt::SmartPtr<ipopt::TextJournal> log = log_journal(options);
  Ipopt::ApplicationReturnStatus s = Ipopt::Internal_Error;
  int iterations = 0;
  {
    // Declared before the application, so released only after it is destroyed.
    const std::lock_guard<std::mutex> lock(ipopt_mutex());
    Ipopt::SmartPtr<Ipopt::IpoptApplication> app = make_app(options, log);
    // The linear-quadratic guess's costates give the multipliers, where it has them (a first
    // solve without limits and with T fixed): Ipopt then starts from them instead of its
    // least-squares estimate, one factorisation less.
    if (nlp->prepare_start()) app->Options()->SetStringValue("warm_start_init_point", "yes");
    initialize(*app);
    s = app->OptimizeTNLP(GetRawPtr(nlp));
    if (Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = app->Statistics(); IsValid(stats)) {
      iterations = stats->IterationCount();
    }
  }
  if (nlp->error) std::rethrow_exception(nlp->error);
  if (IsValid(log)) log->rethrow_if_failed();
  require_valid_options(s, options);

  const int N = static_cast<int>(mesh.size()) - 1;
  CollocationResult res;
  res.T_opt = fixed_time(problem);
  res.intervals = N;
  res.ipopt_status = static_cast<int>(s);
  res.ipopt_status_name = return_status_name(s);
  std::tie(res.status, res.message) = map_status(s);
  res.ipopt_iterations = iterations;
  if (s == Ipopt::User_Requested_Stop && nlp->stopped_at >= 0) {
    // The iterate Ipopt stopped at is no solution: report none, as for shooting.
    res.status = stop.status();
    res.message = stop.describe() + " at Ipopt iteration " + std::to_string(nlp->stopped_at) +
                  " on " + std::to_string(N) + " intervals (" + res.ipopt_status_name + ")";
    discard(res, problem);
    return res;
  }

  if (static_cast<int>(nlp->x_sol.size()) == nlp->n() &&
      static_cast<int>(nlp->lambda_sol.size()) == nlp->m()) {
    read_answer(problem, *nlp, res);
  }
  return res;
}

/// Append one point's unknowns (x, u) to a starting point.
void append_point(std::vector<double>& v, const Vec4& x, double u) {
  v.insert(v.end(), x.data(), x.data() + 4);
  v.push_back(u);
}

/// The NLP's unknowns at a result's answer, in the order of HermiteSimpsonNlp (T_opt last for
/// a free T).
std::vector<double> unknowns_of(const Problem& problem, const CollocationResult& r) {
  std::vector<double> v;
  const auto push = [&](const Vec4& x, double u) { append_point(v, x, u); };
  for (std::size_t k = 0; k < r.x_mid.size(); ++k) {
    push(r.x[k], r.u[k]);
    push(r.x_mid[k], r.u_mid[k]);
  }
  push(r.x.back(), r.u.back());
  if (problem.free_T()) v.push_back(r.T_opt);
  return v;
}

/// Bounds of T within which a free-T solve may move it: a factor kTimeBracket either side of
/// the centre, within [kMinFreeTime, kMaxHorizon].
constexpr double kTimeBracket = 2.0;

/// Whether T sits on a bound of the bracket [lo, hi] that is not a bound of T itself (Ipopt
/// ends within its tolerance of an active bound, far inside 1e-6 relative).
bool on_bracket(double T, double lo, double hi) {
  return (T <= lo * (1.0 + 1e-6) && lo > kMinFreeTime) ||
         (T >= hi * (1.0 - 1e-6) && hi < kMaxHorizon);
}

/**
 * A free-T solve on the mesh tau: T is bounded to the bracket [T_c / 2, 2 T_c] around the
 * guess T_c (the problem's T, or the T that ends `start`), and while the answer sits on a bound
 * of the bracket the bracket is re-centred on it and the NLP solved again from the answer: a
 * trust region for T ("Starting point and bracket" in collocation.hpp).
 */
CollocationResult solve_free_time(const Problem& problem, const std::vector<double>& mesh,
                                  const CollocationOptions& options, std::vector<double> start,
                                  StopCondition& stop) {
  double centre = start.empty() ? problem.T() : start.back();
  int iterations = 0;
  for (int moves = 0;; ++moves) {
    const double lo = std::max(kMinFreeTime, centre / kTimeBracket);
    const double hi = std::min(kMaxHorizon, centre * kTimeBracket);
    CollocationResult r = solve_on_mesh(problem, mesh, options, {std::move(start), lo, hi}, stop);
    iterations += r.ipopt_iterations;
    r.ipopt_iterations = iterations;
    if (!r.converged() || !on_bracket(r.T_opt, lo, hi)) {
      if (moves > 0) {
        r.message += "; T's bracket moved " + std::to_string(moves) + " time(s)";
      }
      return r;
    }
    centre = r.T_opt;
    start = unknowns_of(problem, r);
  }
}

/// The collocation interpolants on interval k of a solved mesh (Betts 2nd ed. Sec. 4.6.2):
/// the cubic Hermite x_H(s) through x_k, x_{k+1} with slopes f_k, f_{k+1}, and the quadratic
/// u_Q(s) through u_k, u_{k+1/2}, u_{k+1}, s = (t - t_k) / h_k in [0, 1]. At a solution of the
/// NLP, x_H(1/2) = x_{k+1/2} (Hermite defect) and x_H'(1/2) = f_{k+1/2} (Simpson defect).
struct IntervalInterpolant {
  double h;
  Vec4 xa, xb, fa, fb;
  double ua, um, ub;

  IntervalInterpolant(const Problem& p, const CollocationResult& r, int k) {
    const auto i = static_cast<std::size_t>(k);
    h = r.t[i + 1] - r.t[i];
    xa = r.x[i];
    xb = r.x[i + 1];
    ua = r.u[i];
    um = r.u_mid[i];
    ub = r.u[i + 1];
    fa = dynamics(p, xa, ua);
    fb = dynamics(p, xb, ub);
  }
  Vec4 x(double s) const { return hermite_cubic(s, h, xa, fa, xb, fb); }
  Vec4 dxdt(double s) const { return hermite_cubic_slope(s, h, xa, fa, xb, fb); }
  double u(double s) const {
    return 2 * (s - 0.5) * (s - 1) * ua - 4 * s * (s - 1) * um + 2 * s * (s - 0.5) * ub;
  }
};

/// Per-interval error estimates of collocation.hpp: eta_k = max_i int |x_H' - f(x_H, u_Q)|_i dt
/// / max(1, max |x_i|). The residual vanishes at t_k, t_{k+1/2} and t_{k+1}, so each half of
/// the interval is integrated separately (4-point Gauss-Legendre each) to keep |.| smooth.
std::vector<double> interval_errors(const Problem& p, const CollocationResult& r) {
  Vec4 scale = Vec4::Ones();
  for (const auto* xs : {&r.x, &r.x_mid}) {
    for (const Vec4& x : *xs) scale = scale.cwiseMax(x.cwiseAbs());
  }
  static constexpr std::array<double, 4> node{0.3399810435848563, -0.3399810435848563,
                                              0.8611363115940526, -0.8611363115940526};
  static constexpr std::array<double, 4> weight{0.6521451548625461, 0.6521451548625461,
                                                0.3478548451374538, 0.3478548451374538};
  const int N = static_cast<int>(r.t.size()) - 1;
  std::vector<double> eta(static_cast<std::size_t>(N));
  for (int k = 0; k < N; ++k) {
    const IntervalInterpolant I(p, r, k);
    Vec4 integral = Vec4::Zero();
    for (double centre : {0.25, 0.75}) {
      for (std::size_t j = 0; j < node.size(); ++j) {
        const double s = centre + 0.25 * node[j];
        const Vec4 res = I.dxdt(s) - dynamics(p, I.x(s), I.u(s));
        integral += (0.25 * I.h * weight[j]) * res.cwiseAbs();  // ds-half-width 1/4, dt = h ds
      }
    }
    eta[static_cast<std::size_t>(k)] = integral.cwiseQuotient(scale).maxCoeff();
  }
  return eta;
}

/// Largest number of pieces an interval is split into in one refinement step (Betts' M1).
constexpr int kMaxSplit = 5;

/// Pieces per interval: 1 where eta_k <= tol, else the M in [2, kMaxSplit] that the scheme's
/// order predicts to suffice: eta_k scales like h^4, so M = ceil((eta_k / tol)^(1/4)).
std::vector<int> split_counts(const std::vector<double>& eta, double tol) {
  std::vector<int> M(eta.size(), 1);
  for (std::size_t k = 0; k < eta.size(); ++k) {
    if (eta[k] > tol) {
      const double want = std::ceil(std::pow(eta[k] / tol, 0.25));
      M[k] = static_cast<int>(std::clamp(want, 2.0, static_cast<double>(kMaxSplit)));
    }
  }
  return M;
}

/// The refined mesh and the previous solution interpolated onto it (states by the Hermite
/// cubic, controls by the quadratic of each old interval; unsplit intervals keep their values).
/// `mesh` is the solved NLP's own (r.t, or tau with r.t = T_opt tau for a free T); the refined
/// one is in the same variable, and for a free T the starting point ends with T_opt.
std::pair<std::vector<double>, std::vector<double>> refine(const Problem& p,
                                                           const CollocationResult& r,
                                                           const std::vector<double>& mesh,
                                                           const std::vector<int>& M) {
  std::vector<double> refined{mesh.front()};
  std::vector<double> start;
  const auto push = [&](const Vec4& x, double u) { append_point(start, x, u); };
  push(r.x.front(), r.u.front());
  const int N = static_cast<int>(r.t.size()) - 1;
  for (int k = 0; k < N; ++k) {
    const auto i = static_cast<std::size_t>(k);
    if (M[i] == 1) {
      push(r.x_mid[i], r.u_mid[i]);
    } else {
      const IntervalInterpolant I(p, r, k);
      for (int j = 0; j < M[i]; ++j) {
        const double s0 = static_cast<double>(j) / M[i];
        const double sm = (j + 0.5) / M[i];
        if (j > 0) {
          refined.push_back(mesh[i] + s0 * (mesh[i + 1] - mesh[i]));
          push(I.x(s0), I.u(s0));
        }
        push(I.x(sm), I.u(sm));
      }
    }
    refined.push_back(mesh[i + 1]);
    push(r.x[i + 1], r.u[i + 1]);
  }
  if (p.free_T()) start.push_back(r.T_opt);
  return {std::move(refined), std::move(start)};
}

}  // namespace

void CollocationOptions::validate() const {
  check_options(OptionScope::Collocation, {{"intervals", intervals},
                                           {"tol", tol},
                                           {"max_iter", max_iter},
                                           {"print_level", print_level},
                                           {"mesh_tol", mesh_tol},
                                           {"max_mesh_iterations", max_mesh_iterations},
                                           {"max_time", max_time}});
  if (linear_solver.empty()) throw InvalidArgument("linear_solver must not be empty");
}

int automatic_intervals(const Problem& problem) {
  const double n = std::ceil(80.0 * problem.T());
  return static_cast<int>(std::clamp(n, 50.0, static_cast<double>(kMaxCollocationIntervals)));
}

void CollocationResult::discard_answer() {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (auto* v : {&t, &u, &t_mid, &u_mid, &interval_error}) v->clear();
  for (auto* v : {&x, &x_mid, &lambda}) v->clear();
  cost = max_defect = error_estimate = T_opt = nan;
  z0.setConstant(nan);
}

std::vector<Vec8> CollocationResult::evaluate(const Problem& problem,
                                              const std::vector<double>& times) const {
  const std::size_t n = t.size();
  if (n < 2 || x.size() != n || u.size() != n || lambda.size() != n || u_mid.size() + 1 != n) {
    throw InvalidArgument("this solution has no trajectory to evaluate: " + message);
  }
  for (double time : times) {
    if (!std::isfinite(time) || time < t.front() || time > t.back()) {
      throw InvalidArgument("t must be finite and in [" + format(t.front()) + ", " +
                            format(t.back()) + "], got " + format(time));
    }
  }
  std::vector<Vec8> out;
  out.reserve(times.size());
  for (double time : times) {
    const GridPosition at = locate(t, time);
    const auto k = static_cast<int>(at.k);
    Vec8 z;
    z.head<4>() = IntervalInterpolant(problem, *this, k).x(at.s);
    z.tail<4>() = (1.0 - at.s) * lambda[at.k] + at.s * lambda[at.k + 1];
    out.push_back(z);
  }
  return out;
}

CollocationResult solve_collocation(const Problem& problem, const CollocationOptions& options) {
  return with_stop_of(
      options, [&](StopCondition& stop) { return solve_collocation(problem, options, stop); });
}

CollocationResult solve_collocation(const Problem& problem, const CollocationOptions& options,
                                    StopCondition& stop) {
  options.validate();
  const auto start = Clock::now();
  const int N = options.intervals > 0 ? options.intervals : automatic_intervals(problem);
  std::vector<double> mesh = starting_mesh(problem, N);

  CollocationResult res;
  res.T_opt = fixed_time(problem);
  int iterations = 0;
  std::vector<double> warm;
  std::vector<MeshIteration> history;
  for (int pass = 0;; ++pass) {
    if (stop.poll()) {
      // Between two solves of a refinement the last one is converged but not what was asked.
      res.status = stop.status();
      res.message = stop.describe() + " before solve " + std::to_string(pass + 1) + " on " +
                    std::to_string(mesh.size() - 1) + " intervals";
      discard(res, problem);
      break;
    }
    res = problem.free_T() ? solve_free_time(problem, mesh, options, std::move(warm), stop)
                           : solve_on_mesh(problem, mesh, options, {std::move(warm)}, stop);
    iterations += res.ipopt_iterations;
    if (res.t.empty()) break;  // no solution point to estimate the error of
    res.interval_error = interval_errors(problem, res);
    res.error_estimate = *std::max_element(res.interval_error.begin(), res.interval_error.end());
    history.push_back({res.intervals, res.error_estimate, res.cost, res.ipopt_iterations});
    res.mesh_iterations = pass;
    if (options.mesh_tol <= 0.0 || !res.converged()) break;
    if (res.error_estimate <= options.mesh_tol) {
      res.message += "; mesh tolerance " + format(options.mesh_tol) + " met after " +
                     std::to_string(pass) + " refinement(s), " + std::to_string(res.intervals) +
                     " intervals";
      break;
    }
    const std::vector<int> M = split_counts(res.interval_error, options.mesh_tol);
    const long long next = std::accumulate(M.begin(), M.end(), 0LL);
    if (pass >= options.max_mesh_iterations || next > kMaxCollocationIntervals) {
      res.message += "; mesh tolerance " + format(options.mesh_tol) + " NOT met (estimate " +
                     format(res.error_estimate) + " after " + std::to_string(pass) +
                     " refinement(s), " + std::to_string(res.intervals) + " intervals; " +
                     (next > kMaxCollocationIntervals
                          ? "the next mesh would exceed " +
                                std::to_string(kMaxCollocationIntervals) + " intervals)"
                          : "max_mesh_iterations reached)");
      break;
    }
    std::tie(mesh, warm) = refine(problem, res, mesh, M);
  }
  res.ipopt_iterations = iterations;
  res.mesh_history = std::move(history);
  res.solve_time_s = std::chrono::duration<double>(Clock::now() - start).count();
  return res;
}

int check_derivatives(const Problem& problem, int intervals, double tol,
                      const CollocationOptions& options) {
  if (intervals < 1 || intervals > kMaxCollocationIntervals) {
    throw InvalidArgument("intervals must be in [1, " + std::to_string(kMaxCollocationIntervals) +
                          "], got " + std::to_string(intervals));
  }
  if (!(tol > 0.0)) throw InvalidArgument("tol must be > 0, got " + format(tol));
  CollocationOptions o = options;
  o.print_level = 0;
  o.validate();
  o.max_iter = 0;  // Ipopt checks the derivatives at the starting point and stops
  const Ipopt::SmartPtr<ipopt::DerivativeCheckJournal> findings = new ipopt::DerivativeCheckJournal;
  const std::lock_guard<std::mutex> lock(ipopt_mutex());  // see ipopt_mutex()
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = make_app(o, GetRawPtr(findings));
  app->Options()->SetStringValue("derivative_test", "second-order");
  app->Options()->SetNumericValue("derivative_test_tol", tol);
  // The check runs at the starting point perturbed by up to this much per entry (generic, not
  // a special point); Ipopt's default 10 inflates the objective to O(1e3), whose rounding
  // error over a 1e-8 forward-difference step (about 1e3 eps / 1e-8 = 2e-5) would then mask a
  // 1e-6 test. States of order one keep the finite differences accurate to about 1e-7
  // (measured: largest relative deviation 1.5e-7 over all entries, N = 10).
  app->Options()->SetNumericValue("point_perturbation_radius", 1.0);
  initialize(*app);
  Ipopt::SmartPtr<HermiteSimpsonNlp> nlp =
      new HermiteSimpsonNlp(problem, starting_mesh(problem, intervals), o);
  const Ipopt::ApplicationReturnStatus s = app->OptimizeTNLP(GetRawPtr(nlp));
  if (nlp->error) std::rethrow_exception(nlp->error);
  findings->rethrow_if_failed();
  require_valid_options(s, o);
  if (!checker_finished(s)) {
    throw Error(std::string("Ipopt stopped before its derivative checker finished (") +
                return_status_name(s) + ")");
  }
  return findings->flagged();
}

}  // namespace ballbeam
