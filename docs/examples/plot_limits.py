"""
Limits on the control and the beam angle
========================================

The paper's problem asks the beam to tilt to about 0.14 rad and accelerate at up to 2 rad/s².
A real beam has limits. Collocation models them as bounds on its unknowns; here the control is
limited to ``|u| <= 1`` and the angle to ``|theta| <= 0.1``, and the limited optimum is
compared with the unlimited one.
"""

import numpy as np

import ballbeam_cpp as bb
from ballbeam_cpp.plot import plot_solution

# %%
# The unlimited optimum, by shooting, and its peaks:
free = bb.solve(bb.Problem())
print(
    f"unlimited: J* = {free.cost:.6f}, max|u| = {np.max(np.abs(free.u)):.3f}, "
    f"max|theta| = {np.max(np.abs(free.x[2])):.3f}"
)

# %%
# With the limits, by collocation (shooting and the hybrid refuse a problem with limits):
limited_problem = bb.Problem(umax=1.0, theta_max=0.1)
limited = bb.solve(limited_problem, method="collocation", mesh_tol=1e-8)
print(limited.status.value, "-", limited.message)
print(
    f"limited:   J* = {limited.cost:.6f}, max|u| = {np.max(np.abs(limited.u)):.3f}, "
    f"max|theta| = {np.max(np.abs(limited.x[2])):.3f}, on {limited.intervals} intervals"
)
print(f"the limits cost {100 * (limited.cost / free.cost - 1):.2f}% more")

# %%
# The limited optimum rides its bounds (dotted lines):
plot_solution(limited, "limits.png")
