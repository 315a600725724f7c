"""
Continuation in one bearing angle
=================================

`cbopt.continuation.sweep_alpha` follows an equilibrium and its exact-Jacobian spectrum
as one agent's alpha sweeps, and locates where the largest real part crosses zero and
where the equilibrium stops existing. For Fig 2b's agent 4 on the circling cycle:
stable for :math:`\\cos\\alpha_4 > 0`, the birth of the periodic orbits at
:math:`\\alpha_4 = \\pi/2`, and no station once :math:`\\sin\\alpha_4` changes sign.
"""

import matplotlib.pyplot as plt
import numpy as np

import cbopt
from cbopt.continuation import sweep_alpha
from cbopt.plotting import plot_alpha_locus

PI = np.pi
system = cbopt.cb_system("1>2,2>3,3>1,4>1", [PI / 3, PI / 4, 5 * PI / 12, PI / 6])
locus = sweep_alpha(system, 4, np.linspace(-PI, PI, 181))
for event in locus.events:
    print(f"{event.kind:>18} at alpha_4 = {event.alpha:+.6f}: {event.description}")

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
plot_alpha_locus(locus, tuple(axes), current=PI / 6)
fig.tight_layout()
