"""Simulation of the full CB pursuit model with CasADi integrators.

The full state follows the layout of `cbopt.models` (agent i at ``x[3i:3i+3]``
= position x, position y, heading; world frame). Time is real time ``t`` with
unit speed, so lengths and times share one unit.

Collisions
----------
An arc's length changes no faster than 2 (``|rho'| = |cos kappa + cos theta| <=
2``). Between two output samples ``t_k, t_k+1`` an arc therefore stays above
``rho_k - 2 (t_k+1 - t_k)`` (only the interval's start is trusted: a state
computed past an undetected collision is no solution; see `cbopt.sampling`).
The output is oversampled so that this bound usually clears the collision
distance ``d_c`` on the first pass, which has a budget of `SCREEN_STEPS` CVODES
steps per sample (a run into a collision fails fast instead of grinding at the
1/rho singularity). A sample the bound does not vouch for is vouched for by the
second-order bound when its interval is shorter than the longest provably safe
step from its start (`cbopt.sampling.safe_steps`; long for slow approaches, such
as a pursuer tail-chasing its target just above ``d_c``); otherwise it is
re-sampled finely in one call; if that does not vouch for it either, it is
re-integrated in such provably safe steps, with the full ``max_num_steps``. A
step that ends below ``d_c`` brackets the crossing, which is bisected. The run
stops at the first time an arc's length reaches ``d_c`` (to 1e-12 in time) and
reports status ``collision`` with the time and the two agents; no NaN is ever
returned.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ._integrators import call_integrator as call_integrator
from ._integrators import integrator_for as integrator_for
from ._limits import check_memory, run_bytes
from ._method import BDF_MIN_AGENTS as BDF_MIN_AGENTS
from ._method import METHODS as METHODS
from ._method import MULTISTEP as MULTISTEP
from ._method import RK4_STABILITY as RK4_STABILITY
from ._method import RTOL_RANGE as RTOL_RANGE
from ._method import STIFF_LIMIT as STIFF_LIMIT
from ._method import IntegratorMethod as IntegratorMethod
from ._method import check_method as check_method
from ._method import method_from as method_from
from ._method import multistep_for as multistep_for
from ._run_result import check_inputs, make_trajectory
from .engines import resolve
from .errors import SimulationError
from .models import GraphStructure, shape_numeric
from .rhs import fast_dynamics, hoisted_parameters, min_arc_squared
from .robot import RobotModel
from .sampling import (
    CHEAP_SUB,
    CHEAP_VALUES,
    OUTPUT_BUDGET,
    KeptSamples,
    arc_lengths,
    refine_grid,
    safe_steps,
    subdivision,
    vouched,
)
from .system import CBSystem
from .trajectory import Collision as Collision
from .trajectory import Trajectory as Trajectory

__all__ = [
    "BDF_MIN_AGENTS",
    "METHODS",
    "MULTISTEP",
    "RK4_STABILITY",
    "RTOL_RANGE",
    "STIFF_LIMIT",
    "Collision",
    "IntegratorMethod",
    "Trajectory",
    "call_integrator",
    "check_method",
    "integrator_for",
    "method_from",
    "multistep_for",
    "simulate",
]

CACHED_VALUES = 4_000_000
"""Integrators with more output values than this are built for one call, not cached."""
RESAMPLE_MAX = 4096
"""Most samples an unsafe output sample is re-sampled into before the careful path."""
TIGHT_CHUNK = 100.0
"""A first-pass chunk lasts at most this many times the closest arc's gap to the
collision distance (but at least one output interval)."""
SCREEN_STEPS = 500
"""CVODES step budget per output sample of the oversampled first pass. Running
into a collision costs at most this many steps; a pass that needs more (a close
approach, or genuinely stiff) is redone by the careful path with the full
``max_num_steps``."""


# ------------------------------------------------------------------ simulate
def simulate(
    system: CBSystem,
    initial_state: Sequence[float] | np.ndarray,
    timepts: Sequence[float] | np.ndarray,
    *,
    method: str | IntegratorMethod = "cvodes",
    collision_distance: float = 1e-3,
    rtol: float | None = None,
    atol: float | None = None,
    max_num_steps: int | None = None,
    steps_per_interval: int | None = None,
    multistep: str | None = None,
    robot: RobotModel | None = None,
    engine: str = "cvodes",
) -> Trajectory:
    """Simulate the full CB pursuit model (paper eqs. 1, 6).

    Parameters
    ----------
    system : CBSystem
        Graph, bearing angles and gains.
    initial_state : array_like, shape (3n,) or (n, 3)
        Positions and headings at ``timepts[0]`` (see `cbopt.initial`).
    timepts : array_like, shape (K,)
        Increasing output times, real time.
    method : IntegratorMethod or {"cvodes", "rk"}
        How to integrate: an `IntegratorMethod`, or its name with the settings
        below as keywords (each defaults to `IntegratorMethod`'s). CVODES is
        adaptive (Adams by default); ``"rk"`` is fixed-step RK4 with
        `steps_per_interval` steps between output times. A request the method
        cannot integrate is refused up front (`check_method`): RK4 beyond its
        stability limit, CVODES on a problem too stiff to finish.
    collision_distance : float
        The run stops with status ``"collision"`` when any arc's length reaches
        this (same unit as positions).
    rtol, atol : float, optional
        CVODES tolerances, each in `RTOL_RANGE` (default 1e-8 and 1e-10).
    max_num_steps : int, optional
        CVODES step limit per output interval (default 200,000).
    steps_per_interval : int, optional
        RK4 steps between consecutive output times (default 20).
    multistep : {"auto", "adams", "bdf"}, optional
        CVODES's method family (default ``"auto"``: Adams below
        `BDF_MIN_AGENTS` agents and BDF from there on). Measured at rtol 1e-8,
        Adams needs 30 % fewer RHS evaluations than BDF on Fig 2b (n = 4) and
        is 30x more accurate, while on large formations its step is held back
        by the stability of its corrector (1971 vs 697 evaluations on a
        1000-agent polygon, at errors 4e-9 vs 3e-8).
    robot : RobotModel, optional
        Non-ideal agents (`cbopt.robot`): saturation, bearing noise, mismatch,
        delay, speeds; integrated segment by segment with CVODES
        (`cbopt.robot.run`). The applied turn rates are ``stats["turn_rates"]``.
    engine : {"cvodes", "heyoka", "auto"}
        Which library integrates (`cbopt.engines`): CVODES with the collision
        screening and refinement described above, or heyoka's Taylor method
        (optional extra) with exact collision events, at tolerance ``1e-4
        rtol`` (`cbopt.engines.heyoka.heyoka_tol`; ``atol`` and `multistep`
        are CVODES's only) and a step limit of `max_num_steps` per output
        interval. ``"auto"``: heyoka when it is installed, the method is
        CVODES and the system is small, CVODES otherwise. ``stats["engine"]``
        says which ran.

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        On malformed inputs or options (also settings given both in an
        `IntegratorMethod` and as keywords), before anything is integrated;
        for ``engine="heyoka"`` without heyoka installed.
    TooLargeError
        When the samples asked for cannot fit in memory (the message gives the
        estimate, `cbopt._limits.run_bytes`), before anything is integrated,
        whichever engine would run.

    Examples
    --------
    >>> import numpy as np
    >>> from cbopt import cb_system, random_state
    >>> s = cb_system("1>2,2>1", alpha=[1.0, 2.0])
    >>> traj = simulate(s, random_state(s.graph, seed=0), np.linspace(0, 5, 11))
    >>> traj.status, traj.collision.agents, round(traj.collision.time, 3)
    ('collision', (1, 2), 1.218)
    >>> how = IntegratorMethod(rtol=1e-10, atol=1e-12)
    >>> simulate(s, random_state(s.graph, seed=0), [0.0, 1.0], method=how).success
    True
    """
    t, x0 = check_inputs(system, initial_state, timepts, collision_distance)
    what = f"{t.size} samples of {system.n} agents"
    check_memory(run_bytes(t.size, system.n), what, "ask for fewer output times")
    how = method_from(
        method,
        rtol=rtol,
        atol=atol,
        max_num_steps=max_num_steps,
        steps_per_interval=steps_per_interval,
        multistep=multistep,
    )
    how.check(system.mu, t)
    how = dataclasses.replace(
        how,
        rtol=float(how.rtol),
        atol=float(how.atol),
        max_num_steps=int(how.max_num_steps),
        steps_per_interval=int(how.steps_per_interval),
    ).for_agents(system.n)
    if robot is not None:
        from .robot.run import simulate_robot

        if engine == "heyoka":
            raise SimulationError(
                "non-ideal agents (robot=) are simulated with CVODES only: use "
                "engine='cvodes' or 'auto'"
            )

        return simulate_robot(system, x0, t, how, collision_distance, robot)
    if resolve(engine, system.n, how.name) == "heyoka":
        from .engines.heyoka import simulate_heyoka

        return simulate_heyoka(system, x0, t, how, float(collision_distance))
    runner = _Runner(system, how, collision_distance)
    xs, t_out, collided, failure = runner.run(x0, t)
    stats = _cvodes_stats(runner, how)
    return make_trajectory(system, t_out, xs, collided, failure, runner.d_c, stats)


class _Runner:
    """Integration with collision refinement for one system and method."""

    def __init__(self, system: CBSystem, how: IntegratorMethod, d_c: float) -> None:
        self.system = system
        self.structure = GraphStructure.of(system.graph)
        self.how = how
        # the screening pass may run into a collision, where CVODES would grind
        # through its whole step budget at the singular 1/rho before failing
        self.screen = dataclasses.replace(how, max_num_steps=min(how.max_num_steps, SCREEN_STEPS))
        self.d_c = d_c
        self.targets = np.asarray(system.graph.targets)
        self.p = hoisted_parameters(system.alpha, system.mu)
        self.alpha = np.asarray(system.alpha, dtype=float)
        self.mu = np.asarray(system.mu, dtype=float)
        self.refinements = 0
        self.resampled = 0
        self.second_order = 0

    def _call(
        self, x: np.ndarray, duration: float, grid: tuple[float, ...], out=None, screen=False
    ) -> np.ndarray:
        # an integrator keeps buffers the size of its whole output: cache only small ones
        make = integrator_for if len(grid) * x.size <= CACHED_VALUES else integrator_for.__wrapped__
        f = make(self.structure, "fast", self.screen if screen else self.how, grid)
        return call_integrator(f, x, np.append(self.p, duration), len(grid), out)

    def _rho_min(self, x: np.ndarray) -> tuple[float, int]:
        rho = arc_lengths(x.reshape(-1, 3), self.targets)
        i = int(np.argmin(rho))
        return float(rho[i]), i

    def run(self, x0: np.ndarray, t: np.ndarray, chunk: int = 128):
        """Integrate chunk by chunk (at most ``chunk`` output intervals each).

        Each chunk is oversampled for the arcs' current lengths (see `_chunk`), so
        a formation that tightens later in the run is checked at its own scale;
        chunks are shortened so the oversampled output fits `OUTPUT_BUDGET`.
        Returns the states at the user's times (cut at a collision).
        """
        if self.how.name == "rk":
            return self._fixed_steps(x0, t)
        kept = KeptSamples(x0, t)  # only the user's samples outlive a chunk
        k, n_values = 0, x0.size
        while k < len(t) - 1:
            ahead = t[k : min(k + chunk, len(t) - 1) + 1]
            rho_min = self._rho_min(kept.last)[0]
            # samples rho_min / 3 apart vouch by the first-order bound; half the safe
            # step apart by the second-order one (fewer when an arc hovers near d_c)
            dt = float(np.max(np.diff(ahead)))
            second = 2.0 * dt / max(float(self._safe_steps(kept.last[None])[0]), 1e-300)
            second = 1 << math.ceil(math.log2(min(max(second, 1.0), 2.0**20)))  # few grids
            sub = max(1, min(subdivision(ahead, rho_min), second))
            # small systems: oversample more while it is nearly free, so a formation
            # that tightens within the chunk is still vouched for without refinement
            cheap = CHEAP_VALUES // (n_values * (len(ahead) - 1))
            sub = max(sub, min(CHEAP_SUB, cheap))
            m = int(min(len(ahead) - 1, max(1, OUTPUT_BUDGET // (sub * n_values))))
            # close to d_c the first pass may run into a collision and on through the
            # stiffening 1/rho: keep its chunks short there, so little is thrown away
            near = int(np.searchsorted(ahead, ahead[0] + TIGHT_CHUNK * (rho_min - self.d_c)))
            m = max(1, min(m, near - 1))
            out, times, hit, failure = self._chunk(kept.last, t[k : k + m + 1], sub)
            kept.extend(out, times)
            if hit is not None or failure:
                return *kept.result(), hit, failure
            k += m
        return *kept.result(), None, None

    def _chunk(self, x0: np.ndarray, t: np.ndarray, sub: int):
        """Integrate on an oversampled grid, check it, refine unsafe intervals.

        Extra output points cost CVODES almost nothing (dense output), so each
        user interval is split into pieces of at most ``rho_min / 3`` so
        that the safety bound usually holds on the first pass; only intervals
        where it fails are re-integrated. Returns the states at ``t[1:]``.
        """
        fine = refine_grid(t, sub)
        grid = tuple(((fine[1:] - fine[0]) / (fine[-1] - fine[0])).tolist())
        try:
            xs = np.empty((len(fine), x0.size))
            xs[0] = x0
            self._call(x0, fine[-1] - fine[0], grid, xs[1:], screen=True)
            # a NaN anywhere reaches the positions of a later row, so checking
            # the arcs of every row but the last, and the whole last row, suffices
            rho2 = min_arc_squared(xs[:-1], self.structure)
            if np.isnan(rho2).any() or not np.all(np.isfinite(xs[-1])):
                raise RuntimeError("non-finite state")
        except RuntimeError:
            xs_c, ts_c, hit, failure = self._careful(x0, t)
            return xs_c[1:], ts_c[1:], hit, failure
        # one-sided: a state after an undetected collision is not a solution, so
        # only interval starts (valid by induction) may vouch for an interval:
        # unsafe where min rho_k - 2 dt_k <= d_c (compared squared, no sqrt)
        unsafe = np.nonzero(~vouched(rho2, fine, self.d_c))[0]
        if unsafe.size:  # the second-order bound vouches for slow approaches
            safe = np.diff(fine)[unsafe] <= self._safe_steps(xs[unsafe])
            self.second_order += int(np.count_nonzero(safe))
            unsafe = unsafe[~safe]
        for k in unsafe:
            if self._vouched_finer(xs[k], fine[k], fine[k + 1]):
                continue
            x_end, t_end, hit, failure = self._advance(xs[k], fine[k], fine[k + 1])
            if hit is not None or failure:
                keep = slice(sub, k + 1, sub)
                return [*list(xs[keep]), x_end], [*fine[keep].tolist(), t_end], hit, failure
        return list(xs[sub::sub]), t[1:].tolist(), None, None

    def _vouched_finer(self, x: np.ndarray, t0: float, t1: float) -> bool:
        """Re-sample [t0, t1] from x finely enough that its samples may vouch for it.

        Sub-steps of at most a third of the start's gap to ``d_c`` (rounded up to
        a power of two, so few integrators are built) make the bound ``rho_k -
        2 dt_k > d_c`` hold unless an arc closes in by more than a third of its
        gap within the interval (not tried when the arcs' rates say one will).
        One integrator call instead of the careful
        path's step-by-step calls; False (the careful path decides) when the
        samples do not vouch, the call fails or more samples than
        `RESAMPLE_MAX` (or the output budget) would be needed.
        """
        rho, rate = self._rates(x)
        gaps = rho - self.d_c
        gap = float(gaps.min())
        if np.min(gaps + np.minimum(rate, 0.0) * (t1 - t0)) < 2.0 * gap / 3.0:
            return False  # closing in too fast: the samples would not vouch
        need = 3.0 * (t1 - t0) / gap if gap > 0 else math.inf
        cap = min(RESAMPLE_MAX, OUTPUT_BUDGET // x.size)
        if not need <= cap:
            return False
        sub = 1 << max(4, math.ceil(math.log2(max(need, 1.0))))
        if sub > cap:
            return False
        xs = np.empty((sub + 1, x.size))
        xs[0] = x
        try:
            self._call(x, t1 - t0, tuple((np.arange(1, sub + 1) / sub).tolist()), xs[1:], True)
        except RuntimeError:
            return False
        rho2 = min_arc_squared(xs[:-1], self.structure)
        ok = bool(np.all(vouched(rho2, np.linspace(t0, t1, sub + 1), self.d_c)))
        ok = ok and bool(np.all(np.isfinite(xs[-1])))
        self.resampled += ok
        return ok

    def _fixed_steps(self, x0: np.ndarray, t: np.ndarray):
        """RK4: one call per output interval, so each gets exactly its steps.

        (CasADi spreads ``number_of_finite_elements`` over the whole horizon, not
        aligned with the output grid.) Unsafe intervals are re-checked by
        `_advance`, but the fixed-step result is kept when no collision is found.
        """
        xs, ts = [x0], [float(t[0])]
        rho_a = self._rho_min(x0)[0]
        for k in range(len(t) - 1):
            dt = float(t[k + 1] - t[k])
            x_next = self._try(xs[-1], dt)
            rho_b = self._rho_min(x_next)[0] if x_next is not None else 0.0
            if x_next is None or rho_a - 2.0 * dt <= self.d_c:
                x_end, t_end, hit, failure = self._advance(xs[-1], t[k], t[k + 1])
                if hit is not None or failure:
                    return [*xs, x_end], [*ts, t_end], hit, failure
                if x_next is None:
                    x_next, rho_b = x_end, self._rho_min(x_end)[0]
            xs.append(x_next)
            ts.append(float(t[k + 1]))
            rho_a = rho_b
        return xs, ts, None, None

    def _careful(self, x0: np.ndarray, t: np.ndarray):
        xs, ts = [x0], [float(t[0])]
        for k in range(len(t) - 1):
            x_end, t_end, hit, failure = self._advance(xs[-1], t[k], t[k + 1])
            xs.append(x_end)
            ts.append(t_end)
            if hit is not None or failure:
                return xs, ts, hit, failure
        return xs, ts, None, None

    def _rates(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc lengths and their rates ``rho' = -cos kappa - cos theta`` (paper eq. 2)."""
        kappa, theta, rho = shape_numeric(x.reshape(-1, 3), self.targets)
        return rho, -np.cos(kappa) - np.cos(theta)

    def _advance(self, x: np.ndarray, t0: float, t1: float):
        """Integrate [t0, t1] without skipping a collision.

        Each step is the largest that provably keeps every arc above the
        collision distance (`cbopt.sampling.safe_steps`: first order ``gap/2``, or
        the second-order bound on ``rho''``, sharpened for pursuers closing in from
        behind). Near the threshold the second-order step lands almost on it, so
        convergence is fast even for slow approaches; the crossing is reached when
        the arc is within 1e-9 of ``d_c`` and no step longer than ``1e-12`` (in
        time) is provably safe, or the gap is down to the round-off of the
        coordinates (an arc grazing ``d_c`` without crossing goes on). A
        step that nevertheless ends below the threshold (or fails) brackets the
        crossing, which is then bisected to ``1e-12`` in time.
        """
        self.refinements += 1
        t = t0
        for _ in range(10_000):
            rho = arc_lengths(x.reshape(-1, 3), self.targets)
            arc = int(np.argmin(rho))
            gap, safe = rho[arc] - self.d_c, float(self._safe_steps(x[None, :])[0])
            # resolved in time, or as far as the coordinates resolve an arc length
            floor = 64.0 * np.finfo(float).eps * max(1.0, float(np.max(np.abs(x))))
            if gap <= 1e-9 * max(1.0, self.d_c) and (
                safe <= 1e-12 * max(1.0, abs(t)) or gap <= floor
            ):
                return x, t, arc, None
            h = min(t1 - t, safe)
            x_new = self._try(x, h)
            if x_new is None or self._rho_min(x_new)[0] <= self.d_c:
                return self._bisect(x, t, h)
            x, t = x_new, t + h
            if t >= t1 - 1e-15 * max(1.0, abs(t1)):
                return x, t1, None, None
        return x, t, None, f"collision refinement did not converge by t = {t:.6g}"

    def _safe_steps(self, xs: np.ndarray) -> np.ndarray:
        """`cbopt.sampling.safe_steps` of flat states (K, 3n) of this system."""
        return safe_steps(xs, self.targets, self.alpha, self.mu, self.d_c)

    def _try(self, x: np.ndarray, h: float) -> np.ndarray | None:
        try:
            x_new = self._call(x, h, (1.0,))[0]
        except RuntimeError:
            return None
        return x_new if np.all(np.isfinite(x_new)) else None

    def _bisect(self, x: np.ndarray, t: float, h: float):
        """The crossing lies in (t, t + h]: bisect on the step length from x."""
        lo, hi, x_lo = 0.0, h, x
        while hi - lo > 1e-12 * max(1.0, abs(t)):
            mid = 0.5 * (lo + hi)
            x_mid = self._try(x, mid)
            if x_mid is None or self._rho_min(x_mid)[0] <= self.d_c:
                hi = mid
            else:
                lo, x_lo = mid, x_mid
        if self._rho_min(x_lo)[0] - self.d_c > 1e-6 * max(1.0, self.d_c):
            return x_lo, t + lo, None, f"integrator failed near t = {t + lo:.6g} before a collision"
        return x_lo, t + lo, self._rho_min(x_lo)[1], None


def _cvodes_stats(runner: _Runner, how: IntegratorMethod) -> dict:
    return {
        "collision_distance": runner.d_c,
        "method": how.name,
        "rtol": how.rtol,
        "atol": how.atol,
        "refined_intervals": runner.refinements,
        "resampled_intervals": runner.resampled,
        "second_order_intervals": runner.second_order,
        "multistep": how.multistep,
        "rhs": fast_dynamics(runner.structure)[1],
        "engine": "cvodes",
    }
