// The problem's field rules and the numbers in their messages, as the Python face shows them.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "ballbeam/error.hpp"
#include "ballbeam/problem.hpp"

namespace bb = ballbeam;

// Python's repr of the same doubles (the messages of the two faces agree).
TEST(Problem, NumbersInMessagesReadAsPythonsRepr) {
  const double inf = std::numeric_limits<double>::infinity();
  const std::pair<double, const char*> cases[] = {{0.0, "0.0"},
                                                  {-0.0, "-0.0"},
                                                  {1.0, "1.0"},
                                                  {-1.0, "-1.0"},
                                                  {0.1, "0.1"},
                                                  {0.7143, "0.7143"},
                                                  {2e4, "20000.0"},
                                                  {1e-4, "0.0001"},
                                                  {1e-5, "1e-05"},
                                                  {1.5e-7, "1.5e-07"},
                                                  {1e16, "1e+16"},
                                                  {123456789012345.0, "123456789012345.0"},
                                                  {1e300, "1e+300"},
                                                  {-2.5e-300, "-2.5e-300"},
                                                  {inf, "inf"},
                                                  {-inf, "-inf"},
                                                  {1.0 / 3.0, "0.3333333333333333"},
                                                  {std::nan(""), "nan"}};
  for (const auto& [value, text] : cases) EXPECT_EQ(bb::format_number(value), text) << text;
}

// Each field is refused with "<field> <rule>, got <value>", in the constructor's order.
TEST(Problem, FieldsAreRefusedByTheirRules) {
  const auto message = [](auto&& make) {
    try {
      make();
    } catch (const bb::InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const bb::Vec4 x0(2.0, 0.0, 0.0, 0.0);
  EXPECT_EQ(
      message([&] { bb::Problem(0.7, 9.81, 2e4, x0, bb::Vec4::Zero(), bb::Vec4::Ones(), 1.0); }),
      "T must be a finite number in (0, 10000], got 20000.0");
  EXPECT_EQ(
      message([&] { bb::Problem(-1.0, 9.81, -1.0, x0, bb::Vec4::Zero(), bb::Vec4::Ones(), 1.0); }),
      "alpha must be a finite number > 0, got -1.0");  // the first invalid field
  EXPECT_EQ(message([&] {
              bb::Problem(0.7, 9.81, 6.0, x0, bb::Vec4::Zero(), bb::Vec4(1.0, 1.0, 0.0, 1.0), 1.0);
            }),
            "Q must be a finite number > 0 or have 4 finite entries > 0, got 0.0 at index 2");
  bb::Limits limits;
  limits.r_max = std::nan("");
  EXPECT_EQ(message([&] {
              bb::Problem(0.7, 9.81, 6.0, x0, bb::Vec4::Zero(), bb::Vec4::Ones(), 1.0, limits);
            }),
            "r_max must be a finite number > 0, got nan");
  for (const std::string_view field : bb::kProblemFields) {
    EXPECT_EQ(bb::problem_field_rule(field).rfind("must ", 0), 0u) << field;
  }
}

TEST(Problem, EqualityIsByEveryField) {
  bb::Limits limits;
  limits.umax = 1.0;
  const bb::Problem paper;
  const bb::Problem limited(0.7143, 9.81, 6.0, paper.x0(), paper.xf(), paper.Q(), 1.0, limits);
  EXPECT_EQ(paper, bb::Problem(0.7143, 9.81, 6.0, paper.x0(), paper.xf(), paper.Q(), 1.0));
  EXPECT_NE(paper, limited);
  EXPECT_NE(paper, bb::Problem(0.7143, 9.81, 5.0, paper.x0(), paper.xf(), paper.Q(), 1.0));
}

TEST(Problem, WithAnotherFieldKeepsTheRestAndIsValidated) {
  bb::Limits limits;
  limits.umax = 1.5;
  bb::FinalConditions ends;
  ends.free_T = true;
  ends.time_weight = 2.0;
  const bb::Problem p(0.7143, 9.81, 6.0, bb::Vec4(2, 0, 0, 0), bb::Vec4::Zero(), bb::Vec4::Ones(),
                      1.0, limits, ends);
  const bb::Vec4 x0(-3.0, 0.5, 0.3, -0.5);
  EXPECT_EQ(p.with_x0(x0), bb::Problem(0.7143, 9.81, 6.0, x0, bb::Vec4::Zero(), bb::Vec4::Ones(),
                                       1.0, limits, ends));
  const bb::Problem fixed = p.with_final_conditions(bb::FinalConditions{});
  EXPECT_FALSE(fixed.free_T());
  EXPECT_EQ(fixed.limits().umax, 1.5);
  EXPECT_EQ(fixed.with_final_conditions(ends), p);
  EXPECT_THROW(p.with_x0(bb::Vec4(std::nan(""), 0, 0, 0)), bb::InvalidArgument);
}
