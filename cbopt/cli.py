"""The ``cbopt`` command line.

Every command takes ``--help``; most take ``--json`` and then print exactly one
JSON object on stdout. Bad input exits with code 2 and a one-line message on
stderr (no traceback).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .angles import parse_angle_list, parse_number
from .errors import CBoptError
from .graph import PursuitGraph
from .system import CBSystem

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr with exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"cbopt: error: {message}\n")


def _add_system_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--graph",
        required=True,
        help='pursuit graph, "i>j" arcs: agent i pursues agent j, e.g. "1>2,2>3,3>1,4>1"',
    )
    p.add_argument(
        "--alpha",
        required=True,
        help='bearing angles: "1=pi/3,2=4*pi/3,..." or a list in agent order; '
        "numbers are radians, 'deg' suffix for degrees",
    )
    p.add_argument("--mu", default="1", help="CB gain: one number for all agents, or '1=0.5,2=1'")


def system_from_args(args: argparse.Namespace) -> CBSystem:
    """Build the `CBSystem` named by ``--graph``, ``--alpha`` and ``--mu``."""
    graph = PursuitGraph.from_string(args.graph)
    alpha = parse_angle_list(args.alpha, graph.labels)
    if "=" in args.mu or "," in args.mu:
        mu = parse_angle_list(args.mu, graph.labels, parse=parse_number, name="mu")
    else:
        mu = {label: parse_number(args.mu) for label in graph.labels}
    return CBSystem(
        graph, tuple(alpha[lab] for lab in graph.labels), tuple(mu[lab] for lab in graph.labels)
    )


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _print_json(obj) -> None:
    print(json.dumps(_jsonable(obj), indent=2))


# ----------------------------------------------------------------- simulate
def _simulate_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a collective and say what it does",
        description="Simulate the full CB pursuit model from a seeded start, classify the "
        "outcome (rectilinear, circling, pure_shape, periodic, collision, undetermined) and "
        "optionally plot or animate it.",
    )
    _add_system_args(p)
    p.add_argument("--t-final", type=float, default=200.0, help="simulated time (default 200)")
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="output samples (default 10 per unit time, at least 200)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random start (default 0)")
    p.add_argument(
        "--start",
        choices=("random", "manifold"),
        default="random",
        help="generic random start, or random positions on the CB manifold",
    )
    p.add_argument("--method", choices=("cvodes", "rk"), default="cvodes")
    p.add_argument("--rtol", type=float, default=1e-8)
    p.add_argument("--atol", type=float, default=1e-10)
    p.add_argument(
        "--collision-distance",
        type=float,
        default=1e-3,
        help="an arc this short is a collision (default 1e-3)",
    )
    p.add_argument(
        "--event",
        action="append",
        default=[],
        metavar="EVENT",
        help='schedule event, repeatable: "40:join 5>4 alpha=pi/6", "60:lose 2", '
        '"60:leave 2 retarget=target"',
    )
    p.add_argument("--plot", type=Path, help="write a trajectory figure (PNG)")
    p.add_argument("--animate", type=Path, help="write an animation (GIF)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_simulate)


def _run_simulate(args: argparse.Namespace) -> int:
    from .classify import classify
    from .initial import manifold_state, random_state
    from .schedule import parse_event, simulate_schedule

    system = system_from_args(args)
    if not (math.isfinite(args.t_final) and args.t_final > 0):
        raise CBoptError("--t-final must be a positive number")
    samples = args.samples or max(200, round(10 * args.t_final) + 1)
    if samples < 2:
        raise CBoptError("--samples must be at least 2")
    timepts = np.linspace(0.0, args.t_final, samples)
    if args.start == "random":
        x0 = random_state(system.graph, seed=args.seed)
    else:
        x0 = manifold_state(system, seed=args.seed)
    events = [parse_event(e) for e in args.event]
    options = {
        "method": args.method,
        "rtol": args.rtol,
        "atol": args.atol,
        "collision_distance": args.collision_distance,
    }
    start = time.perf_counter()
    run = simulate_schedule(system, x0, timepts, events, **options)
    traj = run.final
    outcome = classify(traj)
    elapsed = time.perf_counter() - start
    if args.plot:
        from .plotting import save_trajectory_figure

        save_trajectory_figure(traj, args.plot, outcome=outcome)
    if args.animate:
        from .plotting import animate_trajectory

        animate_trajectory(traj, args.animate)
    g = traj.graph
    summary = {
        "graph": g.to_string(),
        "alpha": dict(zip(g.labels, traj.system.alpha, strict=True)),
        "mu": dict(zip(g.labels, traj.system.mu, strict=True)),
        "seed": args.seed,
        "outcome": outcome.kind,
        "outcome_message": outcome.message,
        "outcome_numbers": outcome.numbers,
        "status": run.status,
        "message": run.message,
        "t_final": traj.t_final,
        "collision": None if run.collision is None else run.collision.as_dict(),
        "events": [repr(e) for e in run.events],
        "final_state": {lab: traj.states[-1, i].tolist() for i, lab in enumerate(g.labels)},
        "shape": {
            lab: {
                "pursues": g.label(g.targets[i]),
                "kappa": float(traj.kappa[-1, i]),
                "theta": float(traj.theta[-1, i]),
                "rho": float(traj.rho[-1, i]),
            }
            for i, lab in enumerate(g.labels)
        },
        "elapsed_s": elapsed,
    }
    if args.json:
        _print_json(summary)
        return 0
    print(
        f"graph {summary['graph']}, {g.n} agents, simulated to t = {traj.t_final:g} "
        f"({elapsed:.2f} s)"
    )
    print(f"status: {run.status}: {run.message}")
    print(f"outcome: {outcome.kind}: {outcome.message}")
    if args.plot:
        print(f"figure: {args.plot}")
    if args.animate:
        print(f"animation: {args.animate}")
    return 0


# --------------------------------------------------------------------- demo
def _demo_parser(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="simulate the paper's four Fig 2 scenarios and write figures",
        description="Simulate the four scenarios of the paper's Fig 2 (rectilinear, circling, "
        "spiral, periodic) from seeded random starts, print what each does, and write "
        "figures under results/demo/.",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/demo"),
        help="output folder (default results/demo)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    p.add_argument("--t-final", type=float, default=200.0, help="simulated time (default 200)")
    p.add_argument(
        "--plot-time",
        type=float,
        default=60.0,
        help="time span drawn in the figures (default 60; the outcome uses --t-final)",
    )
    p.add_argument("--no-animation", action="store_true", help="skip the GIF")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .demo import FIG2, run_scenario
    from .plotting import animate_trajectory, fig2_panel, save_trajectory_figure

    start = time.perf_counter()
    results = []
    for sc in tqdm(FIG2, desc="Fig 2 scenarios", disable=args.json, leave=False):
        results.append(run_scenario(sc, seed=args.seed, t_final=args.t_final))
    files = []
    shown = [r.trajectory.window(0.0, min(args.plot_time, r.trajectory.t_final)) for r in results]
    for r, traj in zip(results, shown, strict=True):
        path = args.out / f"fig2{r.scenario.key}.png"
        title = f"Fig 2{r.scenario.key}: {r.scenario.title}"
        files.append(save_trajectory_figure(traj, path, outcome=r.outcome, title=title))
    titles = [f"{r.scenario.title}: {r.outcome.kind}" for r in results]
    files.append(fig2_panel(shown, titles, args.out / "fig2.png"))
    if not args.no_animation:
        files.append(animate_trajectory(shown[-1], args.out / "fig2d.gif", tail=30.0))
    elapsed = time.perf_counter() - start
    if args.json:
        _print_json(
            {
                "scenarios": [r.as_dict() for r in results],
                "files": [str(f) for f in files],
                "elapsed_s": elapsed,
            }
        )
        return 0
    for r in results:
        mark = (
            "as the paper says"
            if r.outcome.kind == r.scenario.expected
            else (f"expected {r.scenario.expected}")
        )
        print(f"Fig 2{r.scenario.key} ({r.scenario.title}): {r.outcome.kind} ({mark})")
        print(f"    {r.outcome.message}")
    print(f"figures in {args.out}/: {', '.join(f.name for f in files)} ({elapsed:.1f} s)")
    return 0


# -------------------------------------------------------- equilibria, stability
def _equilibria_parser(sub) -> None:
    p = sub.add_parser(
        "equilibria",
        help="rectilinear, circling and pure-shape equilibria",
        description="Existence and values of every special solution of every component "
        "(corrected conditions of the paper's Props 3.1 and 3.2, see ERRATA.md): "
        "theta and rho_tilde of every arc, and on circling equilibria each agent's lag.",
    )
    _add_system_args(p)
    p.add_argument(
        "--verify",
        action="store_true",
        help="confirm each equilibrium by simulation and a CasADi rootfinder",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_equilibria)


def _run_equilibria(args: argparse.Namespace) -> int:
    from .equilibria import equilibria

    system = system_from_args(args)
    eqs = equilibria(system)
    entries = []
    for e in eqs:
        entry = e.as_dict()
        if args.verify and e.exists:
            from .verify import verify

            entry["verification"] = verify(e).as_dict()
        entries.append(entry)
    if args.json:
        _print_json(_header(system) | {"equilibria": entries})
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


def _header(system: CBSystem) -> dict:
    g = system.graph
    return {
        "graph": g.to_string(),
        "alpha": dict(zip(g.labels, system.alpha, strict=True)),
        "mu": dict(zip(g.labels, system.mu, strict=True)),
    }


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


def _stability_parser(sub) -> None:
    p = sub.add_parser(
        "stability",
        help="eigenvalue stability of every equilibrium",
        description="Linear stability of every existing equilibrium from exact CasADi "
        "Jacobians of the pure-shape dynamics in rescaled time tau: eigenvalues (tau and "
        "real time), neutral modes, per-agent blocks, verdict.",
    )
    _add_system_args(p)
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
    from .stability import stability_all

    system = system_from_args(args)
    if not (args.tol > 0 and args.rho_ref > 0):
        raise CBoptError("--tol and --rho-ref must be > 0")
    pairs = stability_all(system, tol=args.tol, rho_ref=args.rho_ref)
    if args.report:
        from .report import write_stability_report

        write_stability_report(system, pairs, args.report)
    entries = [r.as_dict() if r is not None else e.as_dict() for e, r in pairs]
    if args.json:
        out = _header(system) | {"equilibria": entries}
        if args.report:
            out["report"] = str(args.report)
        _print_json(out)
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


# -------------------------------------------------------------------- bench
def _bench_parser(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks side by side against plain numpy/scipy baselines",
        description="Run cbopt and the baseline a user would write (numpy RHS, "
        "scipy solve_ivp) in the same process, alternating, several repeats; check they "
        "agree, report medians, spread and ratio = baseline time / cbopt time. Results go "
        "to results/bench/.",
    )
    p.add_argument("--quick", action="store_true", help="fewer repeats, smaller sizes")
    p.add_argument(
        "--json", type=Path, metavar="FILE", help="also write the results as a JSON list to FILE"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/bench"),
        help="folder for bench.json and bench.md (default results/bench)",
    )
    p.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    if importlib.util.find_spec("scipy") is None:
        raise CBoptError("cbopt bench needs scipy for its baselines: pip install scipy")
    from .bench import TARGETS, environment, format_table, run_benchmarks

    results = run_benchmarks(quick=args.quick, targets=TARGETS)
    rows = [r.as_dict() for r in results]
    table = format_table(results)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(_jsonable(rows), indent=2))
    env = ", ".join(f"{k} {v}" for k, v in environment().items())
    (args.out / "bench.md").write_text(f"# cbopt bench\n\n{env}\n\n{table}\n")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(_jsonable(rows), indent=2))
    print()
    print(table)
    return 0


# --------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """The full ``cbopt`` argument parser."""
    parser = _Parser(
        prog="cbopt",
        description="Constant-bearing pursuit collectives: simulate, analyse, place agents.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _simulate_parser(sub)
    _demo_parser(sub)
    _equilibria_parser(sub)
    _stability_parser(sub)
    _bench_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cbopt`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except CBoptError as exc:
        print(f"cbopt: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("cbopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
