"""
Rating controllers against the optimum
======================================

The optimum is a benchmark: any controller's closed-loop cost can be divided by ``J*``. Here an
infinite-horizon LQR, a finite-horizon time-varying LQR, and a receding-horizon optimal
feedback (re-solving from the current state every 0.5 s) run on the nonlinear model and are
rated.
"""

import ballbeam_cpp as bb
from ballbeam_cpp import controllers
from ballbeam_cpp.plot import plot_comparison

problem = bb.Problem()
report = bb.compare(
    problem,
    {
        "lqr": controllers.lqr(problem),
        "tvlqr": controllers.tvlqr(problem),
        "optimal feedback": controllers.optimal_feedback(period=0.5),
    },
)

# %%
# ``J/J*`` is 1 for the optimum; above 1 is the price of the controller.
print(f"J* = {report.optimal_cost:.9f}")
for run in report.runs:
    print(
        f"{run.name:17} J = {run.cost:.6f}  J/J* = {run.ratio:.6f}  "
        f"|x(T) - xf| = {run.terminal_error:.1e}  max|u| = {run.peak_u:.3f}"
    )

# %%
# The runs over the optimum (black):
plot_comparison(report.optimum, report.runs, "compare.png")
