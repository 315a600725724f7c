"""Simulation of non-ideal agents, segment by segment, with CVODES.

`cbopt.simulate.simulate` hands a run with a `cbopt.robot.RobotModel` here.
A model with only parameter mismatch is the nominal simulation of the
implemented system (`RobotModel.implemented`; zero errors: the nominal run
itself). Anything else is integrated by one cached CVODES integrator
(`cbopt.robot.functions.robot_integrator`) over *segments*: the output times
and the noise draw times cut the run, and the parameters of each segment (its
bearing errors, with a delay also the delayed bearings) are inputs of the
integrator, so nothing is rebuilt in the loop and no integrator step straddles
a jump of the noise.

Sensing delay (method of steps on the output grid): segments are at most
``delay`` long, so the bearings a segment needs, ``delay`` earlier, are
already computed. The run keeps the true kappa and theta of every segment end
with their one-sided rates (from the segment's own parameters) and interpolates
them by cubic Hermite pieces; the delayed bearings over a segment are the cubic
through four points of that history (exact when the delayed window lies in one
history segment). The error is fourth order in the segment length where the
history is smooth; at a noise jump the history has a kink and the cubic is
first-order accurate over one window (measured in the docs, guide:
robustness).

Collisions: ``|rho'| <= v_i + v_j``, so a segment is integrated in one call
when its start's closest arc cannot reach the collision distance within it,
and otherwise in steps that provably cannot (``gap / (2 v_max)``), until the
gap is below 1e-9: the collision time is then known to that over the closing
speed. No step passes the collision distance, so no NaN is ever returned.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import SimulationError
from ..models import GraphStructure
from ..sampling import arc_lengths
from ..system import CBSystem
from ..trajectory import Collision, Trajectory
from .functions import Options, param_size, robot_functions, robot_integrator
from .model import RobotModel

__all__ = ["MAX_STEPS", "simulate_robot"]

MAX_STEPS = 100_000
"""Most collision-safe steps within one segment before the run is reported failed."""
_NODES = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_VANDER = np.vander(_NODES, 4, increasing=True)


def simulate_robot(
    system: CBSystem, x0: np.ndarray, t: np.ndarray, how, d_c: float, robot: RobotModel
) -> Trajectory:
    """Simulate `system` with non-ideal agents (checked inputs, see `cbopt.simulate`).

    The trajectory's ``system`` is the implemented one (with the mismatch);
    ``stats["turn_rates"]`` holds the applied turn rates at the output times
    (K, n) and ``stats["robot"]`` the model.
    """
    from ..simulate import simulate

    impl = robot.implemented(system)
    if not robot.dynamic(system.n):
        traj = simulate(impl, x0, t, method=how, collision_distance=d_c)
        extra = {"robot": robot, "turn_rates": traj.controls, "segments": 0}
        return dataclasses.replace(traj, stats={**traj.stats, **extra})
    if how.name != "cvodes":
        raise SimulationError("non-ideal agents (RobotModel) are simulated with method='cvodes'")
    return _Run(impl, how, d_c, robot).trajectory(x0, t)


class _History:
    """True kappa and theta (unwrapped) at segment ends, with one-sided rates."""

    def __init__(self, t0: float, angles: np.ndarray) -> None:
        self.t, self.y = [t0], [angles]
        self.d0: list[np.ndarray] = []  # rate at each segment's start (its right limit)
        self.d1: list[np.ndarray] = []  # rate at each segment's end (its left limit)

    def append(self, t1: float, angles: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> None:
        last = self.y[-1]
        self.y.append(last + np.angle(np.exp(1j * (angles - last))))
        self.t.append(t1)
        self.d0.append(d0)
        self.d1.append(d1)

    def at(self, times: np.ndarray) -> np.ndarray:
        """Hermite interpolation (constant before the start), (len(times), 2n)."""
        t = np.asarray(self.t)
        j = np.clip(np.searchsorted(t, times, side="right") - 1, 0, max(len(t) - 2, 0))
        out = np.empty((len(times), self.y[0].size))
        for row, (tau, k) in enumerate(zip(times, j, strict=True)):
            if tau <= t[0] or len(t) == 1:
                out[row] = self.y[0]
                continue
            h = t[k + 1] - t[k]
            s = (tau - t[k]) / h
            h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
            h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
            out[row] = (
                h00 * self.y[k] + h10 * h * self.d0[k] + h01 * self.y[k + 1] + h11 * h * self.d1[k]
            )
        return out


def _restrict(coef: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Coefficients (4, m) of ``c(lo + (hi - lo) s)`` for the cubics ``c`` of `coef`."""
    values = np.vander(lo + (hi - lo) * _NODES, 4, increasing=True) @ coef
    return np.linalg.solve(_VANDER, values)


