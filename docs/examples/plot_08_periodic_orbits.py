"""
Periodic orbits of a half-pi branch
===================================

A branch agent with :math:`\\alpha_b = \\pi/2` on a circling cycle moves on closed
orbits of :math:`(\\theta, \\tilde\\rho)` that conserve
:math:`E = \\tilde\\rho(1 + \\sin\\theta) - \\tilde\\rho^2\\sin\\alpha_1`: librations around
the centre :math:`(\\pi/2, 1/\\sin\\alpha_1)` for :math:`0 < E < 1/\\sin\\alpha_1`, rotations
for :math:`E < 0`, and the colliding orbit :math:`E = 0` between them.
"""

import matplotlib.pyplot as plt
import numpy as np

import cbopt
from cbopt.periodic import centre, conserved_quantity, orbit_through, phase_portrait
from cbopt.plotting import plot_phase_portrait

PI = np.pi
system = cbopt.cb_system("1>2,2>1,3>1", [PI / 3, 2 * PI / 3, PI / 2])
c = centre(PI / 3)
print(f"centre ({c.theta:.4f}, {c.rho_tilde:.4f}), E_c = {c.energy:.4f}")
print(f"its eigenvalues {c.eigenvalues} = +-j sqrt(2) sin(alpha_1)")
for theta0, rho0 in [(PI / 2, 0.8), (PI / 2, 0.3), (0.4, (1 + np.sin(0.4)) / np.sin(PI / 3))]:
    o = orbit_through(system, 3, theta0, rho0)
    e = conserved_quantity(theta0, rho0, PI / 3)
    print(f"start ({theta0:.3f}, {rho0:.3f}): E = {e:+.4f}, {o.kind}, period {o.period_tau:.4f}")

# %%
portrait = phase_portrait(system, 3, rho_range=(0.05, 2.5), orbits=6)
fig, ax = plt.subplots(figsize=(6.5, 4.8))
plot_phase_portrait(portrait, ax, title="alpha_1 = pi/3: librations, rotations")
fig.tight_layout()
