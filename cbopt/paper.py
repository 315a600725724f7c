"""The paper, claim by claim: what it says, the correction if any, what cbopt computes.

Each `Claim` is computed afresh (equilibria, stability, simulation, periodic
orbits); `write_paper_report` writes them with the paper's figures to
``results/paper/`` (used by ``studies/paper.toml`` and its post-processing).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from ._paper_report import claims_markdown as claims_markdown
from ._paper_report import paper_figures as paper_figures
from ._paper_report import periodic_figures as periodic_figures
from ._paper_text import FIG2A_CORRECTION, HOLDS_AS_PRINTED, STATEMENTS
from ._results import brief, plain, read_only
from .angles import wrap
from .classify import classify
from .continuation import branch_blocks
from .demo import FIG2, FIG2_GRAPH, run_scenarios
from .equilibria import circling, equilibria, pure_shape, rectilinear
from .initial import manifold_state, state_from_shape
from .models import model_for
from .periodic import centre, conserved_quantity
from .simulate import simulate
from .stability import stability
from .system import cb_system

__all__ = [
    "PITFALL_ALPHA",
    "Claim",
    "all_claims",
    "claim_circling",
    "claim_collinear",
    "claim_fig2",
    "claim_fig2c_bad_branch",
    "claim_periodic",
    "claim_pitfall",
    "claim_prop41",
    "claim_pure_shape",
    "claim_rectilinear",
    "claim_rectilinear_remark",
    "claims_markdown",
    "paper_figures",
    "periodic_figures",
    "write_paper_report",
]

PI = math.pi


@dataclass(frozen=True, repr=False)
class Claim:
    """One statement of the paper checked by cbopt.

    Attributes
    ----------
    key : str
        Short identifier (``"prop3.1-rectilinear"``).
    paper : str
        What the paper says (printed).
    correction : str
        The corrected statement with its reason in one or two sentences, or
        ``"none: holds as printed"`` (possibly followed by an extension) where the paper is right;
        for a result beyond the paper, the result itself.
    computed : str
        What cbopt computed, with the numbers.
    holds : bool
        Whether the corrected statement holds in cbopt's computation.
    numbers : mapping
        The values behind `computed` (read-only).
    figures : tuple of str
        File names (beside the report) that illustrate the claim.
    """

    key: str
    paper: str
    correction: str
    computed: str
    holds: bool
    numbers: Mapping = field(default_factory=dict)
    figures: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "numbers", read_only(self.numbers))

    def __reduce__(self):
        """Pickled with plain dicts (a read-only mapping does not pickle), rebuilt read-only."""
        fields = (self.key, self.paper, self.correction, self.computed, self.holds)
        return (type(self), (*fields, plain(self.numbers), self.figures))

    @property
    def success(self) -> bool:
        """Whether the (corrected) statement holds (`holds`)."""
        return self.holds

    @property
    def message(self) -> str:
        """What cbopt computed (`computed`)."""
        return self.computed

    @property
    def stats(self) -> Mapping:
        """The values behind `computed` (`numbers`, read-only)."""
        return self.numbers

    def __repr__(self) -> str:
        return brief("Claim", key=self.key, holds=self.holds, computed=self.computed)


def _pi_text(rad: float) -> str:
    """An angle (radians) as a multiple of pi with a small denominator: ``"4pi/3"``."""
    f = Fraction(rad / PI).limit_denominator(24)
    if f.numerator == 0:
        return "0"
    head = "pi" if abs(f.numerator) == 1 else f"{abs(f.numerator)}pi"
    return ("-" if f < 0 else "") + head + ("" if f.denominator == 1 else f"/{f.denominator}")


def claim_fig2() -> list[Claim]:
    """Fig 2 a-d: outcomes from ten seeded generic random starts each."""
    out = []
    results = run_scenarios([(sc, s) for sc in FIG2 for s in range(10)])
    for sc in FIG2:
        kinds = [r.outcome.kind for r in results if r.scenario is sc]
        hits = sum(k == sc.expected for k in kinds)
        collisions = sum(k == "collision" for k in kinds)
        alpha = ", ".join(_pi_text(a) for a in sc.alpha)
        out.append(
            Claim(
                f"fig2{sc.key}",
                f"Fig 2{sc.key}, graph {FIG2_GRAPH} with alpha = ({alpha}): {sc.title}",
                FIG2A_CORRECTION if sc.key == "a" else HOLDS_AS_PRINTED,
                f"{hits}/10 generic random starts (seeds 0-9) end {sc.expected}, {collisions} "
                "in a collision (a real outcome, counted as such); others: "
                f"{sorted(set(kinds) - {sc.expected, 'collision'}) or 'none'}",
                hits + collisions == 10 and hits >= 7,
                {"outcomes": kinds},
                (f"fig2{sc.key}.png",),
            )
        )
    return out


def claim_rectilinear() -> Claim:
    """Prop 3.1(1): the printed condition alpha_i = pi + alpha_{i-1} vs closure."""
    s = cb_system("1>2,2>3,3>1,4>1", FIG2[0].alpha)
    e = rectilinear(s)
    printed = all(abs(wrap(s.alpha[i] - s.alpha[i - 1] - PI)) < 1e-12 for i in range(3))
    rt = e.rho_tilde[:3]
    return Claim(
        "prop3.1-rectilinear",
        *STATEMENTS["prop3.1-rectilinear"],
        f"Fig 2a's cycle (pi/3, 4pi/3, pi/3) violates the printed condition "
        f"({'holds' if printed else 'fails'}) yet cbopt finds the equilibrium "
        f"(exists = {e.exists}): collinear directions, rho ratios {rt[0]:.3f} : {rt[1]:.3f} : "
        f"{rt[2]:.3f} (e^(j pi/3) (1 - 2 + 1) = 0) and a continuum of dimension "
        f"{e.details.get('continuum_dim')} besides the scale "
        f"({e.details.get('cycle_continuum_dim')} cycle ratio, agent 4's distance)",
        e.exists and not printed and np.allclose(rt, [1, 2, 1]),
        {"rho_tilde": rt.tolist()},
        ("fig2a.png",),
    )


def claim_circling() -> list[Claim]:
    """Prop 3.1(2): sum alpha = 0 vs k pi; stations (lags)."""
    s = cb_system("1>2,2>3,3>1,4>1", FIG2[1].alpha)
    e = circling(s)
    total = sum(s.alpha[:3])
    lag = e.stations[4].lag
    traj = simulate(s, manifold_state(s, seed=2), np.linspace(0, 300, 3001))
    measured = _measured_lag(traj, 3, 0)
    d = FIG2[3].alpha
    lag_d = circling(cb_system("1>2,2>3,3>1,4>1", d)).stations[4].lag
    return [
        Claim(
            "prop3.1-circling",
            *STATEMENTS["prop3.1-circling"],
            f"Fig 2b's cycle sums to {total / PI:.6f} pi; cbopt: circling exists with k = "
            f"{e.k}; simulation ends {classify(traj).kind}",
            e.exists and e.k == 1,
            {"sum_over_pi": total / PI},
            ("fig2b.png",),
        ),
        Claim(
            "station",
            *STATEMENTS["station"],
            f"Fig 2b agent 4: lag {math.degrees(lag):.6f} deg predicted, "
            f"{math.degrees(measured):.6f} deg measured after t = 300; Fig 2d: "
            f"{math.degrees(lag_d):.3f} deg",
            abs(lag - PI / 3) < 1e-12 and abs(measured - lag) < 1e-6 and abs(lag_d - PI) < 1e-12,
            {"lag_deg": math.degrees(lag), "measured_deg": math.degrees(measured)},
        ),
    ]


def _measured_lag(traj, b: int, ref: int) -> float:
    """Lag of agent b behind agent ref about the circle centre, from positions."""
    x = traj.states[-1]
    u = traj.controls[-1, ref]
    c = x[ref, :2] + np.array([-math.sin(x[ref, 2]), math.cos(x[ref, 2])]) / u
    ang = [math.atan2(x[i, 1] - c[1], x[i, 0] - c[0]) for i in (b, ref)]
    return (math.copysign(1.0, u) * (ang[1] - ang[0])) % (2 * PI)


def claim_pure_shape() -> Claim:
    """Prop 3.2: Fig 2c's expanding spiral, tau_1 = pi/3, d rho_12/dt = 1.5."""
    s = cb_system("1>2,2>3,3>1,4>1", FIG2[2].alpha)
    e = pure_shape(s, 1)
    x0 = e.full_state(scale=1.0)
    traj = simulate(s, x0, np.linspace(0, 20, 201), rtol=1e-12, atol=1e-12)
    rate = float(np.polyfit(traj.time, traj.rho[:, 0], 1)[0])
    return Claim(
        "prop3.2",
        *STATEMENTS["prop3.2"],
        f"Fig 2c: tau_1 = {e.tau / PI:.6f} pi, lambda' = {e.lambda_dot:.12f}; simulated "
        f"d rho_12/dt = {rate:.12f}",
        abs(e.tau - PI / 3) < 1e-12 and abs(rate - 1.5) < 1e-8,
        {"tau": e.tau, "lambda_dot": e.lambda_dot, "measured_rate": rate},
        ("fig2c.png",),
    )


