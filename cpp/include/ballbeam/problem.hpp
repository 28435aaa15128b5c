/**
 * @file problem.hpp
 * @brief The fixed-final-time ball-and-beam optimal control problem (Palmer & Feng, 1999).
 *
 * State x = [r, r', theta, theta'], control u (beam angular acceleration), paper eq. (1):
 *
 *     x1' = x2,  x2' = alpha (x1 x4^2 - beta sin x3),  x3' = x4,  x4' = u.
 *
 * Cost, the general form of paper eqs. (3)-(4):
 *
 *     J = int_0^T  sum_i Q_i (x_i - xf_i)^2 + R u^2  dt,   x(0) = x0,  x(T) = xf.
 *
 * The paper's eq. (3) with a terminal cost phi (FinalConditions): any component i of x(T) may
 * be free instead of fixed, with the penalty S_i (x_i(T) - xf_i)^2 in phi (S_i = 0: fully
 * free), and T itself may be free, priced by w T in phi (time_weight w > 0):
 *
 *     J = phi(x(T), T) + int_0^T L dt,   phi = sum_{i free} S_i (x_i(T) - xf_i)^2 + w T.
 *
 * The paper's case is the default: alpha = 0.7143, beta = 9.81, T = 6, x0 = [2,0,0,0], xf = 0,
 * Q = 1, R = 1.
 *
 * Optionally with the limits |u| <= umax, |x3| <= theta_max and |x1| <= r_max. Only
 * collocation models them (as bounds on its unknowns); shooting and the hybrid's shooting
 * polish solve the unconstrained Hamiltonian system and refuse a problem that has them
 * (require_modelled_limits).
 */
#ifndef BALLBEAM_PROBLEM_HPP
#define BALLBEAM_PROBLEM_HPP

#include <array>
#include <optional>
#include <string>
#include <string_view>

#include "ballbeam/error.hpp"
#include "ballbeam/types.hpp"

namespace ballbeam {

/// The optional limits of a problem; each, when set, is a finite number > 0.
struct Limits {
  std::optional<double> umax;       ///< |u| <= umax
  std::optional<double> theta_max;  ///< |x3| <= theta_max
  std::optional<double> r_max;      ///< |x1| <= r_max

  bool any() const { return umax || theta_max || r_max; }
};

/// How the problem ends: which components of x(T) are free (the others are fixed at xf), their
/// terminal weights, and whether the final time is free. The default fixes everything.
struct FinalConditions {
  int free_mask = 0;         ///< bit i set: component i (0-based) of x(T) is free
  Vec4 S = Vec4::Zero();     ///< terminal weights S_i >= 0, zero where x_i(T) is fixed
  bool free_T = false;       ///< T is free (the problem's T is the initial guess)
  double time_weight = 0.0;  ///< w > 0 of the term w T when free_T, else 0

  bool free(int i) const { return ((free_mask >> i) & 1) != 0; }
  bool any() const { return free_mask != 0 || free_T; }
  bool operator==(const FinalConditions& o) const {
    return free_mask == o.free_mask && S == o.S && free_T == o.free_T &&
           time_weight == o.time_weight;
  }
};

/// Largest horizon accepted: beyond it the Hamiltonian system's growth over the horizon
/// (about exp(2 T) for the paper's weights) makes any answer meaningless in double precision
/// unless the horizon is cut into thousands of segments.
inline constexpr double kMaxHorizon = 1.0e4;

/// The problem's fields, in the order they are checked (the first invalid one is reported).
inline constexpr std::array<std::string_view, 14> kProblemFields = {
    "alpha", "beta",      "T",     "x0",         "xf", "Q",      "R",
    "umax",  "theta_max", "r_max", "free_final", "S",  "free_T", "time_weight"};

/// What a field of kProblemFields must be, as the messages say: "<field> <rule>, got <value>"
/// (for a limit, the rule of a limit that is set).
std::string problem_field_rule(std::string_view field);

/// The InvalidArgument "<field> <rule>, got <got>" (`rule` empty: the field's own).
InvalidArgument invalid_problem_field(std::string_view field, const std::string& got,
                                      const std::string& rule = {});

/// Check the value of a scalar field (alpha, beta, T, R, or a limit that is set); the
/// message states `rule` (empty: the field's own).
/// @throws InvalidArgument naming the field
void check_problem_field(std::string_view field, double value, const std::string& rule = {});

/// Check the value of a vector field (x0, xf, Q, S), naming the entry that is wrong.
/// @throws InvalidArgument naming the field
void check_problem_field(std::string_view field, const Vec4& value);

/// Check the final conditions: S (check_problem_field) zero where fixed, and time_weight > 0
/// exactly when T is free.
/// @throws InvalidArgument naming the field
void check_final_conditions(const FinalConditions& final_conditions);

/**
 * @brief An immutable description of one optimal control problem.
 *
 * The constructor checks every field (check_problem_field, in the order of kProblemFields)
 * and throws InvalidArgument with a message that names the field and the allowed range.
 */
class Problem {
 public:
  /// The paper's problem.
  Problem();

