"""``cbopt equilibria`` and ``cbopt stability``."""

from __future__ import annotations

import argparse
import math

from .._limits import check_memory, short_text
from ..errors import CBoptError, TooLargeError
from ..graph import parse_label
from .common import (
    FIGURE_SUFFIXES,
    REPORT_SUFFIXES,
    add_system_args,
    check_angle,
    count,
    header,
    number,
    output_file,
    output_folder,
    path_arg,
    print_json,
    system_from_args,
)

__all__ = [
    "MAX_LOCUS_POINTS",
    "REPORT_LOCUS_POINTS",
    "WORK_LIMIT",
    "add_equilibria_parser",
    "add_locus_parser",
    "add_periodic_parser",
    "add_stability_parser",
]

MAX_LOCUS_POINTS = 20_000
"""Most ``locus --points`` (each is an equilibrium and its spectrum)."""
REPORT_LOCUS_POINTS = 181
"""Alpha values of each branch agent's locus in ``stability --report``."""
WORK_LIMIT = 600.0
"""Longest estimated run (seconds) ``stability`` and ``locus`` start; see `_spectrum_seconds`."""


def _spectrum_seconds(n: int) -> float:
    """Estimated time of one equilibrium's spectrum for n agents (`cbopt.stability`).

    Measured on a 2-core machine: 0.6 ms for 4 agents, 0.3 s for 50, 2 s for 100,
    6.5 s for 200 (about ``n^2.5``).
    """
    return 6e-4 * max(1.0, n / 4) ** 2.5


def _check_work(spectra: int, n: int, what: str, hint: str) -> None:
    """Refuse a request of `spectra` spectra of `n` agents estimated over `WORK_LIMIT`."""
    seconds = spectra * _spectrum_seconds(n)
    if seconds > WORK_LIMIT:
        raise TooLargeError(
            f"{what}: {spectra} spectra of {n} agents would take about {seconds / 60:.0f} min "
            f"(~{_spectrum_seconds(n):.2g} s each; at most {WORK_LIMIT / 60:.0f} min); {hint}"
        )


