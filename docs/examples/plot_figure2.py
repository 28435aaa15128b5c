"""
The paper's Figure 2
====================

Palmer & Feng (1999) solve their ball-and-beam problem with COLNEW and plot the ball's
position and velocity, the beam's angle and the control against time (their Figure 2). Here
the same problem is solved by multiple shooting (the default method), its initial
state/costate vector is checked against the paper's, and the figure is drawn again.
"""

import numpy as np

import ballbeam_cpp as bb
from ballbeam_cpp.plot import plot_solution

# %%
# The paper's problem is the default: T = 6 s, x0 = (2, 0, 0, 0), xf = 0, Q = 1, R = 1.
problem = bb.Problem()
solution = bb.solve(problem, tol=1e-12)
print(solution.status.value, "-", solution.message)

# %%
# The paper's z(0), printed to 13 significant digits, against ours:
paper_z0 = np.array([2, 0, 0, 0, 8.525772371443, 6.960732795714, -22.53455679375, -4.002366083995])
print("z(0) =", np.array2string(solution.z0, precision=12, max_line_width=80))
print(f"largest difference from the paper's z(0): {np.max(np.abs(solution.z0 - paper_z0)):.1e}")
print(f"J* = {solution.cost:.11f} (paper: 8.36495000092)")

# %%
# Two checks that do not depend on how the solution was computed: the Hamiltonian is constant
# along the optimal trajectory, and the boundary conditions hold.
print(f"Hamiltonian spread {solution.hamiltonian_spread:.1e}")
print(f"boundary residual  {solution.boundary_residual:.1e}")

# %%
# The figure: four panels against time, as in the paper.
plot_solution(solution, "figure2.png")
