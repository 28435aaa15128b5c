/**
 * @file solve.hpp
 * @brief The one entry point of the three methods, which never reports an extremal that is
 *        not a minimum as the optimum.
 *
 * Shooting converges to a solution of the state/costate boundary-value problem, and at far
 * initial states (x0 = (-3, 0, -1, 0) of the paper's problem: J = 138.14 against the
 * minimum's 18.56) that can be a saddle of J. Its Jacobi test (second_order.hpp) then gives
 * Status::NotAMinimum, and method "shooting" looks for the minimum: first shooting from the
 * collocation seed (bvp_collocation.hpp, from COLNEW's straight-line start, not from the LQ
 * guess), then the direct method, the hybrid, whose collocation minimises J. Each answer is
 * tested again, and the first that passes is reported (its message says what shooting found
 * first; from the hybrid, the result's method is "hybrid"); otherwise the status stays
 * NotAMinimum.
 */
#ifndef BALLBEAM_SOLVE_HPP
#define BALLBEAM_SOLVE_HPP

#include "ballbeam/collocation.hpp"
#include "ballbeam/problem.hpp"
#include "ballbeam/result.hpp"
#include "ballbeam/shooting.hpp"

namespace ballbeam {

/**
 * @brief Solve by `method`: collocation reads `collocation`, shooting `shooting` (and
 *        `collocation` for its search for the minimum), the hybrid both. `shooting`'s
 *        max_time, cancel and interrupted bound the whole call for shooting and the hybrid.
 * @throws InvalidArgument for invalid options, or limits that the method does not model.
 */
Result solve(const Problem& problem, Method method, const ShootingOptions& shooting,
             const CollocationOptions& collocation);

}  // namespace ballbeam

#endif  // BALLBEAM_SOLVE_HPP
