/**
 * @file grid.hpp
 * @brief Time grids and the piecewise cubic Hermite interpolant on them: the one place the
 *        solvers, the simulation and the dense outputs take these from.
 *
 * Uniform grid of n points on [0, T]:  t_i = T i / (n - 1), i = 0..n-1, with t_{n-1} = T
 * exactly (the quotient may round below T). Shooting's nodes and output grid, collocation's
 * starting mesh and the simulation's output grid are all this grid.
 *
 * Cubic Hermite interpolant on an interval [t_k, t_k + h], in s = (t - t_k) / h in [0, 1],
 * through y_a = y(t_k) and y_b = y(t_k + h) with time derivatives d_a and d_b:
 *
 *     y(s) = (2 s^3 - 3 s^2 + 1) y_a + (s^3 - 2 s^2 + s) h d_a
 *          + (3 s^2 - 2 s^3) y_b + (s^3 - s^2) h d_b,
 *
 * exact for cubics, error O(h^4) for smooth y. Collocation's state between mesh points is this
 * cubic with the slopes f(x_k, u_k) (Hermite-Simpson collocates exactly it, Betts 2nd ed.
 * Sec. 4.6.2), and open_loop_cubic replays a control table through it.
 */
#ifndef BALLBEAM_GRID_HPP
#define BALLBEAM_GRID_HPP

#include <cstddef>
#include <vector>

namespace ballbeam {

/// Cap of automatic_output_points (T > 400): 20001 points hold a trajectory of 8 doubles in
/// 1.3 MB whatever the horizon.
inline constexpr int kMaxAutomaticOutputPoints = 20001;

/**
 * @brief The uniform grid t_i = T i / (n - 1), i = 0..n-1, with the last point T exactly.
 * @param T       end of the grid, > 0
 * @param points  number of points n, >= 2
 * @throws InvalidArgument if points < 2.
 */
std::vector<double> uniform_grid(double T, int points);

/// Points of an automatic output grid on [0, T]: ceil(50 T) + 1 (50 per second), at least
/// 201 and at most kMaxAutomaticOutputPoints.
int automatic_output_points(double T);

/// Where a time falls in a strictly increasing table t (at least two entries).
struct GridPosition {
  std::size_t k;  ///< interval [t_k, t_{k+1}] holding the time (the last one holds t.back())
  double s;       ///< (t - t_k) / (t_{k+1} - t_k), in [0, 1]
  double h;       ///< t_{k+1} - t_k
};

/// The interval of `t` that holds `time`, clamped to [t.front(), t.back()] first.
GridPosition locate(const std::vector<double>& t, double time);

/// The cubic Hermite interpolant above at s in [0, 1] (V: double or an Eigen vector).
template <class V>
V hermite_cubic(double s, double h, const V& ya, const V& da, const V& yb, const V& db) {
  const double s2 = s * s, s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * ya + (s3 - 2 * s2 + s) * h * da + (3 * s2 - 2 * s3) * yb +
         (s3 - s2) * h * db;
}

/// The time derivative dy/dt of hermite_cubic at s.
template <class V>
V hermite_cubic_slope(double s, double h, const V& ya, const V& da, const V& yb, const V& db) {
  const double s2 = s * s;
  return ((6 * s2 - 6 * s) * (ya - yb)) / h + (3 * s2 - 4 * s + 1) * da + (3 * s2 - 2 * s) * db;
}

}  // namespace ballbeam

#endif  // BALLBEAM_GRID_HPP