def claim_periodic() -> list[Claim]:
    """Periodic orbits with alpha_n = pi/2: centre, eigenvalues, E along the full model."""
    out = []
    for a1 in (PI / 3, -PI / 3):
        s = cb_system("1>2,2>1,3>1", [a1, math.copysign(PI, a1) - a1, PI / 2])
        c = centre(a1)
        th0, r0 = 0.4, 1.3
        alpha = np.asarray(s.alpha)
        theta = np.pi - alpha
        rho = np.sin(alpha) / math.sin(a1)
        theta[2], rho[2] = th0, r0
        traj = simulate(
            s, state_from_shape(s, theta, rho), np.linspace(0, 60, 601), rtol=1e-12, atol=1e-12
        )
        rt = traj.rho[:, 2] / traj.rho[:, 0]
        energy = conserved_quantity(traj.theta[:, 2], rt, a1)
        drift = float(np.max(np.abs(energy - energy[0])))
        if c is None:
            eig = "no centre (every orbit is a rotation)"
            ok = drift < 1e-8
        else:
            w = abs(c.eigenvalues[0].imag)
            eig = f"centre at (pi/2, {c.rho_tilde:.6f}) with eigenvalues +-{w:.6f}j"
            ok = drift < 1e-8 and abs(w - math.sqrt(2) * abs(math.sin(a1))) < 1e-12
        out.append(
            Claim(
                f"periodic-alpha1={'+' if a1 > 0 else '-'}pi/3",
                *STATEMENTS["periodic"],
                f"alpha_1 = {a1 / PI:+.3f} pi: {eig}; E drift along a full-model run (t = 60) "
                f"{drift:.2e}",
                ok,
                {"energy_drift": drift},
                ("fig3a.png" if a1 < 0 else "fig3b.png", "fig4.png"),
            )
        )
    return out


