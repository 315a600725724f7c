"""``cbopt place``: station placement of new agents on a circling collective."""

from __future__ import annotations

import argparse
import math

from ..angles import parse_angle, parse_number
from ..errors import CBoptError, ParameterError
from .common import add_system_args, header, print_json, system_from_args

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
        "--coverage", type=int, metavar="K", help="add K agents, maximise the smallest gap"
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
    p.set_defaults(run=_run_place)


def parse_add(text: str) -> tuple[str, float, str | None]:
    """``"4:lag=200deg,behind=2"`` -> ``("4", radians, "2")``."""
    label, sep, rest = text.partition(":")
    if not sep or not label.strip() or not rest.strip():
        raise ParameterError(f"bad --add {text!r}: write LABEL:lag=ANGLE[,behind=LABEL]")
    fields: dict[str, str] = {}
    for item in rest.split(","):
        key, eq, value = (part.strip() for part in item.partition("="))
        if not eq or key not in ("lag", "behind") or not value or key in fields:
            raise ParameterError(
                f"bad --add {text!r} at {item.strip()!r}: write LABEL:lag=ANGLE[,behind=LABEL]"
            )
        fields[key] = value
    if "lag" not in fields:
        raise ParameterError(f"bad --add {text!r}: lag= is required")
    return label.strip(), parse_angle(fields["lag"]), fields.get("behind")


def _parents(specs: list[str], labels: list[str]) -> dict[str, str]:
    out = {}
    for spec in specs:
        child, sep, parent = (part.strip() for part in spec.partition(">"))
        if not sep or not child or not parent:
            raise ParameterError(f"bad --parent {spec!r}: write NEW>PARENT, e.g. 4>1")
        if child not in labels:
            raise ParameterError(f"--parent {spec!r}: {child} is not an agent given by --add")
        out[child] = parent
    return out


def _run_place(args: argparse.Namespace) -> int:
    from ..placement import cover, place_agent, place_agents

    system = system_from_args(args)
    margin = None if args.min_margin.strip().lower() in ("none", "off") else args.min_margin
    margin = margin if margin is None else parse_number(margin)
    sep = parse_angle(args.min_separation)
    if not (math.isfinite(sep) and 0 <= sep < 2 * math.pi):
        raise ParameterError(f"--min-separation must be in [0, 360 deg), got {args.min_separation}")
    adds = [parse_add(text) for text in args.add]
    fixed = _parents(args.parent, [a[0] for a in adds])
    if args.coverage is not None:
        if adds or fixed:
            raise CBoptError("--coverage chooses the stations itself: drop --add and --parent")
        result = cover(system, args.coverage, min_margin=margin, min_separation=sep)
    elif not adds:
        raise CBoptError("nothing to place: give --add LABEL:lag=ANGLE or --coverage K")
    elif len(adds) == 1 and sep == 0:
        label, lag, behind = adds[0]
        parents = [fixed[label]] if label in fixed else None
        result = place_agent(system, label, lag, behind=behind, parents=parents, min_margin=margin)
    else:
        requests = [(lab, lag, behind) if behind else (lab, lag) for lab, lag, behind in adds]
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
