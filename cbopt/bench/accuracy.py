"""What a tolerance buys: end-state error and E drift against a tight reference.

A convergence study of `cbopt.simulate.simulate` (CVODES) and, at the same
nominal tolerances, scipy's DOP853 with the numpy RHS of `cbopt.bench.rhs`,
on representative runs:

``fig2b_circling``
    The paper's Fig 2b system (``1>2,2>3,3>1,4>1``) from a perturbed start on
    the CB manifold, settling onto its circling equilibrium (t = 0..100).
``fig2d_periodic``
    Fig 2d: the cycle circles and agent 4 (alpha_4 = pi/2) moves on a periodic
    orbit whose ``E = rho_tilde (1 + sin theta) - rho_tilde^2 sin alpha_1`` is
    conserved (t = 0..200, about 35 libration periods).
``cycle_1000``
    A 1000-agent circling polygon (alpha_i = pi/n, perturbed, t = 0..5; CVODES
    takes BDF there, see `cbopt.simulate.simulate`).

The reference is DOP853 at rtol 1e-13, atol 1e-15. The end-state error is the
largest position error over the reference arc's final length, or the largest
heading error (rad), whichever is larger; the E drift is ``max |E(t) - E(0)|``
over the output times. Each row is one run at ``atol = rtol / 100`` (the pair
of cbopt's defaults, 1e-8 and 1e-10). Run ``python -m cbopt.bench.accuracy
--out FILE``.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..angles import wrap
from ..equilibria import circling
from ..graph import cycle
from ..initial import manifold_state, state_from_shape
from ..simulate import simulate
from ..system import CBSystem, cb_system
from .rhs import numpy_rhs
from .simulation import circling_state

__all__ = [
    "CASES",
    "RTOLS",
    "AccuracyRow",
    "accuracy_markdown",
    "accuracy_rows",
    "main",
    "write_accuracy",
]

RTOLS = (1e-6, 1e-8, 1e-10, 1e-12)
"""Nominal relative tolerances studied (atol = rtol / 100)."""
REFERENCE_RTOL, REFERENCE_ATOL = 1e-13, 1e-15
CASES = ("fig2b_circling", "fig2d_periodic", "cycle_1000")
PI = math.pi


@dataclass(frozen=True)
class AccuracyRow:
    """One run of the study.

    Attributes
    ----------
    case : str
        One of `CASES`.
    method : str
        ``"cbopt cvodes (adams)"``, ``"cbopt cvodes (bdf)"`` or ``"scipy DOP853"``.
    rtol, atol : float
        Nominal tolerances of the run.
    end_error : float
        End-state error against the reference (module docstring; scale-free).
    e_drift : float
        ``max |E(t) - E(0)|`` (``fig2d_periodic`` only, else NaN).
    seconds : float
        Wall time of the run (cbopt warm: its integrator is built beforehand).
    """

    case: str
    method: str
    rtol: float
    atol: float
    end_error: float
    e_drift: float
    seconds: float


@dataclass(frozen=True)
class _Case:
    system: CBSystem
    x0: np.ndarray
    t: np.ndarray
    periodic: bool


def _case(name: str, quick: bool) -> _Case:
    """System, start and output times of a named case (`quick`: shorter runs)."""
    if name == "fig2b_circling":
        s = cb_system("1>2,2>3,3>1,4>1", (PI / 3, PI / 4, 5 * PI / 12, PI / 6))
        t_end = 20.0 if quick else 100.0
        return _Case(s, manifold_state(s, seed=0), np.linspace(0, t_end, 201), False)
    if name == "fig2d_periodic":
        s = cb_system("1>2,2>3,3>1,4>1", (PI / 3, 7 * PI / 12, PI / 12, PI / 2))
        eq = circling(s)
        theta = np.array([*eq.theta[:3], PI / 2 + 0.6])  # a libration around the centre
        rho = np.array([*eq.rho_tilde[:3], 1.0 / math.sin(PI / 3)])
        t = np.linspace(0, 10.0, 201) if quick else np.linspace(0, 200.0, 4001)
        return _Case(s, state_from_shape(s, theta, rho), t, True)
    if name == "cycle_1000":
        n = 200 if quick else 1000
        s = CBSystem(cycle(n), (PI / n,) * n, (1.0,) * n)
        return _Case(s, circling_state(s, 0.05, seed=0), np.linspace(0, 5.0, 51), False)
    raise ValueError(f"unknown case {name!r}; choose one of {', '.join(CASES)}")


def _scipy(case: _Case, rtol: float, atol: float) -> np.ndarray:
    """States (K, n, 3) of a DOP853 run with the numpy RHS."""
    from scipy.integrate import solve_ivp  # dev dependency, only needed here

    s = case.system
    alpha, mu = np.asarray(s.alpha), np.asarray(s.mu)
    targets = np.asarray(s.graph.targets)
    sol = solve_ivp(
        lambda _t, y: numpy_rhs(y, alpha, mu, targets),
        (case.t[0], case.t[-1]),
        case.x0,
        method="DOP853",
        t_eval=case.t,
        rtol=rtol,
        atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"DOP853 failed at rtol {rtol:g}: {sol.message}")
    return sol.y.T.reshape(len(case.t), s.n, 3)


def _end_error(states: np.ndarray, ref: np.ndarray) -> float:
    """Largest position error over the reference arc's length, or heading error (rad)."""
    last, good = states[-1], ref[-1]
    tgt0 = 1  # every case's reference arc is agent 1 -> agent 2 (index 0 -> 1)
    scale = float(np.hypot(*(good[tgt0, :2] - good[0, :2])))
    pos = float(np.max(np.abs(last[:, :2] - good[:, :2]))) / scale
    head = float(np.max(np.abs(wrap(last[:, 2] - good[:, 2]))))
    return max(pos, head)


