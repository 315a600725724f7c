"""
Joining and losing agents
=========================

A schedule of events changes the collective mid-run: agent 5 joins at t = 30 pursuing
agent 4, and agent 4 is lost at t = 60; its pursuer takes over its target
(``retarget="target"``), so agent 5 now pursues agent 1 and, with the same bearing
angle, moves onto the station agent 4 held, 60 degrees behind agent 1. Between events
the collective is an ordinary system simulated with `cbopt.simulate`. The cycle never
notices: a branch agent can join or leave a circling collective without disturbing it.
"""

import matplotlib.pyplot as plt
import numpy as np

import cbopt
from cbopt.equilibria import circling
from cbopt.schedule import Join, Loss, simulate_schedule

PI = np.pi
system = cbopt.cb_system("1>2,2>3,3>1,4>1", [PI / 3, PI / 4, 5 * PI / 12, PI / 6])
events = [Join(30.0, 5, 4, alpha=PI / 6), Loss(60.0, 4, retarget="target")]
run = simulate_schedule(
    system, cbopt.manifold_state(system, seed=1), np.linspace(0, 120, 1201), events
)
print(run.status, run.message)
for seg in run.segments:
    print(f"t = {seg.time[0]:5.1f} .. {seg.time[-1]:5.1f}: {seg.system.graph.to_string()}")
final = run.final
print("after the loss:", cbopt.classify(final).kind)
station = circling(final.system).stations[5]
print(f"agent 5's station: {np.degrees(station.lag):.1f} deg behind agent {station.pursues}")

# %%
# Left: the paths from t = 20. Right: each branch agent's distance to agent 1 relative
# to the reference arc 1 -> 2, against the station value sin(pi/6)/sin(pi/3).
paths = {label: run.path(label) for label in (1, 2, 3, 4, 5)}
t1, p1 = paths[1]
_, p2 = paths[2]
fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.5))
for label, (t, path) in paths.items():
    keep = t >= 20.0
    ax.plot(path[keep, 0], path[keep, 1], lw=1, label=f"agent {label}")
    ax.plot(*path[-1, :2], "o", color=ax.lines[-1].get_color())
    if label in (4, 5):
        at = np.searchsorted(t1, t)
        ratio = np.linalg.norm(path[:, :2] - p1[at, :2], axis=1) / np.linalg.norm(
            p2[at, :2] - p1[at, :2], axis=1
        )
        bx.plot(t, ratio, label=f"agent {label}")
bx.axhline(np.sin(PI / 6) / np.sin(PI / 3), ls=":", color="0.4", label="station")
ax.set_aspect("equal")
ax.legend(fontsize=8)
ax.set_title("paths, t = 20..120")
bx.set_xlabel("t")
bx.set_ylabel("rho to agent 1 / rho_12")
bx.legend(fontsize=8)
fig.tight_layout()
