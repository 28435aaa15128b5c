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

/// Largest horizon accepted: beyond it the Hamiltonian system's growth over the horizon
/// (about exp(2 T) for the paper's weights) makes any answer meaningless in double precision
/// unless the horizon is cut into thousands of segments.
inline constexpr double kMaxHorizon = 1.0e4;

/// The problem's fields, in the order they are checked (the first invalid one is reported).
inline constexpr std::array<std::string_view, 10> kProblemFields = {
    "alpha", "beta", "T", "x0", "xf", "Q", "R", "umax", "theta_max", "r_max"};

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

/// Check the value of a vector field (x0, xf, Q), naming the entry that is wrong.
/// @throws InvalidArgument naming the field
void check_problem_field(std::string_view field, const Vec4& value);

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
   */
  Problem(double alpha, double beta, double T, const Vec4& x0, const Vec4& xf, const Vec4& Q,
          double R, const Limits& limits = {});

  double alpha() const { return alpha_; }
  double beta() const { return beta_; }
  double T() const { return T_; }
  const Vec4& x0() const { return x0_; }
  const Vec4& xf() const { return xf_; }
  const Vec4& Q() const { return Q_; }
  double R() const { return R_; }
  const Limits& limits() const { return limits_; }

  /// Every field equal (the limits included).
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
