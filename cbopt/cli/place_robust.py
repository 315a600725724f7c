"""``cbopt place --alpha-error D`` / ``--u-max U``: robust placement of one agent."""

from __future__ import annotations

import argparse
import math

from ..angles import parse_angle
from ..errors import CBoptError
from .common import count, header, number, print_json

__all__ = ["add_robust_args", "run_robust", "wants_robust"]


def add_robust_args(p: argparse.ArgumentParser) -> None:
    """The robust-placement flags of ``cbopt place``."""
    p.add_argument(
        "--alpha-error",
        metavar="D",
        help="maximise the worst-case margin over alpha in [alpha - D, alpha + D] (one "
        "--add; radians, 'deg' suffix for degrees)",
    )
    p.add_argument(
        "--u-max",
        type=number(0, open_lo=True),
        metavar="U",
        help="bound on the steady turn rate |u| (rad per unit time at unit speed; one --add)",
    )
    p.add_argument(
        "--rho-ref",
        type=number(0, open_lo=True),
        default=1.0,
        metavar="L",
        help="reference arc length on the station, the scale --u-max is judged at (default 1)",
    )
    p.add_argument(
        "--lag-tolerance",
        default="0",
        metavar="T",
        help="with --alpha-error: allowed station error, giving alpha room (default 0: exact)",
    )
    p.add_argument(
        "--alpha-samples",
        type=count(2, 1000),
        default=9,
        metavar="K",
        help="alpha errors sampled over [-D, D], ends included (default 9)",
    )


def wants_robust(args: argparse.Namespace) -> bool:
    """Whether ``cbopt place`` was asked for a robust placement."""
    return args.alpha_error is not None or args.u_max is not None


def run_robust(args: argparse.Namespace, system, adds, fixed, margin, sep) -> int:
    """Place the one ``--add`` agent robustly; print as ``cbopt place`` does.

    `adds`, `fixed`, `margin` and `sep` are ``cbopt place``'s checked ``--add``,
    ``--parent``, ``--min-margin`` and ``--min-separation``.
    """
    from ..placement.robust import place_robust

    if args.coverage is not None or len(adds) != 1 or sep != 0:
        raise CBoptError(
            "--alpha-error and --u-max place one agent: give exactly one --add (no "
            "--coverage, no --min-separation)"
        )
    label, lag, behind = adds[0]
    result = place_robust(
        system,
        label,
        lag,
        alpha_error=parse_angle(args.alpha_error or "0"),
        behind=behind,
        parents=[fixed[label]] if label in fixed else None,
        min_margin=margin,
        u_max=args.u_max,
        rho_ref=args.rho_ref,
        lag_tolerance=parse_angle(args.lag_tolerance),
        samples=args.alpha_samples,
    )
    out = result.as_dict()
    if args.json:
        print_json(out | {"collective": header(result.system)})
        return 0 if result.success else 1
    print(("placed: " if result.success else "infeasible: ") + result.message)
    a = out["agents"][label]
    print(
        f"  agent {label} -> {a['pursues']}: alpha {math.degrees(a['alpha']):.4f} deg, "
        f"lag {math.degrees(a['lag']):.4f} deg behind the reference, margin {a['margin']:+.4f}"
    )
    r = out["robust"]
    print(
        f"  alpha error +-{math.degrees(r['alpha_error']):.4f} deg: worst-case margin "
        f"{r['worst_margin']:+.4f} at alpha {math.degrees(r['worst_alpha']):.4f} deg "
        f"(nominal {r['nominal_margin']:+.4f}; {r['samples']} samples)"
    )
    n = r["nominal_optimum"]
    nw = (
        "n/a (its interval leaves the range)"
        if n["worst_margin"] is None
        else (f"{n['worst_margin']:+.4f}")
    )
    print(
        f"  nominal optimum: -> {n['pursues']}, alpha {math.degrees(n['alpha']):.4f} deg, "
        f"margin {n['margin']:+.4f}, worst-case {nw}"
    )
    bound = "" if r["u_max"] is None else f" <= u_max {r['u_max']:g}"
    print(f"  steady turn rate {r['steady_turn_rate']:.6g}{bound} (rho_ref {r['rho_ref']:g})")
    s = out["solver"]
    print(f"  solver: {s['status']}, {s['iterations']} iterations, {s['time']:.3f} s")
    return 0 if result.success else 1
