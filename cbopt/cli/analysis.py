"""``cbopt equilibria`` and ``cbopt stability``."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import CBoptError
from .common import add_system_args, header, print_json, system_from_args


# -------------------------------------------------------- equilibria, stability
def add_equilibria_parser(sub) -> None:
    p = sub.add_parser(
        "equilibria",
        help="rectilinear, circling and pure-shape equilibria",
        description="Existence and values of every special solution of every component "
        "(corrected conditions of the paper's Props 3.1 and 3.2, see ERRATA.md): "
        "theta and rho_tilde of every arc, and on circling equilibria each agent's lag.",
    )
    add_system_args(p)
    p.add_argument(
        "--verify",
        action="store_true",
        help="confirm each equilibrium by simulation and a CasADi rootfinder",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_equilibria)


def _run_equilibria(args: argparse.Namespace) -> int:
    from ..equilibria import equilibria

    system = system_from_args(args)
    eqs = equilibria(system)
    entries = []
    for e in eqs:
        entry = e.as_dict()
        if args.verify and e.exists:
            from ..verify import verify

            entry["verification"] = verify(e).as_dict()
        entries.append(entry)
    if args.json:
        print_json(header(system) | {"equilibria": entries})
        return 0
    print(f"graph {system.graph.to_string()}")
    for e, entry in zip(eqs, entries, strict=True):
        print(_equilibrium_line(e))
        if e.exists:
            for st in e.stations.values():
                lag = (
                    ""
                    if st.lag is None
                    else (
                        f"  lag {math.degrees(st.lag):7.2f} deg behind {st.pursues},"
                        f" {math.degrees(st.lag_ref):7.2f} deg behind the reference"
                    )
                )
                print(
                    f"    agent {st.label} -> {st.pursues}: theta {st.theta:+.6f}, "
                    f"rho_tilde {st.rho_tilde:.6f}{lag}"
                )
            if "verification" in entry:
                v = entry["verification"]
                print(
                    f"    verified: {'yes' if v['ok'] else 'NO'} (shape drift "
                    f"{v['shape_drift']:.2g}, rootfinder error {v['root_error']:.2g})"
                )
    return 0


def _equilibrium_line(e) -> str:
    name = e.kind + ("" if e.k is None else f" k={e.k}")
    comp = f" [component {e.component}]" if e.component else ""
    if not e.exists:
        return f"{name}{comp}: does not exist: {e.reason}"
    extra = ""
    if e.kind == "pure_shape":
        extra = f" tau = {e.tau:+.6f}, d rho_ref/dt = {e.lambda_dot:+.6f}"
        if e.details.get("same_as_circling"):
            extra += " (the circling equilibrium)"
    if e.kind == "circling":
        extra = f" radius {e.details['radius_tilde']:.6f} rho_ref, turning {e.details['sense']}"
    if e.kind == "rectilinear":
        extra = f" continuum of dimension {e.details['continuum_dim']} (besides scale)"
    return f"{name}{comp}: exists;{extra}"


def add_stability_parser(sub) -> None:
    p = sub.add_parser(
        "stability",
        help="eigenvalue stability of every equilibrium",
        description="Linear stability of every existing equilibrium from exact CasADi "
        "Jacobians of the pure-shape dynamics in rescaled time tau: eigenvalues (tau and "
        "real time), neutral modes, per-agent blocks, verdict.",
    )
    add_system_args(p)
    p.add_argument(
        "--tol",
        type=float,
        default=1e-8,
        help="real parts within tol of 0 are marginal (default 1e-8)",
    )
    p.add_argument(
        "--rho-ref",
        type=float,
        default=1.0,
        help="reference arc length for real-time eigenvalues (default 1)",
    )
    p.add_argument("--report", type=Path, help="write a Markdown report (figures beside it)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_stability)


def _run_stability(args: argparse.Namespace) -> int:
    from ..stability import stability_all

    system = system_from_args(args)
    if not (0 < args.tol < math.inf and 0 < args.rho_ref < math.inf):
        raise CBoptError("--tol and --rho-ref must be > 0")
    pairs = stability_all(system, tol=args.tol, rho_ref=args.rho_ref)
    if args.report:
        from ..report import write_stability_report

        write_stability_report(system, pairs, args.report)
    entries = [r.as_dict() if r is not None else e.as_dict() for e, r in pairs]
    if args.json:
        out = header(system) | {"equilibria": entries}
        if args.report:
            out["report"] = str(args.report)
        print_json(out)
        return 0
    print(f"graph {system.graph.to_string()}")
    for e, r in pairs:
        print(_equilibrium_line(e))
        if r is None:
            continue
        eig = ", ".join(f"{v.real:+.4f}{v.imag:+.4f}j" for v in r.eigenvalues_tau)
        print(
            f"    verdict: {r.verdict} (max real part {r.max_real:+.4g} in tau; "
            f"{r.neutral_modes} neutral)"
        )
        print(f"    eigenvalues (tau): {eig}")
        for lab, modes in r.agents.items():
            print(f"    agent {lab}: margin {modes.margin:+.4f}")
    if args.report:
        print(f"report: {args.report}")
    return 0


# ------------------------------------------------------------------ periodic
def add_periodic_parser(sub) -> None:
    p = sub.add_parser(
        "periodic",
        help="periodic orbits of a branch agent with alpha = +-pi/2 (paper Figs 3, 4)",
        description="For a branch agent with alpha = +-pi/2 on a circling cycle: the "
        "conserved quantity E, the centre and its eigenvalues, the orbit through a given "
        "(theta, rho_tilde) (libration or rotation, period by return to the reverser's "
        "fixed line), and a phase portrait with nullclines. --figures DIR reproduces the "
        "paper's Figs 3a, 3b and 4.",
    )
    p.add_argument("--graph", help='pursuit graph (default "1>2,2>1,3>1")', default="1>2,2>1,3>1")
    p.add_argument(
        "--alpha",
        help="bearing angles (default: 1=pi/3,2=2*pi/3,3=pi/2)",
        default="pi/3,2*pi/3,pi/2",
    )
    p.add_argument("--mu", default="1", help="CB gains (irrelevant on the manifold)")
    p.add_argument(
        "--agent",
        default=None,
        help="the branch agent with alpha = +-pi/2 (default: the last agent)",
    )
    p.add_argument("--theta0", default=None, help="start theta of the orbit (angle)")
    p.add_argument("--rho0", type=float, default=None, help="start rho_tilde of the orbit")
    p.add_argument("--portrait", type=Path, help="write the phase portrait (PNG)")
    p.add_argument("--figures", type=Path, help="write the paper's Figs 3a, 3b, 4 here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_periodic)


def _run_periodic(args: argparse.Namespace) -> int:
    from ..angles import parse_angle
    from ..periodic import centre, orbit_through, phase_portrait

    system = system_from_args(args)
    g = system.graph
    label = g.labels[-1] if args.agent is None else g.label(g.index(args.agent))
    b = g.index(label)
    ref = g.components[0].reference
    sign = 1 if math.sin(system.alpha[b]) > 0 else -1
    c = centre(system.alpha[ref], sign)
    theta0 = parse_angle(args.theta0) if args.theta0 else math.pi / 2 + 0.3
    rho0 = args.rho0 if args.rho0 else (c.rho_tilde if c else 1.0)
    orbit = orbit_through(system, label, theta0, rho0)
    out = header(system) | {
        "agent": label,
        "centre": None
        if c is None
        else {
            "theta": c.theta,
            "rho_tilde": c.rho_tilde,
            "eigenvalues_tau": [[v.real, v.imag] for v in c.eigenvalues],
            "small_amplitude_period_tau": c.period_tau,
        },
        "orbit": {
            "theta0": orbit.theta0,
            "rho_tilde0": orbit.rho0,
            "energy": orbit.energy,
            "kind": orbit.kind,
            "period_tau": orbit.period_tau,
            "period_t": orbit.period_t,
            "energy_drift": orbit.energy_drift,
            "collision_tau": orbit.collision_tau,
            "success": orbit.success,
            "message": orbit.message,
        },
    }
    files = []
    if args.portrait:
        from ..plotting import save_phase_portrait

        files.append(
            save_phase_portrait(
                phase_portrait(system, label),
                args.portrait,
                title=f"agent {label}, alpha = {sign:+d} pi/2",
            )
        )
    if args.figures:
        from ..paper import periodic_figures

        files.extend(periodic_figures(args.figures))
    out["files"] = [str(f) for f in files]
    if args.json:
        print_json(out)
        return 0
    if c is not None:
        print(
            f"centre at theta = {c.theta:.6f}, rho_tilde = {c.rho_tilde:.6f}; eigenvalues "
            f"+-{abs(c.eigenvalues[0].imag):.6f}j (tau)"
        )
    else:
        print("no centre: every orbit is a rotation")
    print(
        f"orbit through ({orbit.theta0:.4f}, {orbit.rho0:.4f}): {orbit.kind}, E = "
        f"{orbit.energy:.6g}, period {orbit.period_tau:.8g} (tau), E drift "
        f"{orbit.energy_drift:.2g}"
    )
    for f in files:
        print(f"figure: {f}")
    return 0


# --------------------------------------------------------------------- locus
def add_locus_parser(sub) -> None:
    p = sub.add_parser(
        "locus",
        help="root locus in alpha: follow an equilibrium as one agent's alpha sweeps",
        description="Track an equilibrium and its eigenvalues (exact Jacobians, analytic "
        "corrector) as one agent's alpha sweeps; report where the largest real part "
        "crosses zero and where the equilibrium ceases to exist; plot the locus.",
    )
    add_system_args(p)
    p.add_argument("--agent", required=True, help="the agent whose alpha is swept")
    p.add_argument("--kind", choices=("circling", "pure_shape", "rectilinear"), default="circling")
    p.add_argument("--k", type=int, default=None, help="pure-shape index k")
    p.add_argument("--range", default="-pi,pi", help='alpha range "lo,hi" (default "-pi,pi")')
    p.add_argument("--points", type=int, default=361, help="sweep points (default 361)")
    p.add_argument("--plot", type=Path, help="write the locus figure (PNG)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_locus)


def _run_locus(args: argparse.Namespace) -> int:
    import numpy as np

    from ..angles import parse_angle
    from ..continuation import sweep_alpha

    system = system_from_args(args)
    label = system.graph.label(system.graph.index(args.agent))
    parts = args.range.split(",")
    if len(parts) != 2:
        raise CBoptError(f"--range must be 'lo,hi', got {args.range!r}")
    lo, hi = (parse_angle(x) for x in parts)
    if not (hi > lo and args.points >= 2):
        raise CBoptError("--range needs lo < hi and --points >= 2")
    if args.kind == "pure_shape" and args.k is None:
        raise CBoptError("--kind pure_shape needs --k")
    eps = 1e-6 * (hi - lo)
    locus = sweep_alpha(
        system, label, np.linspace(lo + eps, hi - eps, args.points), kind=args.kind, k=args.k
    )
    if args.plot:
        from ..plotting import save_alpha_locus

        save_alpha_locus(locus, args.plot, current=system.alpha[system.graph.index(label)])
    if args.json:
        print_json(header(system) | {"locus": locus.as_dict()})
        return 0
    print(f"{args.kind} equilibrium, alpha_{label} in [{lo:.4f}, {hi:.4f}] ({args.points} points)")
    for e in locus.events:
        print(f"  {e.description}")
    if args.plot:
        print(f"figure: {args.plot}")
    return 0
