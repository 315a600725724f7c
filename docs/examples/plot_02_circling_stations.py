"""
Stations on a circling equilibrium
==================================

On a circling equilibrium every agent, branch agents included, lies on one circle, and
each trails the agent it pursues by the central angle :math:`2|\\alpha_i|` in the
direction of motion (its *lag*). Here Fig 2b's cycle gets two branch agents and a chain;
the lags add along the chain.
"""

import matplotlib.pyplot as plt
import numpy as np

import cbopt
from cbopt.equilibria import circling

PI = np.pi
system = cbopt.cb_system(
    "1>2,2>3,3>1,4>1,5>4,6>2", [PI / 3, PI / 4, 5 * PI / 12, PI / 6, 0.4 * PI, PI / 8]
)
eq = circling(system)
print(f"exists: {eq.exists}, winding k = {eq.k}, radius {eq.details['radius_tilde']:.4f} rho_ref")
for label, st in eq.stations.items():
    print(
        f"agent {label} -> {st.pursues}: lag {np.degrees(st.lag):6.1f} deg behind its target, "
        f"{np.degrees(st.lag_ref):6.1f} deg behind agent 1 (tier {st.tier})"
    )

# %%
# The positions of the equilibrium state, with the circle through them.
x = eq.full_state().reshape(-1, 3)
radius = eq.details["radius_tilde"]  # rho_ref = 1 in eq.full_state()
fig, ax = plt.subplots(figsize=(5.5, 5.5))
for i, label in enumerate(system.graph.labels):
    j = system.graph.targets[i]
    ax.annotate("", xy=x[j, :2], xytext=x[i, :2], arrowprops={"arrowstyle": "->", "color": "0.6"})
    ax.plot(*x[i, :2], "o", ms=9)
    ax.annotate(str(label), x[i, :2], textcoords="offset points", xytext=(6, 6))
    ax.quiver(*x[i, :2], np.cos(x[i, 2]), np.sin(x[i, 2]), scale=12, width=0.004)
# the centre is radius away from agent 1, to the left of its heading (ccw circling)
c = x[0, :2] + radius * np.array([-np.sin(x[0, 2]), np.cos(x[0, 2])])
ax.add_patch(plt.Circle(c, radius, fill=False, ls="--", color="0.4"))
ax.set_aspect("equal")
ax.set_title("circling equilibrium: stations and headings")
