#include "ballbeam/problem.hpp"

#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

#include "ballbeam/error.hpp"

namespace ballbeam {
namespace {

bool positive(double v) {
  return std::isfinite(v) && v > 0.0;
}

}  // namespace

void check_final_conditions(const FinalConditions& f) {
  if (f.free_mask < 0 || f.free_mask > 15) {
    throw invalid_problem_field("free_final", "the mask " + std::to_string(f.free_mask));
  }
  check_problem_field("S", f.S);
  for (int i = 0; i < 4; ++i) {
    if (!f.free(i) && f.S[i] != 0.0) {
      throw invalid_problem_field("S", format_number(f.S[i]) + " at index " + std::to_string(i) +
                                           ", where component " + std::to_string(i + 1) +
                                           " is fixed (not in free_final)");
    }
  }
  if (f.free_T) {
    check_problem_field("time_weight", f.time_weight);
  } else if (f.time_weight != 0.0) {
    throw InvalidArgument("time_weight applies only when T is free (free_T), got " +
                          format_number(f.time_weight));
  }
}

std::string problem_field_rule(std::string_view field) {
  if (field == "T") {
    char bound[32];
    std::snprintf(bound, sizeof bound, "%g", kMaxHorizon);
    return std::string("must be a finite number in (0, ") + bound + "]";
  }
  if (field == "x0" || field == "xf") return "must have 4 finite entries";
  if (field == "Q") return "must be a finite number > 0 or have 4 finite entries > 0";
  if (field == "free_final") return "must list distinct components among 1, 2, 3, 4";
  if (field == "S") {
    return "must be a finite number >= 0 or have 4 finite entries >= 0, zero where the final "
           "state is fixed";
  }
  if (field == "free_T") return "must be True or False";
  if (field == "time_weight") return "must be a finite number > 0 when T is free";
  return "must be a finite number > 0";
}

InvalidArgument invalid_problem_field(std::string_view field, const std::string& got,
                                      const std::string& rule) {
  return InvalidArgument(std::string(field) + " " +
                         (rule.empty() ? problem_field_rule(field) : rule) + ", got " + got);
}

void check_problem_field(std::string_view field, double value, const std::string& rule) {
  if (!positive(value) || (field == "T" && value > kMaxHorizon)) {
    throw invalid_problem_field(field, format_number(value), rule);
  }
}

void check_problem_field(std::string_view field, const Vec4& value) {
  for (int i = 0; i < 4; ++i) {
    if (!std::isfinite(value[i]) || (field == "Q" && value[i] <= 0.0) ||
        (field == "S" && value[i] < 0.0)) {
      throw invalid_problem_field(field,
                                  format_number(value[i]) + " at index " + std::to_string(i));
    }
  }
}

Problem::Problem()
    : Problem(0.7143, 9.81, 6.0, Vec4(2.0, 0.0, 0.0, 0.0), Vec4::Zero(), Vec4::Ones(), 1.0) {}

Problem::Problem(double alpha, double beta, double T, const Vec4& x0, const Vec4& xf, const Vec4& Q,
                 double R, const Limits& limits, const FinalConditions& final_conditions)
    : alpha_(alpha),
      beta_(beta),
      T_(T),
      x0_(x0),
      xf_(xf),
      Q_(Q),
      R_(R),
      limits_(limits),
      final_(final_conditions) {
  check_problem_field("alpha", alpha);
  check_problem_field("beta", beta);
  check_problem_field("T", T);
  check_problem_field("x0", x0);
  check_problem_field("xf", xf);
  check_problem_field("Q", Q);
  check_problem_field("R", R);
  for (const auto& [name, limit] :
       {std::pair{"umax", limits.umax}, std::pair{"theta_max", limits.theta_max},
        std::pair{"r_max", limits.r_max}}) {
    if (limit) check_problem_field(name, *limit);
  }
  check_final_conditions(final_);
}

Problem Problem::with_T(double T) const {
  return Problem(alpha_, beta_, T, x0_, xf_, Q_, R_, limits_, final_);
}

Problem Problem::with_x0(const Vec4& x0) const {
  return Problem(alpha_, beta_, T_, x0, xf_, Q_, R_, limits_, final_);
}

Problem Problem::with_final_conditions(const FinalConditions& final_conditions) const {
  return Problem(alpha_, beta_, T_, x0_, xf_, Q_, R_, limits_, final_conditions);
}

bool Problem::operator==(const Problem& other) const {
  return alpha_ == other.alpha_ && beta_ == other.beta_ && T_ == other.T_ && x0_ == other.x0_ &&
         xf_ == other.xf_ && Q_ == other.Q_ && R_ == other.R_ &&
         limits_.umax == other.limits_.umax && limits_.theta_max == other.limits_.theta_max &&
         limits_.r_max == other.limits_.r_max && final_ == other.final_;
}

const char* method_name(Method method) {
  switch (method) {
    case Method::Shooting:
      return "shooting";
    case Method::Collocation:
      return "collocation";
    case Method::Hybrid:
      break;
  }
  return "hybrid";
}

bool models_limits(Method method) {
  return method == Method::Collocation;
}

void require_modelled_limits(const Problem& problem, Method method) {
  if (models_limits(method)) return;
  const Limits& limits = problem.limits();
  const std::string name = std::string("method '") + method_name(method) + "' ";
  if (limits.theta_max || limits.r_max) {
    throw InvalidArgument(name +
                          "does not model state limits theta_max/r_max; use method='collocation'");
  }
  if (limits.umax) {
    throw InvalidArgument(name +
                          "does not saturate the control (umax is set); use method='collocation'");
  }
}

}  // namespace ballbeam