class _Run:
    """One non-ideal run: parameters per segment, collision-safe stepping."""

    def __init__(self, system: CBSystem, how, d_c: float, robot: RobotModel) -> None:
        n = system.n
        v = robot.speeds(n)
        self.system, self.robot, self.d_c, self.n = system, robot, d_c, n
        self.structure = GraphStructure.of(system.graph)
        self.options = Options(
            robot.saturation if robot.u_max is not None else None, robot.delay > 0, v is not None
        )
        self.f = robot_integrator(self.structure, self.options, how)
        self.rates = robot_functions(self.structure, self.options).rates
        self.targets = np.asarray(system.graph.targets)
        base = np.zeros(param_size(n))
        base[:n], base[n : 2 * n] = system.alpha, system.mu
        base[4 * n : 5 * n] = 1.0 if v is None else v
        base[5 * n] = 1.0 if robot.u_max is None else robot.u_max
        self.base = base
        self.closing = 2.0 * (1.0 if v is None else float(np.max(v)))
        self.how = how
        self.steps = 0

    # ---------------------------------------------------------- segments
    def _errors(self, t: np.ndarray) -> np.ndarray:
        """Bearing errors of every draw, (draws, 2n): kappa's then theta's."""
        r = self.robot
        draws = int(np.floor((t[-1] - t[0]) / r.noise_dt)) + 1
        if r.noise == 0:
            return np.zeros((draws, 2 * self.n))
        return np.random.default_rng(r.seed).normal(0.0, r.noise, size=(draws, 2 * self.n))

    def _grid(self, t: np.ndarray) -> np.ndarray:
        """Segment ends: output times, noise draw times, cut to at most ``delay``."""
        r = self.robot
        pts = [t]
        if r.noise > 0:
            draws = np.arange(1, int(np.floor((t[-1] - t[0]) / r.noise_dt)) + 1)
            epochs = t[0] + draws * r.noise_dt
            near = np.min(np.abs(epochs[:, None] - t[None, :]), axis=1) if epochs.size else epochs
            pts.append(epochs[(epochs < t[-1]) & (near > 1e-12 * max(1.0, abs(t[-1])))])
        grid = np.unique(np.concatenate(pts))
        if r.delay > 0:
            cuts = np.maximum(1, np.ceil(np.diff(grid) / r.delay - 1e-12)).astype(int)
            parts = [
                a + (b - a) * np.arange(c) / c
                for a, b, c in zip(grid, grid[1:], cuts, strict=False)
            ]
            grid = np.concatenate([*parts, grid[-1:]])
        return grid

    def _params(self, a: float, b: float, error: np.ndarray, history: _History | None):
        n = self.n
        p = self.base.copy()
        p[2 * n : 4 * n] = error
        coef = None
        if history is not None:
            window = a - self.robot.delay + (b - a) * _NODES
            coef = np.linalg.solve(_VANDER, history.at(window))  # (4, 2n)
        return p, coef

    def _with(self, p: np.ndarray, coef: np.ndarray | None, lo: float, hi: float) -> np.ndarray:
        if coef is None:
            return p
        c = _restrict(coef, lo, hi)
        q = p.copy()
        n = self.n
        q[5 * n + 1 : 9 * n + 1] = c[:, :n].reshape(-1)
        q[9 * n + 1 :] = c[:, n:].reshape(-1)
        return q

    # ---------------------------------------------------------- stepping
    def _rate_values(self, x: np.ndarray, p: np.ndarray, s: float) -> list[np.ndarray]:
        return [np.asarray(v).reshape(-1) for v in self.rates(x, p, s)]

    def _gap(self, x: np.ndarray) -> tuple[float, int]:
        rho = arc_lengths(x.reshape(-1, 3), self.targets)
        i = int(np.argmin(rho))
        return float(rho[i]) - self.d_c, i

    def _call(self, x: np.ndarray, q: np.ndarray, h: float) -> np.ndarray:
        from ..simulate import call_integrator

        return call_integrator(self.f, x, np.append(q, h), 1)[0]

    def _segment(self, x, a, b, p, coef, history):
        """Integrate [a, b] collision-safely. Returns x, t, arc hit (or None), failure."""
        t = a
        for _ in range(MAX_STEPS):
            gap, arc = self._gap(x)
            if gap <= 1e-9 * max(1.0, self.d_c):
                return x, t, arc, None
            h = b - t if gap > self.closing * (b - t) else gap / self.closing
            q = self._with(p, coef, (t - a) / (b - a), (t + h - a) / (b - a))
            try:
                x_new = self._call(x, q, h)
            except RuntimeError:
                return x, t, None, f"CVODES failed near t = {t:.6g}"
            self.steps += 1
            if history is not None:
                *_, dk0, dt0 = self._rate_values(x, q, 0.0)
                _, k1, th1, dk1, dt1 = self._rate_values(x_new, q, 1.0)
                d0, d1 = np.concatenate([dk0, dt0]), np.concatenate([dk1, dt1])
                history.append(t + h, np.concatenate([k1, th1]), d0, d1)
            x, t = x_new, (b if h == b - t else t + h)
            if t >= b:
                return x, b, None, None
        return x, t, None, f"no progress past a close approach at t = {t:.6g}"

    def trajectory(self, x0: np.ndarray, t: np.ndarray) -> Trajectory:
        grid = self._grid(t)
        errors = self._errors(t)
        history = None
        if self.robot.delay > 0:
            _, k0, th0, _, _ = self._rate_values(x0, self.base, 0.0)
            history = _History(float(t[0]), np.concatenate([k0, th0]))
        out = set(np.searchsorted(grid, t).tolist())
        xs, ts, us = [x0], [float(t[0])], []
        x, hit, failure = x0, None, None
        for k in range(len(grid) - 1):
            a, b = float(grid[k]), float(grid[k + 1])
            draw = min(len(errors) - 1, int(np.floor((a - t[0]) / self.robot.noise_dt + 1e-9)))
            p, coef = self._params(a, b, errors[draw], history)
            if k in out:
                us.append(self._rate_values(x, self._with(p, coef, 0.0, 1.0), 0.0)[0])
            x, t_end, hit, failure = self._segment(x, a, b, p, coef, history)
            if k + 1 in out or hit is not None or failure:
                xs.append(x)
                ts.append(t_end)
                last = self._with(p, coef, 0.0, 1.0)
            if hit is not None or failure:
                break
        us.append(self._rate_values(x, last, 1.0)[0])
        return self._result(np.asarray(ts), np.asarray(xs), np.asarray(us), hit, failure)

    def _result(self, time, xs, us, arc, failure) -> Trajectory:
        g = self.system.graph
        collision = None
        if arc is not None:
            rho = float(arc_lengths(xs[-1].reshape(-1, 3), self.targets)[arc])
            collision = Collision(float(time[-1]), (g.label(arc), g.label(g.targets[arc])), rho)
            status = "collision"
            message = (
                f"collision at t = {time[-1]:.6g}: agent {collision.agents[0]} reached agent "
                f"{collision.agents[1]} (distance {self.d_c:g})"
            )
        elif failure:
            status, message = "failed", failure
        else:
            status, message = "success", f"integrated to t = {time[-1]:.6g}"
        stats = {
            "collision_distance": self.d_c,
            "method": "cvodes",
            "rtol": self.how.rtol,
            "atol": self.how.atol,
            "multistep": self.how.multistep,
            "robot": self.robot,
            "segments": self.steps,
            "turn_rates": us,
        }
        return Trajectory(
            system=self.system,
            time=time,
            states=xs.reshape(len(time), self.n, 3),
            status=status,
            message=message,
            collision=collision,
            stats=stats,
        )
