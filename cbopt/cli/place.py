"""``cbopt place``: station placement of new agents on a circling collective."""

from __future__ import annotations

import argparse
import math

from .._limits import check_memory, format_bytes, short_text
from ..angles import parse_angle, parse_number
from ..errors import CBoptError, ParameterError, TooLargeError
from ..graph import Label, parse_label
from .common import add_system_args, check_angle, count, header, print_json, system_from_args
from .place_robust import add_robust_args, run_robust, wants_robust

__all__ = [
    "ADD_HELP",
    "COVERAGE_SECONDS",
    "MAX_COVERAGE",
    "MAX_MARGIN",
    "add_parser",
    "parse_add",
]

MAX_COVERAGE = 10_000
"""Most agents ``--coverage`` places (dense NLP: ~70 s at 10,000, quadratic growth)."""
MAX_MARGIN = 1e6
"""Largest ``|--min-margin|`` (1/tau) taken; a new agent's margin is a real part of its
own block, of order one, and far larger requirements overflow the NLP."""
COVERAGE_SECONDS = 70.0  # measured at MAX_COVERAGE new agents on Fig 2b

ADD_HELP = (
    'new agent, repeatable: "4:lag=200deg" (lag behind the reference agent) or '
    '"4:lag=pi/3,behind=2"; plain numbers are radians'
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "place",
        help="choose parents and bearings that put new agents at given lags",
        description="Place new agents on the circling equilibrium: for each requested lag "
        "(behind the reference agent, the pursuer of the first cycle arc, unless behind= "
        "names another) choose the parent and the bearing alpha by an IPOPT NLP with "
        "margin >= --min-margin (Routh-Hurwitz on the agent's own block) and, for several "
        "agents, gaps >= --min-separation. --coverage K adds K agents spreading the "
        "collective evenly. Exit 0 placed, 1 infeasible (the message says which constraint "
        "binds and what would work), 2 bad input.",
    )
    add_system_args(p)
    p.add_argument("--add", action="append", default=[], metavar="SPEC", help=ADD_HELP)
    p.add_argument(
        "--parent",
        action="append",
        default=[],
        metavar="NEW>PARENT",
        help='fix a new agent\'s parent, repeatable: "4>1"',
    )
    p.add_argument(
        "--coverage",
        type=count(1),
        metavar="K",
        help=f"add K agents (at most {MAX_COVERAGE}), maximise the smallest gap",
    )
    p.add_argument(
        "--min-margin",
        default="0",
        help="required margin of every new agent (1/tau; default 0; 'none' for no requirement)",
    )
    p.add_argument(
        "--min-separation",
        default="0",
        help="smallest gap between consecutive stations touching a new agent (default 0)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_robust_args(p)
    p.set_defaults(run=_run_place)


def parse_add(text: str) -> tuple[Label, float, str | None]:
    """``"4:lag=200deg,behind=2"`` -> ``(4, radians, "2")``."""
    shown = short_text(text)
    label, sep, rest = text.partition(":")
    if not sep or not label.strip() or not rest.strip():
        raise ParameterError(f"bad --add {shown}: write LABEL:lag=ANGLE[,behind=LABEL]")
    fields: dict[str, str] = {}
    for item in rest.split(","):
        key, eq, value = (part.strip() for part in item.partition("="))
        if not eq or key not in ("lag", "behind") or not value or key in fields:
            raise ParameterError(
                f"bad --add {shown} at {short_text(item.strip(), 30)}: write "
                "LABEL:lag=ANGLE[,behind=LABEL]"
            )
        fields[key] = value
    if "lag" not in fields:
        raise ParameterError(f"bad --add {shown}: lag= is required")
    where = f" in --add {shown}"
    behind = fields.get("behind")
    if behind is not None:
        parse_label(behind, where)  # the one label grammar; the graph looks the text up
    return (
        parse_label(label, where),
        check_angle(parse_angle(fields["lag"]), f"lag in --add {shown}"),
        behind,
    )


def _adds(texts: list[str]) -> list[tuple[Label, float, str | None]]:
    adds = [parse_add(text) for text in texts]
    labels = [a[0] for a in adds]
    twice = [lab for i, lab in enumerate(labels) if lab in labels[:i]]
    if twice:
        raise ParameterError(f"--add names agent {twice[0]} twice: give each new agent once")
    return adds


def _parents(specs: list[str], labels: list[Label]) -> dict[Label, Label]:
    out: dict[Label, Label] = {}
    for spec in specs:
        shown = short_text(spec)
        child, sep, parent = (part.strip() for part in spec.partition(">"))
        if not sep or not child or not parent:
            raise ParameterError(f"bad --parent {shown}: write NEW>PARENT, e.g. 4>1")
        where = f" in --parent {shown}"
        child, parent = parse_label(child, where), parse_label(parent, where)
        if child not in labels:
            raise ParameterError(f"--parent {shown}: {child} is not an agent given by --add")
        if child in out:
            raise ParameterError(f"--parent fixes agent {child}'s parent twice: give it once")
        out[child] = parent
    return out


def _check_coverage(system, k: int) -> None:
    """Refuse a coverage too large to solve (its NLP is dense in the new agents)."""
    n = system.n + k
    if k > MAX_COVERAGE:
        hours = COVERAGE_SECONDS * (k / MAX_COVERAGE) ** 2 / 3600
        raise TooLargeError(
            f"--coverage {k}: the NLP couples all new agents densely ({format_bytes(8 * k * n)}"
            f" per matrix, about {hours:.2g} hours); at most {MAX_COVERAGE} agents"
        )
    check_memory(8 * 4 * k * n, f"--coverage {k}", "add fewer agents")


def _run_place(args: argparse.Namespace) -> int:
    from ..placement import cover, place_agent, place_agents

    system = system_from_args(args)
    margin = None if args.min_margin.strip().lower() in ("none", "off") else args.min_margin
    margin = margin if margin is None else parse_number(margin)
    if margin is not None and not abs(margin) <= MAX_MARGIN:
        raise ParameterError(
            f"--min-margin {margin:g}: margins are O(1) in tau; give one within +-{MAX_MARGIN:g}"
        )
    sep = parse_angle(args.min_separation)
    if not (math.isfinite(sep) and 0 <= sep < 2 * math.pi):
        raise ParameterError(
            f"--min-separation must be in [0, 360 deg), got {short_text(args.min_separation)}"
        )
    adds = _adds(args.add)
    fixed = _parents(args.parent, [a[0] for a in adds])
    if wants_robust(args):
        return run_robust(args, system, adds, fixed, margin, sep)
    if args.coverage is not None:
        if adds or fixed:
            raise CBoptError("--coverage chooses the stations itself: drop --add and --parent")
        _check_coverage(system, args.coverage)
        result = cover(system, args.coverage, min_margin=margin, min_separation=sep)
    elif not adds:
        raise CBoptError("nothing to place: give --add LABEL:lag=ANGLE or --coverage K")
    elif len(adds) == 1 and sep == 0:
        label, lag, behind = adds[0]
        parents = [fixed[label]] if label in fixed else None
        result = place_agent(system, label, lag, behind=behind, parents=parents, min_margin=margin)
    else:
        requests = [(lab, lag) if b is None else (lab, lag, b) for lab, lag, b in adds]
        result = place_agents(
            system, requests, min_margin=margin, min_separation=sep, parents=fixed or None
        )
    out = result.as_dict()
    if args.json:
        print_json(out | {"collective": header(result.system)})
        return 0 if result.success else 1
    print(("placed: " if result.success else "infeasible: ") + result.message)
    for label, a in out["agents"].items():
        print(
            f"  agent {label} -> {a['pursues']}: alpha {math.degrees(a['alpha']):.4f} deg, "
            f"lag {math.degrees(a['lag']):.4f} deg behind the reference, margin {a['margin']:+.4f}"
        )
    s = out["solver"]
    print(f"  solver: {s['status']}, {s['iterations']} iterations, {s['time']:.3f} s")
    return 0 if result.success else 1
