"""``cbopt simulate`` and ``cbopt demo``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .._limits import check_memory, trajectory_bytes
from ..angles import wrap
from ..errors import OutputError, ParameterError
from ..runfiles import event_line, event_records
from .common import (
    ANIMATION_SUFFIXES,
    FIGURE_SUFFIXES,
    add_system_args,
    check_angle,
    count,
    number,
    output_file,
    output_folder,
    path_arg,
    print_json,
    system_from_args,
)

__all__ = [
    "MAX_T_FINAL",
    "add_demo_parser",
    "add_parser",
]

MAX_T_FINAL = 1e6


# ----------------------------------------------------------------- simulate
def add_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a collective and say what it does",
        description="Simulate the full CB pursuit model from a seeded start, classify the "
        "outcome (rectilinear, circling, pure_shape, periodic, collision, undetermined) and "
        "optionally plot or animate it.",
    )
    add_system_args(p)
    p.add_argument(
        "--t-final",
        type=number(0.0, MAX_T_FINAL, open_lo=True),
        default=200.0,
        help="simulated time (default 200)",
    )
    p.add_argument(
        "--samples",
        type=count(2),
        default=None,
        help="output samples (default 10 per unit time, at least 200, at most 100001)",
    )
    p.add_argument("--seed", type=count(0), default=0, help="seed of the random start (default 0)")
    p.add_argument(
        "--start",
        choices=("random", "manifold"),
        default=None,
        help="generic random start (default), or random positions on the CB manifold",
    )
    p.add_argument(
        "--initial",
        type=path_arg,
        metavar="FILE",
        help="explicit start instead of --start: .csv with columns agent,x,y,phi, .json "
        '{"label": [x, y, phi]} or .npy (n, 3) in graph order',
    )
    _add_integration_args(p)
    p.add_argument(
        "--event",
        action="append",
        default=[],
        metavar="EVENT",
        help='schedule event, repeatable: "40:join 5>4 alpha=pi/6", "60:lose 2", '
        '"60:leave 2 retarget=target"',
    )
    p.add_argument("--plot", type=path_arg, help="write a trajectory figure (PNG, PDF or SVG)")
    p.add_argument(
        "--plot-time",
        type=_time_window,
        metavar="T0:T1",
        help="time window drawn by --plot and --animate, 'T0:T1' or 'T1' (default: all; "
        "with events, of the last segment)",
    )
    p.add_argument("--animate", type=path_arg, help="write an animation (GIF)")
    p.add_argument(
        "--save",
        type=path_arg,
        metavar="FILE",
        help="write the whole run: .npz (t, states, labels, kappa, theta, rho, parameters), "
        ".csv or .parquet (long table t,agent,x,y,phi,heading,kappa,theta,rho; phi is "
        "unwrapped, heading wrapped to (-pi, pi])",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (final_state: x, y and phi, the heading unwrapped as "
        "integrated; final_heading: phi wrapped to (-pi, pi])",
    )
    p.set_defaults(run=_run_simulate)


def _add_integration_args(p) -> None:
    """How `cbopt simulate` integrates: method, engine, tolerances, collision distance."""
    p.add_argument(
        "--method",
        choices=("cvodes", "rk"),
        default="cvodes",
        help="adaptive CVODES (default) or fixed-step RK4",
    )
    p.add_argument(
        "--engine",
        choices=("auto", "cvodes", "heyoka"),
        default="auto",
        help="integrating library: heyoka when installed for small systems (auto, default), "
        "CVODES, or heyoka",
    )
    p.add_argument("--rtol", type=number(), default=1e-8, help="relative tolerance (default 1e-8)")
    p.add_argument(
        "--atol", type=number(), default=1e-10, help="absolute tolerance (default 1e-10)"
    )
    p.add_argument(
        "--collision-distance",
        type=number(0.0, open_lo=True),
        default=1e-3,
        help="an arc this short is a collision (default 1e-3)",
    )


def _time_window(text: str) -> tuple[float, float]:
    """``--plot-time``: ``"T0:T1"`` (0 <= T0 < T1) or ``"T1"`` (from 0)."""
    parts = text.split(":")
    if len(parts) > 2:
        raise argparse.ArgumentTypeError(f"expected T0:T1 or T1, got {text!r}")
    values = [number(0.0, MAX_T_FINAL)(v) for v in parts]
    t0, t1 = (0.0, values[0]) if len(values) == 1 else values
    if not t1 > t0:
        raise argparse.ArgumentTypeError(f"needs T0 < T1, got {text!r}")
    return t0, t1


MAX_DEFAULT_SAMPLES = 100_001
"""Most output samples kept when ``--samples`` is not given (a long run's memory)."""


def _timepts(t_final: float, samples: int | None, agents: int) -> np.ndarray:
    """The output grid, refused up front if its trajectory cannot fit in memory."""
    k = samples or min(max(200, round(10 * t_final) + 1), MAX_DEFAULT_SAMPLES)
    check_memory(
        trajectory_bytes(k, agents),
        f"{k} samples of {agents} agents",
        "ask for fewer --samples (or a shorter --t-final)",
    )
    return np.linspace(0.0, t_final, k)


def _check_request(args: argparse.Namespace, system, events) -> tuple[np.ndarray, dict]:
    """Everything `simulate` will be asked, checked before any work: (timepts, options)."""
    from ..engines import resolve
    from ..schedule import Join
    from ..simulate import check_method

    joins = [e for e in events if isinstance(e, Join)]
    for e in joins:
        check_angle(e.alpha, f"alpha of joining agent {e.agent}")
    timepts = _timepts(args.t_final, args.samples, system.n + len(joins))
    options = {
        "method": args.method,
        "rtol": args.rtol,
        "atol": args.atol,
        "collision_distance": args.collision_distance,
        "engine": args.engine,
    }
    resolve(args.engine, system.n, args.method)  # heyoka asked for but missing: refused now
    mu = [*system.mu, *(e.mu for e in joins)]
    check_method(mu, timepts, method=args.method, rtol=args.rtol, atol=args.atol)
    return timepts, options


def _run_simulate(args: argparse.Namespace) -> int:
    from ..classify import classify
    from ..schedule import parse_event, simulate_schedule

    plot = output_file(args.plot, "--plot", FIGURE_SUFFIXES, ".png")
    animation = output_file(args.animate, "--animate", ANIMATION_SUFFIXES, ".gif")
    save = _save_target(args.save)
    system = system_from_args(args)
    events = [parse_event(e) for e in args.event]
    timepts, options = _check_request(args, system, events)
    x0 = _initial_state(args, system)
    start = time.perf_counter()
    run = simulate_schedule(system, x0, timepts, events, **options)
    traj = run.final
    outcome = classify(traj)
    elapsed = time.perf_counter() - start
    shown = _shown(traj, args.plot_time) if plot or animation else traj
    if plot:
        from ..plotting import save_trajectory_figure

        save_trajectory_figure(shown, plot, outcome=outcome)
    if animation:
        from .._progress import progress_reporter
        from ..plotting import animate_trajectory

        progress = progress_reporter(f"writing {animation.name}", "frame", lines=not args.json)
        animate_trajectory(shown, animation, progress=progress)
    if save:
        from ..runfiles import run_table, save_run

        save_run(run_table(run.segments), save, _parameters(args, run, options))
    g = traj.graph
    summary = {
        "graph": g.to_string(),
        "alpha": dict(zip(g.labels, traj.system.alpha, strict=True)),
        "mu": dict(zip(g.labels, traj.system.mu, strict=True)),
        "seed": args.seed,
        "outcome": outcome.kind,
        "outcome_message": outcome.message,
        "outcome_numbers": dict(outcome.numbers),
        "status": run.status,
        "message": run.message,
        "t_final": traj.t_final,
        "collision": None if run.collision is None else run.collision.as_dict(),
        "events": event_records(run),
        "event_reprs": [repr(e) for e in run.events],
        "not_applied": [repr(e) for e in run.not_applied],
        "final_state": {lab: traj.states[-1, i].tolist() for i, lab in enumerate(g.labels)},
        "final_heading": {
            lab: float(wrap(traj.states[-1, i, 2])) for i, lab in enumerate(g.labels)
        },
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
    if save:
        summary["saved"] = str(save)
    if args.json:
        print_json(summary)
        return 0
    print(
        f"graph {summary['graph']}, {g.n} agents, simulated to t = {traj.t_final:g} "
        f"({elapsed:.2f} s)"
    )
    print(f"status: {run.status}: {run.message}")
    for record in summary["events"]:
        print(f"event: {event_line(record)}")
    print(f"outcome: {outcome.kind}: {outcome.message}")
    if plot:
        print(f"figure: {plot}")
    if animation:
        print(f"animation: {animation}")
    if save:
        print(f"trajectory: {save}")
    return 0


def _save_target(path: Path | None) -> Path | None:
    """``--save``: checked before any work (parquet needs pyarrow)."""
    from ..runfiles import SAVE_SUFFIXES, parquet_available

    save = output_file(path, "--save", SAVE_SUFFIXES, ".npz")
    if save is not None and save.suffix.lower() == ".parquet" and not parquet_available():
        raise OutputError(
            f"--save {save}: writing .parquet needs pyarrow (pip install pyarrow); "
            "or save .npz or .csv"
        )
    return save


def _initial_state(args: argparse.Namespace, system) -> np.ndarray:
    """The start: ``--initial FILE``, or the seeded ``--start`` kind."""
    from ..initial import manifold_state, random_state

    if args.initial is not None:
        if args.start is not None:
            raise ParameterError("give --initial or --start, not both")
        from ..runfiles import read_initial_state

        return read_initial_state(args.initial, system.graph, args.collision_distance)
    if args.start == "manifold":
        return manifold_state(system, seed=args.seed)
    return random_state(system.graph, seed=args.seed)


def _shown(traj, window: tuple[float, float] | None):
    """The part of the run drawn (``--plot-time``), refused if it holds < 2 samples."""
    if window is None:
        return traj
    t0, t1 = window
    keep = int(np.count_nonzero((traj.time >= t0) & (traj.time <= t1)))
    if keep < 2:
        raise ParameterError(
            f"--plot-time {t0:g}:{t1:g} holds {keep} sample(s) of the drawn run (t = "
            f"{traj.time[0]:g} to {traj.t_final:g}); choose a window inside it"
        )
    return traj.window(t0, t1)


def _parameters(args: argparse.Namespace, run, options: dict) -> dict:
    """What ``--save`` records beside the arrays (JSON-ready)."""
    systems = [seg.system for seg in run.segments]
    alpha, mu = {}, {}
    for s in systems:
        for lab, a, m in zip(s.graph.labels, s.alpha, s.mu, strict=True):
            alpha.setdefault(str(lab), a)
            mu.setdefault(str(lab), m)
    return {
        "graph": systems[0].graph.to_string(),
        "final_graph": systems[-1].graph.to_string(),
        "alpha": alpha,
        "mu": mu,
        "seed": args.seed,
        "start": "file" if args.initial is not None else (args.start or "random"),
        "initial": None if args.initial is None else str(args.initial),
        "events": event_records(run),
        "status": run.status,
        **options,
    }


# --------------------------------------------------------------------- demo
def add_demo_parser(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="simulate the paper's four Fig 2 scenarios and write figures",
        description="Simulate the four scenarios of the paper's Fig 2 (rectilinear, circling, "
        "spiral, periodic) from seeded random starts, print what each does, and write "
        "figures under results/demo/.",
    )
    p.add_argument(
        "--out",
        type=path_arg,
        default=Path("results/demo"),
        help="output folder (default results/demo)",
    )
    p.add_argument("--seed", type=count(0), default=0, help="seed of the random starts (default 0)")
    p.add_argument(
        "--t-final",
        type=number(0.0, MAX_T_FINAL, open_lo=True),
        default=200.0,
        help="simulated time (default 200)",
    )
    p.add_argument(
        "--plot-time",
        type=number(0.0, MAX_T_FINAL, open_lo=True),
        default=60.0,
        help="time span drawn in the figures (default 60; the outcome uses --t-final)",
    )
    p.add_argument("--no-animation", action="store_true", help="skip the GIF")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from ..demo import FIG2, run_scenario

    output_folder(args.out, "--out")
    names = [f"fig2{sc.key}.png" for sc in FIG2] + ["fig2.png"]
    for name in names + ([] if args.no_animation else ["fig2d.gif"]):
        output_file(args.out / name, "--out", (".png", ".gif"))
    from .._progress import progress_reporter
    from ..plotting import animate_trajectory, fig2_panel, save_trajectory_figure

    start = time.perf_counter()
    results = []
    progress = progress_reporter("Fig 2 scenarios", "scenario", lines=not args.json)
    for k, sc in enumerate(FIG2):
        results.append(run_scenario(sc, seed=args.seed, t_final=args.t_final))
        progress(k + 1, len(FIG2))
    files = []
    shown = [r.trajectory.window(0.0, min(args.plot_time, r.trajectory.t_final)) for r in results]
    progress = progress_reporter(f"figures in {args.out}", "figure", lines=not args.json)
    for r, traj in zip(results, shown, strict=True):
        path = args.out / f"fig2{r.scenario.key}.png"
        title = f"Fig 2{r.scenario.key}: {r.scenario.title}"
        files.append(save_trajectory_figure(traj, path, outcome=r.outcome, title=title))
        progress(len(files), len(results) + 1)
    titles = [f"{r.scenario.title}: {r.outcome.kind}" for r in results]
    files.append(fig2_panel(shown, titles, args.out / "fig2.png"))
    progress(len(files), len(results) + 1)
    if not args.no_animation:
        gif = args.out / "fig2d.gif"
        progress = progress_reporter(f"writing {gif.name}", "frame", lines=not args.json)
        files.append(animate_trajectory(shown[-1], gif, tail=30.0, progress=progress))
    elapsed = time.perf_counter() - start
    if args.json:
        print_json(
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
