"""``cbopt linearize`` and ``cbopt lqr``: python-control models from the command line."""

from __future__ import annotations

import argparse
import math

import numpy as np

from .._limits import short_text
from ..angles import parse_angle, parse_number
from ..errors import CBoptError, ParameterError
from ..graph import parse_label
from .common import (
    add_system_args,
    check_angle,
    header,
    number,
    output_file,
    path_arg,
    print_json,
    system_from_args,
)

__all__ = [
    "EQUILIBRIUM_HELP",
    "add_linearize_parser",
    "add_lqr_parser",
    "chosen_equilibrium",
    "equilibrium_kind",
    "linear_summary",
]

EQUILIBRIUM_HELP = "circling (default), pure_shape:K (K = 0..m-1) or rectilinear"


# ------------------------------------------------------------------ shared
def equilibrium_kind(text: str) -> tuple[str, int | None]:
    """Argparse type of ``--equilibrium``: ``(kind, k)``.

    Examples
    --------
    >>> equilibrium_kind("pure_shape:2"), equilibrium_kind("circling")
    (('pure_shape', 2), ('circling', None))
    """
    kind, _, k = text.strip().partition(":")
    if kind in ("circling", "rectilinear") and not k:
        return kind, None
    if kind == "pure_shape" and k.strip().isdigit() and k.strip().isascii():
        return kind, int(k)
    raise argparse.ArgumentTypeError(f"expected {EQUILIBRIUM_HELP}, got {short_text(text)}")


def chosen_equilibrium(system, kind: str, k: int | None):
    """The existing equilibrium ``--equilibrium`` names, or a `ParameterError` saying why not."""
    from ..equilibria import circling, pure_shape, rectilinear

    if not system.graph.is_connected:
        raise ParameterError("give a connected graph (one cycle with its branches)")
    m = len(system.graph.components[0].cycle)
    if kind == "pure_shape" and not 0 <= k < m:
        raise ParameterError(f"pure_shape:{k}: K must be in 0..{m - 1} for an {m}-cycle")
    if kind == "pure_shape":
        eq = pure_shape(system, k)
    else:
        eq = circling(system) if kind == "circling" else rectilinear(system)
    if not eq.exists:
        name = kind if k is None else f"{kind}:{k}"
        raise ParameterError(f"the {name} equilibrium does not exist: {eq.reason}")
    return eq


def _agents(text: str | None, graph) -> list | None:
    """``--agent "4,5"``: the labels (checked against the graph), or None (every branch)."""
    if text is None:
        return None
    labels = [graph.label(graph.index(parse_label(t, " in --agent"))) for t in text.split(",")]
    return labels


def _pairs(values) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(values, dtype=complex)]


# ------------------------------------------------------------------ linearize
def add_linearize_parser(sub) -> None:
    p = sub.add_parser(
        "linearize",
        help="linear model at an equilibrium, as python-control would print it",
        description="Linearise the pure-shape dynamics at an equilibrium with exact CasADi "
        "Jacobians (alphas as inputs; cbopt.linear) and report the python-control state "
        "space: state names, A, poles, damping, natural frequencies, controllability.",
    )
    add_system_args(p)
    p.add_argument(
        "--equilibrium", type=equilibrium_kind, default=("circling", None), help=EQUILIBRIUM_HELP
    )
    p.add_argument(
        "--agent",
        help="input agents whose alpha perturbation drives the model, e.g. '4' or '4,5' "
        "(default: every branch agent)",
    )
    p.add_argument(
        "--time",
        choices=("tau", "t"),
        default="tau",
        help="rescaled time tau (default) or real time t at --rho-ref",
    )
    p.add_argument(
        "--rho-ref",
        type=number(0.0, 1e12, open_lo=True),
        default=1.0,
        help="reference arc length for real time (default 1)",
    )
    p.add_argument(
        "--save",
        type=path_arg,
        metavar="FILE.npz",
        help="write A, B, C, D, the signal names and the poles to an .npz file",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_linearize)


def linear_summary(lin, time: str, rho_ref: float) -> dict:
    """The JSON body of ``linearize``: the python-control view of a `Linearization`."""
    from ..linear import controllability, damping_table

    ss = lin.to_statespace(time, rho_ref)
    table = damping_table(lin, time, rho_ref)
    ctrb = controllability(lin)
    return {
        "states": list(lin.states),
        "inputs": list(lin.inputs),
        "outputs": list(lin.outputs),
        "A": np.asarray(ss.A).tolist(),
        "B": np.asarray(ss.B).tolist(),
        "C": np.asarray(ss.C).tolist(),
        "D": np.asarray(ss.D).tolist(),
        "poles": _pairs(table.poles),
        "damping": table.zeta.tolist(),
        "natural_frequency": table.wn.tolist(),
        "time_constant": table.time_constant.tolist(),
        "controllable": ctrb.controllable,
        "controllability": ctrb.as_dict(),
        "time": time,
        "rho_ref": rho_ref,
        "name": ss.name,
    }