def _e_drift(states: np.ndarray, system: CBSystem) -> float:
    """max |E(t) - E(0)| of agent 4's arc (Fig 2d), from the states (numpy)."""
    targets = np.asarray(system.graph.targets)
    d = states[:, targets, :2] - states[:, :, :2]
    rho = np.hypot(d[..., 0], d[..., 1])
    los = np.arctan2(d[..., 1], d[..., 0])
    theta = los[:, 3] + PI - states[:, targets[3], 2]
    rt = rho[:, 3] / rho[:, 0]
    energy = rt * (1 + np.sin(theta)) - rt**2 * math.sin(system.alpha[0])
    return float(np.max(np.abs(energy - energy[0])))


def accuracy_rows(
    cases: Sequence[str] = CASES, rtols: Sequence[float] = RTOLS, quick: bool = False
) -> tuple[AccuracyRow, ...]:
    """Run the study: for each case, each rtol, cbopt and DOP853 against the reference.

    Parameters
    ----------
    cases : sequence of str
        Names from `CASES`.
    rtols : sequence of float
        Nominal relative tolerances (atol = rtol / 100).
    quick : bool
        Shorter runs and a 200-agent cycle (for tests).

    Returns
    -------
    tuple of AccuracyRow
    """
    rows = []
    for name in cases:
        case = _case(name, quick)
        ref = _scipy(case, REFERENCE_RTOL, REFERENCE_ATOL)
        for rtol in rtols:
            atol = rtol / 100.0
            simulate(case.system, case.x0, case.t[:2], rtol=rtol, atol=atol)  # warm
            tic = time.perf_counter()
            traj = simulate(case.system, case.x0, case.t, rtol=rtol, atol=atol)
            sec = time.perf_counter() - tic
            if traj.status != "success":
                raise RuntimeError(f"{name}: cbopt run at rtol {rtol:g}: {traj.message}")
            runs = [(f"cbopt cvodes ({traj.stats['multistep']})", np.asarray(traj.states), sec)]
            tic = time.perf_counter()
            states = _scipy(case, rtol, atol)
            runs.append(("scipy DOP853", states, time.perf_counter() - tic))
            for method, xs, seconds in runs:
                drift = _e_drift(xs, case.system) if case.periodic else float("nan")
                rows.append(
                    AccuracyRow(name, method, rtol, atol, _end_error(xs, ref), drift, seconds)
                )
    return tuple(rows)


def accuracy_markdown(rows: Sequence[AccuracyRow]) -> str:
    """A Markdown table of the rows (one line per run, grouped by case)."""
    lines = [
        "| case | method | rtol | atol | end-state error | E drift | time (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        drift = "-" if math.isnan(r.e_drift) else f"{r.e_drift:.1e}"
        lines.append(
            f"| {r.case} | {r.method} | {r.rtol:.0e} | {r.atol:.0e} | {r.end_error:.1e} | "
            f"{drift} | {r.seconds:.3f} |"
        )
    return "\n".join(lines) + "\n"


def write_accuracy(path: Path | str, rows: Sequence[AccuracyRow]) -> Path:
    """Write the study's Markdown (what it measures, then the table) to `path`."""
    path = Path(path)
    head = [
        "# What a tolerance buys",
        "",
        "End-state error (largest position error over the reference arc's final length, "
        "or heading error in rad) and drift of the conserved E (Fig 2d's periodic branch "
        f"orbit) against DOP853 at rtol {REFERENCE_RTOL:g}, atol {REFERENCE_ATOL:g}; "
        "atol = rtol / 100 in every run. Written by `python -m cbopt.bench.accuracy`.",
        "",
        "",
    ]
    path.write_text("\n".join(head) + accuracy_markdown(rows))
    return path


def main(argv: Sequence[str] | None = None) -> Path:
    """``python -m cbopt.bench.accuracy --out FILE [--quick]``."""
    p = argparse.ArgumentParser(prog="python -m cbopt.bench.accuracy", description=__doc__)
    p.add_argument("--out", required=True, help="Markdown file to write")
    p.add_argument("--quick", action="store_true", help="shorter runs (a smoke test)")
    args = p.parse_args(argv)
    return write_accuracy(args.out, accuracy_rows(quick=args.quick))


if __name__ == "__main__":
    print(main())
