"""``cbopt robust``: a Monte-Carlo robustness study of one station."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import CBoptError
from .common import add_system_args, count, number, print_json, system_from_args

__all__ = ["add_parser"]


def _levels(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--noise takes numbers (rad), e.g. 0.05 or 0,0.05,0.1; got {text!r}"
        ) from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError("--noise levels must be >= 0 (rad)")
    return values


def _speeds(text: str | None, n: int) -> list[float] | None:
    """``--speed``: None (unit), one number for all, or one per agent (> 0)."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise CBoptError(f"--speed takes numbers, e.g. 1.2 or 1,1.1,0.9,1; got {text!r}") from None
    if len(values) == 1:
        values *= n
    if len(values) != n or not all(0 < v < float("inf") for v in values):
        raise CBoptError(f"--speed needs one or {n} finite speeds > 0, got {text!r}")
    return values


def add_parser(sub) -> None:
    p = sub.add_parser(
        "robust",
        help="Monte-Carlo robustness of a station on non-ideal agents",
        description="Runs of the station under turn-rate saturation, bearing noise and "
        "alpha/mu errors through the study runner (resumable), with the fraction of runs "
        "that hold the station (95 %% Wilson intervals), the worst lag error, the collision "
        "fraction and the peak |u|, beside the exact small-signal sensitivities.",
    )
    add_system_args(p)
    p.add_argument("--equilibrium", default="circling", help="circling or pure_shape_k<k>")
    p.add_argument("--u-max", type=number(0.0), default=0.0, help="turn-rate limit (0: none)")
    p.add_argument("--saturation", choices=("smooth", "hard"), default="hard")
    p.add_argument(
        "--noise", type=_levels, default=[0.0], help="noise level(s) (rad), comma-separated"
    )
    p.add_argument("--noise-dt", type=number(0.0, open_lo=True), default=0.5)
    p.add_argument(
        "--alpha-error", type=number(0.0), default=0.0, help="alpha errors in [-D, D] (rad)"
    )
    p.add_argument("--mu-error", type=number(0.0, 0.99), default=0.0, help="relative mu errors")
    p.add_argument(
        "--speed",
        default=None,
        help="speeds: one number or a list in agent order (default 1; the small-signal "
        "analysis is refused for other speeds)",
    )
    p.add_argument("--runs", type=count(1, 100_000), default=20)
    p.add_argument("--tol", type=number(0.0, open_lo=True), default=0.1)
    p.add_argument("--t-final", type=number(0.0, 1e5, open_lo=True), default=60.0)
    p.add_argument("--transient", type=number(0.0), default=30.0)
    p.add_argument(
        "--results",
        type=Path,
        default=Path("results/robust"),
        help="folder of the study file and its store; a rerun resumes (default results/robust)",
    )
    p.add_argument("--executor", choices=("serial", "process", "dask"), default="serial")
    p.add_argument("--scheduler", default=None, help="a running Dask scheduler's address")
    p.add_argument("--workers", type=count(1, 1024), default=None)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from ..robust.study import robust_study

    if args.transient >= args.t_final:
        raise CBoptError("--transient must be shorter than --t-final")
    system = system_from_args(args)
    speed = _speeds(args.speed, system.n)
    options = {
        "u_max": args.u_max,
        "saturation": args.saturation,
        "noise_dt": args.noise_dt,
        "alpha_error": args.alpha_error,
        "mu_error": args.mu_error,
        "tol": args.tol,
        "t_final": args.t_final,
        "transient": args.transient,
        **({"speed": speed} if speed is not None else {}),
    }
    executor = "dask" if args.scheduler else args.executor
    out = robust_study(
        system, args.equilibrium, args.noise, args.runs, options, args.results,
        executor=executor, scheduler=args.scheduler, workers=args.workers,
    )  # fmt: skip
    if args.json:
        print_json(out)
        return 0
    for lv in out["levels"]:
        w = lv["within"]
        print(
            f"noise {lv['noise']:g}: {w['fraction']:.2f} of {w['runs']} runs hold "
            f"[{w['low']:.2f}, {w['high']:.2f}], collide {lv['collided']['fraction']:.2f}, "
            f"worst lag error {lv['worst_lag_error']:.3g} rad, peak |u| {lv['peak_u']:.3g}"
        )
    _print_small_signal(out.get("small_signal"))
    return 0


def _print_small_signal(small: dict | None) -> None:
    """The first-order answer beside the Monte-Carlo one (text output)."""
    if not small:
        return
    if "max_real_tau" in small:
        print(f"small signal: max Re(eigenvalue) {small['max_real_tau']:.4g} (per unit tau)")
    for agent, ends in small.get("stable_alpha_interval", {}).items():
        low, high = (_end(x) for x in ends)
        print(f"  agent {agent}: stays stable for alpha errors in [{low}, {high}] rad")


def _end(x: float) -> str:
    """An end of a stable alpha-error interval; the search stops at +-REACH rad."""
    from ..robust.sensitivity import REACH

    return f"{x:+.4g}" + (" (search limit)" if abs(x) >= REACH - 1e-9 else "")