def claim_prop41(points: int = 41) -> Claim:
    """Prop 4.1: determinant, sign rule and circling criterion on a grid."""
    live = []
    for s12 in np.linspace(0.1, 2 * PI - 0.1, points):
        for a3 in np.linspace(-PI + 0.05, PI - 0.05, points):
            e = pure_shape(cb_system("1>2,2>1,3>1", [s12 / 2 + 0.3, s12 / 2 - 0.3, a3]), 1)
            if e.exists:
                live.append(e)
    blocks = branch_blocks(live, 3)  # agent 3's exact Jacobian blocks, one mapped call
    a1, a2, a3 = np.array([e.system.alpha for e in live]).T
    det_err = float(np.max(np.abs(np.linalg.det(blocks) - 2 * np.cos(a1 - (a1 + a2) / 2) ** 2)))
    stable = np.linalg.eigvals(blocks).real.max(axis=1) < 0  # its margin > 0
    rule = 2 * np.cos(a1 + a2 - a3) + np.cos(a3)
    decided = np.abs(rule) >= 1e-6
    total = int(decided.sum())
    agree = int((stable == (rule < 0))[decided].sum())
    return Claim(
        "prop4.1",
        *STATEMENTS["prop4.1"],
        f"over {total} grid points (alpha_1 - alpha_2 = 0.6): the exact-Jacobian verdict "
        f"agrees with the sign rule at {agree}; max |det - 2cos^2(alpha_1 - beta)| = "
        f"{det_err:.1e}",
        agree == total and det_err < 1e-9,
        {"agree": agree, "total": total, "det_error": det_err},
        ("figures/prop41_stability_map.png",),
    )