  /**
   * @param alpha  mass/inertia factor of the ball, paper eq. (2); > 0
   * @param beta   gravitational acceleration; > 0
   * @param T      final time; in (0, kMaxHorizon]
   * @param x0     initial state; finite
   * @param xf     final (target) state; finite
   * @param Q      diagonal state weights; each > 0
   * @param R      control weight; > 0
   * @param limits optional limits; each set one finite and > 0
   * @param final_conditions free components and final time; free_mask in [0, 15], S finite,
   *        >= 0 and zero where fixed, time_weight finite and > 0 when free_T, else 0
   */
  Problem(double alpha, double beta, double T, const Vec4& x0, const Vec4& xf, const Vec4& Q,
          double R, const Limits& limits = {}, const FinalConditions& final_conditions = {});

  double alpha() const { return alpha_; }
  double beta() const { return beta_; }
  double T() const { return T_; }
  const Vec4& x0() const { return x0_; }
  const Vec4& xf() const { return xf_; }
  const Vec4& Q() const { return Q_; }
  double R() const { return R_; }
  const Limits& limits() const { return limits_; }
  const FinalConditions& final_conditions() const { return final_; }
  /// Component i (0-based) of x(T) is free.
  bool free_final(int i) const { return final_.free(i); }
  const Vec4& S() const { return final_.S; }
  bool free_T() const { return final_.free_T; }
  double time_weight() const { return final_.time_weight; }
  /// The same problem with another final time (a free-T solve's answer, or a trial T).
  Problem with_T(double T) const;
  /// The same problem from another initial state (a continuation in x0).
  Problem with_x0(const Vec4& x0) const;
  /// The same problem with other final conditions (a free-T problem with T fixed).
  Problem with_final_conditions(const FinalConditions& final_conditions) const;

  /// Every field equal (the limits and final conditions included).
  bool operator==(const Problem& other) const;
  bool operator!=(const Problem& other) const { return !(*this == other); }

 private:
  double alpha_;
  double beta_;
  double T_;
  Vec4 x0_;
  Vec4 xf_;
  Vec4 Q_;
  double R_;
  Limits limits_;
  FinalConditions final_;
};

/// The solution methods, for the rules that depend on the method.
enum class Method { Shooting, Collocation, Hybrid };

/// "shooting", "collocation" or "hybrid".
const char* method_name(Method method);

/// Which limits a method models: collocation all of them, the others none.
bool models_limits(Method method);

/**
 * @brief Refuse a problem whose limits the method does not model, with the message users see:
 *        "method 'shooting' does not model state limits theta_max/r_max; use
 *        method='collocation'" (or "does not saturate the control (umax is set)").
 * @throws InvalidArgument
 */
void require_modelled_limits(const Problem& problem, Method method);

}  // namespace ballbeam

#endif  // BALLBEAM_PROBLEM_HPP
