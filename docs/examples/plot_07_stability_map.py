"""
Prop 4.1 over a million points
==============================

Prop 4.1: on the graph 1>2, 2>1, 3>1 the pure-shape equilibrium is stable iff
:math:`2\\cos(\\alpha_1 + \\alpha_2 - \\alpha_3) + \\cos\\alpha_3 < 0`. `cbopt.stability_map`
evaluates agent 3's eigenvalues from the exact AD Jacobian of its branch block over large
grids with a compiled kernel; here a 1000 x 1000 grid of
:math:`(\\alpha_1 + \\alpha_2, \\alpha_3)` at :math:`\\alpha_1 - \\alpha_2 = \\pi/6`, checked
against the closed form.
"""

import matplotlib.pyplot as plt
import numpy as np

from cbopt.stability_map import VERDICTS, stability_map

s = np.linspace(0.0, 2 * np.pi, 1000)[:, None]  # alpha_1 + alpha_2
a3 = np.linspace(-np.pi, np.pi, 1000)[None, :]  # the branch agent's alpha
m = stability_map(s, a3, alpha_diff=np.pi / 6)
print(m.counts)

closed = 2 * np.cos(s - a3) + np.cos(a3)
exists = m.verdict != VERDICTS.index("absent")
clear = exists & (np.abs(closed) > 1e-6)
agree = np.mean((m.real[0][clear] < 0) == (closed[clear] < 0))
print(f"sign of the largest real part agrees with the closed form at {agree:.2%} of the points")

# %%
fig, ax = plt.subplots(figsize=(6.5, 4.8))
largest = np.where(exists, m.real[0], np.nan)
im = ax.pcolormesh(s.ravel(), a3.ravel(), largest.T, cmap="RdBu_r", vmin=-3, vmax=3)
ax.contour(s.ravel(), a3.ravel(), closed.T, [0.0], colors="k", linewidths=1.2)
fig.colorbar(im, ax=ax, label="largest real part (1/tau)")
ax.set_xlabel("alpha1 + alpha2 (rad)")
ax.set_ylabel("alpha3 (rad)")
ax.set_title("agent 3's eigenvalues; white: no station; black: Prop 4.1 boundary")
fig.tight_layout()