def claim_rectilinear_remark() -> Claim:
    """Remark after Prop 4.1: eigenvalues -cos(alpha_3)/rho_tilde and 0."""
    s = cb_system("1>2,2>1,3>1", [0.4, 0.4 + PI, 0.7])
    e = rectilinear(s)
    ev = np.sort_complex(stability(e).agents[3].eigenvalues_tau)
    want = np.sort_complex(np.array([-math.cos(0.7) / e.rho_tilde[2], 0.0]))
    return Claim(
        "remark4.1",
        *STATEMENTS["remark4.1"],
        f"alpha = (0.4, 0.4 + pi, 0.7): eigenvalues {ev[0].real:+.12f}, {ev[1].real:+.1e} "
        f"(-cos(alpha_3)/rho_tilde_3 = {want[0].real:+.12f})",
        bool(np.allclose(ev, want, atol=1e-12)),
    )


def claim_fig2c_bad_branch() -> Claim:
    """Fig 2c's cycle with alpha_4 = -pi/5: no branch equilibrium, no finite-tau collision."""
    s = cb_system("1>2,2>3,3>1,4>1", (2 * PI / 3,) * 3 + (-PI / 5,))
    exists = any(
        e.exists and e.kind == "pure_shape" and abs(e.lambda_dot) > 0 for e in equilibria(s)
    )
    t = np.concatenate([[0.0], np.geomspace(1.0, 2000.0, 300)])
    traj = simulate(s, manifold_state(s, seed=0), t)
    late = traj.time > 200
    slope = float(np.polyfit(np.log(traj.time[late]), np.log(traj.rho[late, 3]), 1)[0])
    p = math.tan(PI / 5) * 2 * math.sin(PI / 3) * math.cos(PI / 3) / 1.5
    fit = abs(slope + p) < 5e-3
    return Claim(
        "fig2c-bad-branch",
        *STATEMENTS["fig2c-bad-branch"],
        f"no equilibrium for agent 4 (confirmed: {not exists}); from a generic start (seed 0) "
        f"agent 4 closes in algebraically: a fit over t in [200, 2000] gives "
        f"rho_41 ~ t^{slope:.4f} (predicted -p = {-p:.4f})",
        fit and not exists,
        {
            "slope": slope,
            "predicted": -p,
            "confirmed_by_fit": fit,
            "no_equilibrium": not exists,
        },
    )


def claim_collinear() -> Claim:
    """Collinear rectilinear cycles: the trace formula is the eigenvalue only for m = 3."""
    rows = {}
    for alpha in ((PI / 3, 4 * PI / 3, PI / 3), (0.3, 0.3 + PI, 0.3, 0.3 + PI, 0.3)):
        m = len(alpha)
        eq = rectilinear(cb_system(",".join(f"{i}>{i % m + 1}" for i in range(1, m + 1)), alpha))
        ev = np.asarray(stability(eq).cycle_eigenvalues_tau)
        transverse = ev[np.abs(ev) > 1e-9]
        rows[m] = {
            "rho_tilde": [round(float(r), 12) for r in eq.rho_tilde],
            "formula": float(-np.sum(np.cos(alpha) / np.asarray(eq.rho_tilde))),
            "transverse_sum": float(np.sum(transverse).real),
            "largest": float(max(transverse.real)),
            "count": len(transverse),
        }
    r3, r5 = rows[3], rows[5]
    sides = {m: " : ".join(f"{r:g}" for r in row["rho_tilde"]) for m, row in rows.items()}
    holds = (
        r3["count"] == 1
        and abs(r3["largest"] - r3["formula"]) < 1e-9
        and r5["count"] == 3
        and abs(r5["transverse_sum"] - r5["formula"]) < 1e-9
        and r5["formula"] < 0 < r5["largest"]
    )
    return Claim(
        "collinear-rectilinear",
        *STATEMENTS["collinear-rectilinear"],
        f"Fig 2a's 3-cycle at sides {sides[3]}: transverse eigenvalue {r3['largest']:.6f}, "
        f"formula {r3['formula']:.6f} (stable); the 5-cycle (a, a+pi, a, a+pi, a), a = 0.3, "
        f"at sides {sides[5]}: {r5['count']} transverse eigenvalues summing to "
        f"{r5['transverse_sum']:.6f} (formula {r5['formula']:.6f}), the largest "
        f"{r5['largest']:+.6f} (a saddle)",
        holds,
        {str(m): row for m, row in rows.items()},
    )


