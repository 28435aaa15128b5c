"""
A value function over initial states
====================================

A sweep solves the paper's problem from a grid of initial ball positions ``x0_1`` and beam
angles ``x0_3``, with warm starts along the grid, and draws the optimal cost ``J*`` as a heat
map. The grid here is small (9 x 5 points); the command line runs the same sweep on any grid:
``ballbeam-cpp sweep --vary x0_1=-4:4:81 --vary x0_3=-0.4:0.4:41 --output sweep.csv --plot
sweep.png``.
"""

import tempfile
from pathlib import Path

import numpy as np

import ballbeam_cpp as bb
from ballbeam_cpp.plot import plot_sweep

# %%
# The sweep writes its table as the chunks finish (here to a temporary CSV file).
r = np.linspace(-4.0, 4.0, 9)
theta = np.linspace(-0.4, 0.4, 5)
with tempfile.TemporaryDirectory() as folder:
    result = bb.run_sweep(
        bb.Problem(), {"x0_1": r, "x0_3": theta}, Path(folder) / "sweep.csv", progress=False
    )
print(f"{len(result)} points, {result.failed} failed")

# %%
# The value function's gradient is the initial costate, dJ*/dx0 = lambda(0): central
# differences of J* along x0_1 match lambda1(0) to the difference formula's O(h^2).
cost = result["cost"].reshape(r.size, theta.size)
lambda1 = result["z0_5"].reshape(r.size, theta.size)
difference = (cost[2:, :] - cost[:-2, :]) / (r[2] - r[0])
gap = np.max(np.abs(difference - lambda1[1:-1]))
print(
    f"largest |dJ*/dx0_1 - lambda1(0)| on the grid: {gap:.2f} (|lambda1(0)| up to "
    f"{np.max(np.abs(lambda1)):.0f}, spacing {r[1] - r[0]:g})"
)

# %%
# The heat map (a failed point would be grey):
plot_sweep(result, "sweep.png")
