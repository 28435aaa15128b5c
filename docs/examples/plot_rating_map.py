"""
Where a controller works: a rating map
======================================

A rating map rates controllers against the optimum over a region of initial states: at each
point of a grid of ball positions ``x0_1`` and beam angles ``x0_3`` it solves the optimum (as a
sweep does, warm-started) and runs each controller, designed for that point's problem, in
closed loop. Here LQR, the controllers of the literature and an aggressive hand-tuned gain,
over a small grid (13 x 7 points); the command line draws the same figure on any grid:
``ballbeam-cpp compare --vary x0_1=-3:3:25 --vary x0_3=-0.3:0.3:13 --controller lqr
--controller hauser --controller cascade-pd --output map.parquet --plot map.png``.
"""

import numpy as np

import ballbeam_cpp as bb
from ballbeam_cpp import controllers
from ballbeam_cpp.plot import plot_rating_map

# %%
# ``controllers.lqr``, ``hauser`` and ``cascade_pd`` are factories: the map calls them with
# each point's problem. The fixed gain is the same controller everywhere.
vary = {"x0_1": np.linspace(-3.0, 3.0, 13), "x0_3": np.linspace(-0.3, 0.3, 7)}
designs = {
    "lqr": controllers.lqr,
    "hauser": controllers.hauser,
    "cascade-pd": controllers.cascade_pd,
    "aggressive": controllers.linear((-5.0, -8.0, 20.0, 5.0)),
}
table = bb.rate_controllers(None, designs, vary, progress=False)
print(table)

# %%
# The heat maps share one logarithmic colour scale; a grey, crossed cell is a point from
# which the controller diverged.
plot_rating_map(table, "rating_map.png")
