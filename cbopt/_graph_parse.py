"""Agent labels and arc parsing for pursuit graphs.

Private module; the public API is `cbopt.graph`.

Holds the `Label` type, label validation (a string of digits is the int label), the
parsing of ``pursuer>target`` arcs and ``(pursuer, target)`` edges, and the small count
and label-list helpers shared by `PursuitGraph` and the graph constructors.
`cbopt.graph` re-exports `Label`; the label conventions are in its module docstring.
"""

from __future__ import annotations

import operator
import re
from collections.abc import Sequence
from numbers import Integral

from .errors import GraphError

Label = int | str

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
_DIGITS = re.compile(r"[0-9]+")
_LABEL_RULE = "a non-negative integer or a name matching [A-Za-z_][A-Za-z0-9_.-]*"


def as_label(value: object) -> Label | None:
    """Return the canonical label for `value`, or None if it is not a valid label."""
    if isinstance(value, bool):
        return None
    if isinstance(value, Integral):
        return int(value) if value >= 0 else None
    if isinstance(value, str):
        if _DIGITS.fullmatch(value):
            return int(value)
        if _NAME.fullmatch(value):
            return value
    return None


def checked_label(value: object, where: str = "") -> Label:
    """Return the canonical label for `value` or raise a GraphError."""
    label = as_label(value)
    if label is None:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise GraphError(f"bad agent {shown}{where}: use {_LABEL_RULE}")
    return label


def parse_label(text: object, where: str = "") -> Label:
    """The label `text` names: ASCII digits are the int label, else a name.

    The one label grammar of cbopt (graphs, per-agent lists, events, options):
    ``"4"`` is ``4``, ``"a_1"`` is ``"a_1"``; anything else, including non-ASCII
    digits such as ``"٤"``, is a `GraphError` naming it (and `where` it was).

    Examples
    --------
    >>> parse_label(" 4 "), parse_label("lead")
    (4, 'lead')
    """
    return checked_label(text.strip() if isinstance(text, str) else text, where)


def format_labels(labels: Sequence[Label], limit: int = 10) -> str:
    """Comma-separated labels, shortened for long lists."""
    text = ", ".join(str(label) for label in labels[:limit])
    return text if len(labels) <= limit else f"{text}, ... ({len(labels)} agents)"


def checked_count(value: object, name: str) -> int:
    """Return `value` as an int count or raise a GraphError."""
    try:
        return operator.index(value)
    except TypeError:
        raise GraphError(f"{name} must be an integer, got {value!r}") from None


def parse_arc(token: str) -> tuple[Label, Label]:
    """Parse one ``'pursuer>target'`` token."""
    arc = token.strip()
    parts = [part.strip() for part in arc.split(">")]
    if len(parts) != 2 or not all(parts):
        raise GraphError(f"bad arc {arc!r}: expected 'pursuer>target'")
    where = f" in arc {arc!r}"
    return checked_label(parts[0], where), checked_label(parts[1], where)


def edge_labels(edge: object) -> tuple[Label, Label]:
    """Validate one ``(pursuer, target)`` pair."""
    try:
        if isinstance(edge, str):
            raise TypeError
        pursuer, target = edge  # type: ignore[misc]
    except (TypeError, ValueError):
        raise GraphError(f"bad edge {edge!r}: expected a (pursuer, target) pair") from None
    where = f" in edge {edge!r}"
    return checked_label(pursuer, where), checked_label(target, where)


EMPTY_GRAPH = "empty pursuit graph: give arcs like '1>2,2>1'"


def checked_arrays(labels: Sequence[object], targets: Sequence[object]) -> tuple[tuple, tuple]:
    """Checked ``(labels, targets)`` of a `cbopt.graph.PursuitGraph` (targets as int)."""
    labels = tuple(checked_label(label) for label in labels)
    targets = tuple(targets)
    n = len(labels)
    if n == 0:
        raise GraphError(EMPTY_GRAPH)
    if len(targets) != n:
        raise GraphError(f"{n} labels but {len(targets)} targets: give one target each")
    seen: dict[Label, int] = {}
    for i, label in enumerate(labels):
        if label in seen:
            raise GraphError(f"agent {label} appears twice (indices {seen[label]} and {i})")
        seen[label] = i
    checked = []
    for i, t in enumerate(targets):
        if isinstance(t, bool) or not isinstance(t, Integral) or not 0 <= t < n:
            raise GraphError(f"agent {labels[i]} has target {t!r}: expected an index in 0..{n - 1}")
        if t == i:
            raise GraphError(f"agent {labels[i]} pursues itself")
        checked.append(int(t))
    return labels, tuple(checked)


def arrays_of_arcs(pairs: Sequence[tuple[Label, Label]]) -> tuple[tuple, tuple]:
    """``(labels, targets)`` of checked ``(pursuer, target)`` label pairs, validated."""
    if not pairs:
        raise GraphError(EMPTY_GRAPH)
    index: dict[Label, int] = {}
    target_labels: list[Label] = []
    for pursuer, target in pairs:
        if pursuer == target:
            raise GraphError(f"agent {pursuer} pursues itself")
        if pursuer in index:
            first = target_labels[index[pursuer]]
            if first == target:
                raise GraphError(f"arc {pursuer}>{target} given twice")
            raise GraphError(f"agent {pursuer} has two targets ({first} and {target})")
        index[pursuer] = len(target_labels)
        target_labels.append(target)
    for missing in target_labels:
        if missing not in index:
            chasers = [p for p, t in zip(index, target_labels, strict=True) if t == missing]
            raise GraphError(
                f"agent {missing} has no target (it is pursued by {format_labels(chasers)})"
            )
    return tuple(index), tuple(index[t] for t in target_labels)


def arrays_without(
    labels: tuple, targets: tuple, chasers: Sequence[int], r: int, retarget: str
) -> tuple[tuple, tuple]:
    """``(labels, targets)`` without agent index `r` (`cbopt.graph.PursuitGraph.remove_agent`).

    `chasers` are the indices of the agents pursuing `r`.
    """
    if retarget not in ("reject", "target"):
        raise GraphError(f"retarget must be 'reject' or 'target', got {retarget!r}")
    name, new_target = labels[r], targets[r]
    if chasers and retarget == "reject":
        names = format_labels([labels[p] for p in chasers])
        verb = "agent {} pursues" if len(chasers) == 1 else "agents {} pursue"
        raise GraphError(
            f"cannot remove agent {name}: {verb.format(names)} it; "
            "remove them first or pass retarget='target'"
        )
    if new_target in chasers:
        partner = labels[new_target]
        raise GraphError(
            f"cannot remove agent {name}: agent {partner} would pursue itself "
            f"({name} and {partner} form a 2-cycle)"
        )
    kept = (new_target if t == r else t for j, t in enumerate(targets) if j != r)
    return labels[:r] + labels[r + 1 :], tuple(t - (t > r) for t in kept)
