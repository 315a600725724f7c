"""
A linearisation analysed with python-control
=============================================

`cbopt.linear.linearize` turns an equilibrium into a state-space model in rescaled
time: exact CasADi Jacobians of the pure-shape dynamics, the cycle in similarity
coordinates, each branch agent in its own ``(theta, rho_tilde)``, and the branch agents'
bearing angles as inputs. The result is an ordinary `control.StateSpace`, so the whole
python-control toolbox applies. Here: Fig 2b's circling equilibrium with agent 4's
:math:`\\alpha_4` as the input.
"""

import control as ct
import matplotlib.pyplot as plt
import numpy as np

import cbopt
from cbopt.equilibria import circling
from cbopt.linear import controllability, linearize

PI = np.pi
system = cbopt.cb_system("1>2,2>3,3>1,4>1", [PI / 3, PI / 4, 5 * PI / 12, PI / 6])
lin = linearize(circling(system))
sys = lin.to_statespace()  # rescaled time tau; to_statespace("t", rho_ref=...) for real time
print(sys)

# %%
# Poles, damping and controllability. The spectrum is the union of the cycle block's
# and agent 4's own block (the Jacobian is block lower-triangular); agent 4's block is
# controllable from its own bearing angle although the cycle is not.
wn, zeta, poles = ct.damp(sys, doprint=False)
for p, w, z in zip(poles, wn, zeta, strict=True):
    print(f"pole {p.real:+.4f}{p.imag:+.4f}j   wn {w:.4f}   zeta {z:.4f}")
ctrb = controllability(lin)
print(f"whole model controllable: {ctrb.controllable} (rank {ctrb.rank} of {ctrb.n_states})")
print(f"agent 4's own block: {ctrb.agents[4]}")

# %%
# The step response of agent 4's station error to a 1-rad step in alpha_4, from
# python-control, against the exact DC gain ``-C A^-1 B``.
t = np.linspace(0, 12, 400)
resp = ct.step_response(sys, t)
dc = ct.dcgain(sys)
fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
for k, name in enumerate(lin.outputs):
    axes[0].plot(resp.time, resp.outputs[k, 0, :], label=name)
    axes[0].axhline(dc[k, 0], ls=":", color="0.5")
axes[0].set_xlabel("tau")
axes[0].set_title("step in alpha[4]")
axes[0].legend()
axes[1].plot(poles.real, poles.imag, "x", ms=9, mew=2)
axes[1].axvline(0, color="0.7", lw=0.8)
axes[1].set_xlabel("Re (1/tau)")
axes[1].set_ylabel("Im")
axes[1].set_title("poles")
fig.tight_layout()
