"""
Placing an agent, and its eigenvalues
=====================================

A new agent should sit 200 degrees behind agent 1 on Fig 2b's circling cycle. Pursuing
agent 1 it would need :math:`\\alpha = 100^\\circ`, and a branch agent on a circling cycle
is stable only if :math:`\\cos\\alpha > 0`. `cbopt.placement.place_agent` solves one NLP
per candidate parent with a Routh-Hurwitz margin constraint and picks the best.
"""

import matplotlib.pyplot as plt
import numpy as np

import cbopt
from cbopt.equilibria import circling
from cbopt.placement import place_agent
from cbopt.plotting import plot_eigenvalue_plane
from cbopt.stability import stability

PI = np.pi
cycle_alpha = [PI / 3, PI / 4, 5 * PI / 12]
system = cbopt.cb_system("1>2,2>3,3>1", cycle_alpha)
placed = place_agent(system, 4, np.radians(200.0))
print(placed.message)
print("parent  exact alpha  its margin | NLP alpha  lag error  margin")
for c in placed.candidates:
    print(
        f"{c.parent!s:>6}  {np.degrees(c.exact_alpha):7.2f} deg  {c.exact_margin:+10.3f} |"
        f" {np.degrees(c.alpha):5.1f} deg  {np.degrees(c.lag_error):5.1f} deg  {c.margin:+.3f}"
    )

# %%
# The two ways of holding the station, compared: via agent 1 (alpha = 100 deg) and via
# the parent cbopt chose. Each eigenvalue plane shows the whole spectrum in tau; agent
# 4's own pair decides.
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
for ax, (parent, alpha) in zip(
    axes, [(1, np.radians(100.0)), (placed.pursues, placed.alpha)], strict=True
):
    s = cbopt.cb_system(f"1>2,2>3,3>1,4>{parent}", [*cycle_alpha, alpha])
    rep = stability(circling(s))
    plot_eigenvalue_plane(rep, ax)
    ax.set_title(f"4 pursues {parent}, alpha {np.degrees(alpha):.0f} deg: {rep.verdict}")
    print(f"via {parent}: agent 4 margin {rep.agents[4].margin:+.4f}, verdict {rep.verdict}")
fig.tight_layout()
