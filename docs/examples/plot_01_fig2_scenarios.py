"""
The four Fig 2 scenarios
========================

The paper's Fig 2: agents 1-3 in cyclic pursuit, agent 4 pursuing agent 1, from seeded
generic random starts. Depending on the bearing angles the collective moves in a line,
circles, spirals out while keeping its shape, or circles while agent 4 oscillates on a
periodic orbit. `cbopt.classify` names each outcome from the scale-free shape.
"""

import matplotlib.pyplot as plt
import numpy as np

import cbopt
from cbopt.plotting import plot_trajectory

PI = np.pi
SCENARIOS = {
    "2a": [PI / 3, 4 * PI / 3, PI / 3, PI / 6],
    "2b": [PI / 3, PI / 4, 5 * PI / 12, PI / 6],
    "2c": [2 * PI / 3, 2 * PI / 3, 2 * PI / 3, 2 * PI / 5],
    "2d": [PI / 3, 7 * PI / 12, PI / 12, PI / 2],
}

runs = {}
for name, alpha in SCENARIOS.items():
    system = cbopt.cb_system("1>2,2>3,3>1,4>1", alpha)
    traj = cbopt.simulate(system, cbopt.random_state(system.graph, seed=0), np.linspace(0, 60, 601))
    runs[name] = (traj, cbopt.classify(traj))
    print(f"Fig {name}: {runs[name][1].kind}: {runs[name][1].message}")

# %%
# The last 30 time units of each run (open circles: where the tail starts).
fig, axes = plt.subplots(2, 2, figsize=(9, 8.5))
for ax, (name, (traj, outcome)) in zip(axes.flat, runs.items(), strict=True):
    plot_trajectory(traj, ax, title=f"Fig {name}: {outcome.kind}", tail=30.0, legend=name == "2a")
fig.tight_layout()
