// The uniform grid, the automatic output grid's size, interval location and the cubic Hermite
// interpolant (grid.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ballbeam/error.hpp"
#include "ballbeam/grid.hpp"
#include "ballbeam/types.hpp"

namespace bb = ballbeam;

TEST(Grid, UniformGridEndsAtTExactly) {
  // t_i = T i / (n - 1), and the last point is T itself, whatever the quotient rounds to.
  const std::vector<double> t = bb::uniform_grid(0.3, 4);
  ASSERT_EQ(t.size(), 4u);
  EXPECT_EQ(t.front(), 0.0);
  EXPECT_EQ(t.back(), 0.3);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(t[static_cast<std::size_t>(i)], i == 3 ? 0.3 : 0.3 * i / 3);
  EXPECT_THROW(bb::uniform_grid(1.0, 1), bb::InvalidArgument);
}

TEST(Grid, AutomaticOutputPointsAreFiftyPerSecondWithinBounds) {
  EXPECT_EQ(bb::automatic_output_points(0.5), 201);
  EXPECT_EQ(bb::automatic_output_points(6.0), 301);
  EXPECT_EQ(bb::automatic_output_points(6.01), 302);  // ceil(300.5) + 1
  EXPECT_EQ(bb::automatic_output_points(400.0), bb::kMaxAutomaticOutputPoints);
  EXPECT_EQ(bb::automatic_output_points(1e4), bb::kMaxAutomaticOutputPoints);
}

TEST(Grid, LocateFindsTheIntervalAndClamps) {
  const std::vector<double> t{0.0, 1.0, 3.0};
  const bb::GridPosition mid = bb::locate(t, 2.0);
  EXPECT_EQ(mid.k, 1u);
  EXPECT_EQ(mid.s, 0.5);
  EXPECT_EQ(mid.h, 2.0);
  EXPECT_EQ(bb::locate(t, 1.0).k, 1u);  // a node starts its interval ...
  EXPECT_EQ(bb::locate(t, 3.0).k, 1u);  // ... but the last one closes the last interval
  EXPECT_EQ(bb::locate(t, 3.0).s, 1.0);
  EXPECT_EQ(bb::locate(t, -1.0).k, 0u);
  EXPECT_EQ(bb::locate(t, -1.0).s, 0.0);
  EXPECT_EQ(bb::locate(t, 7.0).s, 1.0);
}

TEST(Grid, HermiteCubicIsExactForCubics) {
  // y = 1 - 2 t + 0.5 t^2 + 0.25 t^3 on [1, 2.5]: the interpolant and its slope reproduce it.
  const auto y = [](double t) { return 1.0 - 2.0 * t + 0.5 * t * t + 0.25 * t * t * t; };
  const auto dy = [](double t) { return -2.0 + t + 0.75 * t * t; };
  const double a = 1.0, h = 1.5;
  for (double s : {0.0, 0.2, 0.5, 0.9, 1.0}) {
    const double t = a + s * h;
    // Rounding only: a few ulps of the terms (|y|, |dy| < 10).
    EXPECT_NEAR(bb::hermite_cubic(s, h, y(a), dy(a), y(a + h), dy(a + h)), y(t), 1e-14) << s;
    EXPECT_NEAR(bb::hermite_cubic_slope(s, h, y(a), dy(a), y(a + h), dy(a + h)), dy(t), 1e-13) << s;
  }
  // Eigen vectors interpolate component by component.
  const bb::Vec4 ya(1, 2, 3, 4), da(0, 1, 0, -1), yb(2, 2, 2, 2), db(1, 0, 1, 0);
  const bb::Vec4 v = bb::hermite_cubic(0.3, h, ya, da, yb, db);
  for (int i = 0; i < 4; ++i) {
    EXPECT_DOUBLE_EQ(v[i], bb::hermite_cubic(0.3, h, ya[i], da[i], yb[i], db[i])) << i;
  }
}
