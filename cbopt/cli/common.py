"""Shared pieces of the command line: system arguments, JSON output, errors."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from ..angles import parse_angle_list, parse_number
from ..graph import PursuitGraph
from ..system import CBSystem

EXIT_BAD_INPUT = 2


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr with exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"cbopt: error: {message}\n")


def add_system_args(p: argparse.ArgumentParser) -> None:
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


def jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def print_json(obj) -> None:
    print(json.dumps(jsonable(obj), indent=2))


def header(system: CBSystem) -> dict:
    """The system part of every JSON answer: graph, alpha and mu per label."""
    g = system.graph
    return {
        "graph": g.to_string(),
        "alpha": dict(zip(g.labels, system.alpha, strict=True)),
        "mu": dict(zip(g.labels, system.mu, strict=True)),
    }
