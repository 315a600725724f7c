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
    if not (args.tol > 0 and args.rho_ref > 0):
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
