"""``cbopt map``: stability maps of any graph over any two parameters."""

from __future__ import annotations

import argparse
import time

import numpy as np

from ..errors import ParameterError
from .common import (
    FIGURE_SUFFIXES,
    add_system_args,
    header,
    number,
    output_file,
    path_arg,
    print_json,
    system_from_args,
)

__all__ = ["MAX_MAP_AGENTS", "add_map_parser"]

MAX_MAP_AGENTS = 200
"""Largest graph ``map`` takes (its kernel holds every agent's exact Jacobian)."""


def add_map_parser(sub) -> None:
    p = sub.add_parser(
        "map",
        help="stability map of any graph over any two parameters",
        description="Existence and linear stability of one equilibrium on a grid of two "
        "parameters (any agent's alpha or mu, or a sum of alphas), from exact CasADi "
        "Jacobians in one compiled, mapped kernel; verdict regions are drawn with the "
        "closed-form boundary where one is known (the Prop 4.1 plane).",
    )
    add_system_args(p)
    p.add_argument(
        "--x",
        required=True,
        metavar="NAME=LO:HI:COUNT",
        help='x axis, e.g. "alpha.3=-pi:pi:201" or "alpha.1+alpha.2=0:2*pi:101" (a sum '
        'shifts its terms equally) or "mu.2=0.1:2:11"',
    )
    p.add_argument("--y", required=True, metavar="NAME=LO:HI:COUNT", help="y axis, as --x")
    p.add_argument(
        "--equilibrium",
        default="circling",
        help="circling (default), pure_shape:K (K = 0..m-1) or rectilinear (point by point)",
    )
    p.add_argument(
        "--hold",
        metavar="SUM",
        help='keep a sum of alphas at its given value, e.g. "alpha.1+alpha.2+alpha.3" (the '
        "held agents no axis moves absorb the change equally)",
    )
    p.add_argument(
        "--tol",
        type=number(0.0, 1.0),
        default=1e-8,
        help="real parts within tol of 0 are marginal (default 1e-8)",
    )
    p.add_argument("--plot", type=path_arg, help="write the map figure (PNG, PDF or SVG)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_map)


def _hold(text: str | None, graph) -> tuple:
    if text is None:
        return ()
    from ..param_map import parse_axis

    axis = parse_axis(f"{text}=0:1:2", graph, "--hold")
    if axis.kind != "alpha" or len(axis.labels) < 2:
        raise ParameterError(f"--hold {text!r}: hold a sum of two or more alphas")
    return axis.labels


def _run_map(args: argparse.Namespace) -> int:
    from ..param_map import param_map, parse_axis, prop41_boundary

    plot = output_file(args.plot, "--plot", FIGURE_SUFFIXES, ".png")
    system = system_from_args(args)
    if system.n > MAX_MAP_AGENTS:
        raise ParameterError(f"map takes at most {MAX_MAP_AGENTS} agents, got {system.n}")
    x = parse_axis(args.x, system.graph, "--x")
    y = parse_axis(args.y, system.graph, "--y")
    start = time.perf_counter()
    pm = param_map(
        system, x, y, equilibrium=args.equilibrium, hold=_hold(args.hold, system.graph),
        tol=args.tol,
    )  # fmt: skip
    elapsed = time.perf_counter() - start
    boundary = prop41_boundary(pm)
    if plot:
        from ..plotting import save_stability_map

        gx, gy = np.meshgrid(x.values, y.values)
        save_stability_map(
            gx.ravel(), gy.ravel(), pm.labels().ravel().tolist(),
            [None if np.isnan(v) else float(v) for v in pm.max_real.ravel()], plot,
            xlabel=x.name, ylabel=y.name, title=f"{system.graph.to_string()} {pm.equilibrium}",
            boundary=boundary,
        )  # fmt: skip
    if args.json:
        out = header(system) | pm.as_dict()
        out["closed_form_boundary"] = None if boundary is None else boundary[1]
        out["elapsed_s"] = elapsed
        if plot:
            out["plot"] = str(plot)
        print_json(out)
        return 0
    n_pts = x.values.size * y.values.size
    print(
        f"graph {system.graph.to_string()}, {pm.equilibrium}: {y.values.size} x "
        f"{x.values.size} = {n_pts} points ({'compiled' if pm.compiled else 'interpreted'}, "
        f"{elapsed:.2f} s)"
    )
    held = f"; held {args.hold}" if args.hold else ""
    print(f"x: {x.name} in [{x.values[0]:g}, {x.values[-1]:g}]; y: {y.name} in "
          f"[{y.values[0]:g}, {y.values[-1]:g}]{held}")  # fmt: skip
    print("verdicts: " + ", ".join(f"{k} {v}" for k, v in pm.counts.items()))
    if boundary is not None:
        print(f"closed-form boundary: {boundary[1]}")
    if plot:
        print(f"figure: {plot}")
    return 0