def _save_linear(path, body: dict) -> None:
    """``--save``: A, B, C, D, the signal names, the poles (complex) and the time unit."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        np.savez(
            fh,
            **{k: np.asarray(body[k], dtype=float) for k in ("A", "B", "C", "D")},
            **{k: np.array(body[k], dtype=str) for k in ("states", "inputs", "outputs")},
            poles=np.array([complex(re, im) for re, im in body["poles"]]),
            time=np.array(body["time"]),
        )


def _run_linearize(args: argparse.Namespace) -> int:
    from ..linear import linearize

    save = output_file(args.save, "--save", (".npz",), ".npz")
    system = system_from_args(args)
    eq = chosen_equilibrium(system, *args.equilibrium)
    try:
        lin = linearize(eq, inputs=_agents(args.agent, system.graph))
    except CBoptError:
        raise
    except ValueError as exc:  # no shape state, repeated input, ...
        raise ParameterError(str(exc)) from None
    body = linear_summary(lin, args.time, args.rho_ref)
    body["equilibrium"] = {"kind": eq.kind, "k": eq.k, "tau": eq.tau}
    if save:
        _save_linear(save, body)
        body["file"] = str(save)
    if args.json:
        print_json(header(system) | body)
        return 0
    print(f"graph {system.graph.to_string()}: {eq.kind}" + ("" if eq.k is None else f" k={eq.k}"))
    print(f"states: {', '.join(body['states'])}")
    print(f"inputs: {', '.join(body['inputs']) or '(none)'}")
    print(f"A ({args.time}):")
    for row in body["A"]:
        print("    " + " ".join(f"{v:+.6f}" for v in row))
    print(f"poles ({args.time}):          damping   natural frequency")
    for (re, im), z, w in zip(
        body["poles"], body["damping"], body["natural_frequency"], strict=True
    ):
        print(f"    {re:+.6f} {im:+.6f}j   {z:+.4f}   {w:.6f}")
    print(f"controllable: {body['controllable']} (rank {body['controllability']['rank']} of "
          f"{len(body['states'])})")  # fmt: skip
    if save:
        print(f"saved: {save}")
    return 0


# ------------------------------------------------------------------ lqr
def add_lqr_parser(sub) -> None:
    p = sub.add_parser(
        "lqr",
        help="hold a branch agent's station by LQR feedback on its alpha",
        description="Design the LQR feedback alpha_b = alpha* + gain . (x_b - x_b*) that "
        "holds a branch agent at a circling station (stable or not at constant alpha) on "
        "its linearised block (python-control lqr), and check it on the nonlinear model "
        "against the open loop.",
    )
    add_system_args(p)
    p.add_argument("--agent", required=True, help="the branch agent to hold")
    p.add_argument(
        "--lag",
        help="station: lag behind the agent's target, e.g. '200deg' (default: its current "
        "circling station)",
    )
    p.add_argument(
        "--design",
        choices=("shape", "heading"),
        default="shape",
        help="LQR on (theta, rho_tilde) (shape, default) or with the heading lag (heading)",
    )
    p.add_argument("--q", help="diagonal of Q, e.g. '1,1' (default identity)")
    p.add_argument("--r", type=number(0.0, open_lo=True), default=1.0, help="R (default 1)")
    p.add_argument(
        "--t-final",
        type=number(0.0, 1e5, open_lo=True),
        default=60.0,
        help="nonlinear check: simulated time (default 60)",
    )
    p.add_argument(
        "--perturbation",
        default="0.02,0.02",
        help="nonlinear check: start off the station by 'd_theta,d_rho_tilde' (default 0.02,0.02)",
    )
    p.add_argument(
        "--tol",
        type=number(0.0, open_lo=True),
        default=1e-3,
        help="station error that counts as held (default 1e-3)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_lqr)


def _numbers(text: str, count: int | None, flag: str) -> list[float]:
    values = [parse_number(v) for v in text.split(",")]
    if count is not None and len(values) != count:
        raise ParameterError(f"{flag} needs {count} numbers, got {short_text(text)}")
    if not all(math.isfinite(v) for v in values):
        raise ParameterError(f"{flag} needs finite numbers, got {short_text(text)}")
    return values


def _run_lqr(args: argparse.Namespace) -> int:
    from ..equilibria import circling
    from ..steering import hold_station

    system = system_from_args(args)
    graph = system.graph
    label = graph.label(graph.index(parse_label(args.agent, " in --agent")))
    if graph.tier[graph.index(label)] == 0:
        raise ParameterError(f"--agent {label} is on the cycle: give a branch agent")
    if args.lag is None:
        eq = circling(system)
        if not eq.exists:
            raise ParameterError(f"no circling equilibrium to take the station from: {eq.reason}")
        lag = eq.stations[label].lag
    else:
        lag = check_angle(parse_angle(args.lag), "--lag")
    nq = 2 if args.design == "shape" else 3
    q = None if args.q is None else np.diag(_numbers(args.q, nq, "--q"))
    if q is not None and np.any(np.diag(q) < 0):
        raise ParameterError("--q needs a non-negative diagonal")
    d_theta, d_rho = _numbers(args.perturbation, 2, "--perturbation")
    res = hold_station(
        system, label, lag, design=args.design, q=q, r=args.r, t_final=args.t_final,
        perturbation=(d_theta, d_rho), tol=args.tol,
    )  # fmt: skip
    if args.json:
        print_json(header(system) | {"agent": label, "lqr": res.as_dict()})
        return 0 if res.success else 1
    st = res.station
    print(f"agent {label} held {math.degrees(st.lag):.2f} deg behind agent {st.pursues} "
          f"(alpha* = {math.degrees(st.alpha):.4f} deg, margin at constant alpha "
          f"{st.margin:+.4g})")  # fmt: skip
    print(f"design {res.design}: gain {', '.join(f'{g:+.6f}' for g in res.gain)}")
    cl = ", ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in res.closed_loop_poles)
    print(f"closed-loop poles (tau): {cl}")
    hp = ", ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in res.heading_poles)
    print(f"with the heading lag: {hp}")
    print(f"nonlinear check: {res.message}")
    return 0 if res.success else 1