# -------------------------------------------------------- equilibria, stability
def add_equilibria_parser(sub) -> None:
    p = sub.add_parser(
        "equilibria",
        help="rectilinear, circling and pure-shape equilibria",
        description="Existence and values of every special solution of every component "
        "(the paper's Props 3.1 and 3.2 with their corrected conditions, stated in the "
        "docs' theory chapter): "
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
        type=number(0.0, 1.0, open_lo=True),
        default=1e-8,
        help="real parts within tol of 0 are marginal (default 1e-8)",
    )
    p.add_argument(
        "--rho-ref",
        type=number(0.0, 1e12, open_lo=True),
        default=1.0,
        help="reference arc length for real-time eigenvalues (default 1)",
    )
    p.add_argument(
        "--report", type=path_arg, help="write a Markdown report (.md, figures beside it)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_stability)


def _run_stability(args: argparse.Namespace) -> int:
    from ..stability import stability_all

    report = output_file(args.report, "--report", REPORT_SUFFIXES, ".md")
    system = system_from_args(args)
    g = system.graph
    spectra = sum(len(c.cycle) + 2 for c in g.components)
    if report:  # the report adds a locus sweep per branch agent
        spectra += REPORT_LOCUS_POINTS * sum(t > 0 for t in g.tier)
    _check_work(spectra, g.n, f"stability of {g.n} agents", "analyse a smaller collective")
    pairs = stability_all(system, tol=args.tol, rho_ref=args.rho_ref)
    if report:
        from .._progress import progress_reporter
        from ..report import write_stability_report

        progress = progress_reporter(f"figures of {report.name}", "figure", lines=not args.json)
        write_stability_report(
            system, pairs, report, locus_points=REPORT_LOCUS_POINTS, progress=progress
        )
    entries = [r.as_dict() if r is not None else e.as_dict() for e, r in pairs]
    if args.json:
        out = header(system) | {"equilibria": entries}
        if report:
            out["report"] = str(report)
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
    if report:
        print(f"report: {report}")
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
    p.add_argument(
        "--rho0",
        type=number(0.0, open_lo=True),
        default=None,
        help="start rho_tilde of the orbit (> 0)",
    )
    p.add_argument("--portrait", type=path_arg, help="write the phase portrait (PNG, PDF or SVG)")
    p.add_argument("--figures", type=path_arg, help="write the paper's Figs 3a, 3b, 4 here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_periodic)


def _run_periodic(args: argparse.Namespace) -> int:
    from ..angles import parse_angle
    from ..periodic import centre, orbit_through, phase_portrait

    portrait = output_file(args.portrait, "--portrait", FIGURE_SUFFIXES, ".png")
    figures = output_folder(args.figures, "--figures")
    system = system_from_args(args)
    g = system.graph
    label = g.labels[-1] if args.agent is None else g.label(g.index(parse_label(args.agent)))
    b = g.index(label)
    ref = g.components[0].reference
    sign = 1 if math.sin(system.alpha[b]) > 0 else -1
    c = centre(system.alpha[ref], sign)
    theta0 = math.pi / 2 + 0.3
    if args.theta0 is not None:
        theta0 = check_angle(parse_angle(args.theta0), "--theta0")
    rho0 = args.rho0 if args.rho0 is not None else (c.rho_tilde if c else 1.0)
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
    if portrait:
        from ..plotting import save_phase_portrait

        files.append(
            save_phase_portrait(
                phase_portrait(system, label),
                portrait,
                title=f"agent {label}, alpha = {sign:+d} pi/2",
            )
        )
    if figures:
        from ..paper import periodic_figures

        files.extend(periodic_figures(figures))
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
    p.add_argument(
        "--k", type=count(0), default=None, help="pure-shape index k (0..m-1, m the cycle length)"
    )
    p.add_argument(
        "--range",
        default="-pi,pi",
        help='alpha range "lo,hi", at most one turn (default "-pi,pi")',
    )
    p.add_argument(
        "--points",
        type=count(2, MAX_LOCUS_POINTS),
        default=361,
        help=f"sweep points (default 361, at most {MAX_LOCUS_POINTS})",
    )
    p.add_argument("--plot", type=path_arg, help="write the locus figure (PNG, PDF or SVG)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_locus)


def _alpha_range(text: str) -> tuple[float, float]:
    """``--range "lo,hi"``: lo < hi, at most one turn (alpha is 2 pi-periodic)."""
    from ..angles import parse_angle

    parts = text.split(",")
    if len(parts) != 2:
        raise CBoptError(f"--range must be 'lo,hi', got {short_text(text)}")
    lo, hi = (check_angle(parse_angle(x), "--range") for x in parts)
    if not hi > lo:
        raise CBoptError(f"--range needs lo < hi, got {short_text(text)}")
    if hi - lo > 2 * math.pi * (1 + 1e-12):
        raise CBoptError(
            f"--range {short_text(text)} spans {math.degrees(hi - lo):.6g} deg: alpha is "
            "2 pi-periodic, give at most one turn (e.g. -pi,pi)"
        )
    return lo, hi


def _check_locus(system, args) -> None:
    """Refuse a pure-shape index the cycle does not have, or a sweep too large to hold."""
    m = len(system.graph.components[0].cycle)
    if args.k is not None and args.kind != "pure_shape":
        raise CBoptError("--k is the pure-shape index: use it with --kind pure_shape")
    if args.kind == "pure_shape":
        if args.k is None:
            raise CBoptError(f"--kind pure_shape needs --k (0..{m - 1} on a {m}-agent cycle)")
        if args.k >= m:
            raise CBoptError(
                f"--k {args.k}: a {m}-agent cycle has pure-shape equilibria k = 0..{m - 1}"
            )
    dim = 2 * system.n + 2
    check_memory(args.points * (48 * dim + 4000), f"--points {args.points}", "ask for fewer")
    _check_work(args.points, system.n, f"--points {args.points}", "ask for fewer --points")


def _run_locus(args: argparse.Namespace) -> int:
    import numpy as np

    from ..continuation import sweep_alpha

    plot = output_file(args.plot, "--plot", FIGURE_SUFFIXES, ".png")
    system = system_from_args(args)
    label = system.graph.label(system.graph.index(parse_label(args.agent)))
    lo, hi = _alpha_range(args.range)
    _check_locus(system, args)
    eps = 1e-6 * (hi - lo)
    locus = sweep_alpha(
        system, label, np.linspace(lo + eps, hi - eps, args.points), kind=args.kind, k=args.k
    )
    if not locus.exists.any():
        raise CBoptError(_nowhere(system, locus, lo, hi))
    if plot:
        from ..plotting import save_alpha_locus

        save_alpha_locus(locus, plot, current=system.alpha[system.graph.index(label)])
    if args.json:
        print_json(header(system) | {"locus": locus.as_dict()})
        return 0
    print(f"{args.kind} equilibrium, alpha_{label} in [{lo:.4f}, {hi:.4f}] ({args.points} points)")
    for e in locus.events:
        print(f"  {e.description}")
    if plot:
        print(f"figure: {plot}")
    return 0


def _nowhere(system, locus, lo: float, hi: float) -> str:
    """Why a sweep found its equilibrium nowhere (the reason at its first point)."""
    from ..continuation import equilibrium_at

    name = locus.kind + ("" if locus.k is None else f" k={locus.k}")
    first = equilibrium_at(system, locus.label, float(locus.alphas[0]), locus.kind, locus.k)
    return (
        f"the {name} equilibrium exists nowhere on alpha_{locus.label} in [{lo:.4g}, {hi:.4g}] "
        f"({first.reason}): sweep another agent, --kind or --k"
    )