PITFALL_ALPHA = (-0.4631, 1.6642, -0.8383)
"""The numerical pitfall's bearings (radians), for agents 1, 2, 3."""


def _unconstrained_eigenvalues(eq) -> np.ndarray:
    """Eigenvalues of the (theta, rho_tilde) Jacobian with the closure constraints dropped.

    Exact (CasADi AD) Jacobian of the pure-shape dynamics in every arc's theta and
    rho_tilde except the reference arc's rho_tilde (identically 1).
    """
    s = eq.system
    jac = np.asarray(model_for(s.graph).pure_shape_jacobian(eq.theta, eq.rho_tilde, s.alpha)[0])
    ref = s.graph.components[0].reference
    keep = [i for i in range(2 * s.n) if i != s.n + ref]
    return np.linalg.eigvals(jac[np.ix_(keep, keep)])


def _pitfall_case(graph: str) -> tuple[str, np.ndarray, np.ndarray]:
    """(name, physical, unconstrained) eigenvalues of the pitfall's only equilibrium."""
    s = cb_system(graph, PITFALL_ALPHA)
    (eq,) = [e for e in equilibria(s) if e.exists]
    free = _unconstrained_eigenvalues(eq)
    physical = stability(eq).eigenvalues_tau
    extra = np.array([v for v in free if np.min(np.abs(physical - v)) > 1e-6 and abs(v) > 1e-9])
    return f"{eq.kind} k={eq.k} (tau = {eq.tau:+.4f})", physical, extra


def claim_pitfall() -> Claim:
    """Numerical pitfall: unconstrained cycle Jacobians have unstable transverse modes."""

    def fmt(values: np.ndarray) -> str:  # conjugate pairs once, as "a +- bj"
        return ", ".join(
            f"{v.real:.4f} +- {v.imag:.4f}j" if abs(v.imag) > 1e-12 else f"{v.real:.4f}"
            for v in np.sort_complex(values)
            if v.imag >= -1e-12
        )

    cases = {g: _pitfall_case(g) for g in ("1>2,2>1,3>1", "1>2,2>3,3>1")}
    want = {
        "1>2,2>1,3>1": (
            [-0.4329 + 0.5332j, -0.4329 - 0.5332j],
            [0.8014 + 0.5489j, 0.8014 - 0.5489j],
        ),
        "1>2,2>3,3>1": ([-0.3469, -1.7262], [0.7143 + 0.5369j, 0.7143 - 0.5369j]),
    }
    holds = all(
        np.allclose(np.sort_complex(cases[g][1]), np.sort_complex(phys), atol=1e-4)
        and np.allclose(np.sort_complex(cases[g][2]), np.sort_complex(free), atol=1e-4)
        for g, (phys, free) in want.items()
    )
    text = "; ".join(
        f"graph {g}, {name}: physical {fmt(phys)}, unconstrained transverse {fmt(free)}"
        for g, (name, phys, free) in cases.items()
    )
    return Claim(
        "pitfall-example",
        *STATEMENTS["pitfall-example"],
        "exact Jacobians (physical: in similarity coordinates; unconstrained: in "
        f"(theta, rho_tilde) with rho_tilde_12 = 1 fixed): {text}",
        holds,
        {g: {"physical": fmt(c[1]), "unconstrained": fmt(c[2])} for g, c in cases.items()},
    )


def all_claims(quick: bool = False) -> list[Claim]:
    """Every claim, in the order of the paper."""
    claims = [
        claim_rectilinear(),
        *claim_circling(),
        claim_pure_shape(),
        *claim_periodic(),
        claim_prop41(15 if quick else 41),
        claim_rectilinear_remark(),
        claim_fig2c_bad_branch(),
        claim_pitfall(),
        claim_collinear(),
    ]
    return [*claim_fig2(), *claims] if not quick else claims


def write_paper_report(
    folder: Path | str, claims: list[Claim] | None = None, figures: bool = True
) -> Path:
    """Write ``report.md`` (claim by claim) and the paper's figures into `folder`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if figures:
        paper_figures(folder)
    claims = all_claims() if claims is None else claims
    lines = [
        "# Constant Bearing Pursuit on Branching Graphs: reproduction",
        "",
        *claims_markdown(claims, folder),
    ]
    path = folder / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
