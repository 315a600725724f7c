"""The one per-agent rule: a value for each agent, from a mapping, a list or one value.

Private module. `cbopt.system.cb_system` (Python values), `cbopt.angles.parse_angle_list`
(``--alpha`` and ``--mu`` on the command line) and the study planner
(`cbopt.study.plan`: ``alpha`` and ``mu`` in study files) all read per-agent
values with `per_agent`:

- a **mapping** ``{label: value}`` names agents by label: a key matches the label
  it prints as, or that it reads as by the label grammar of `cbopt.graph`
  (``"04"`` is agent 4); an unknown agent, or one agent named twice, is an error;
- a **list** (or tuple, or array) gives one value per agent in graph order and
  must have exactly one per agent;
- anything else is **one value** for every agent.

Values are returned as given (the caller converts them); `AgentValueError` says
what does not fit, and which key when one entry is at fault.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import TypeVar

from ._graph_parse import parse_label
from ._limits import short_list, short_text
from .errors import GraphError, ParameterError

__all__ = ["AgentValueError", "agent_for", "label_index", "per_agent"]

L = TypeVar("L", bound=Hashable)


class AgentValueError(ParameterError):
    """A per-agent value that does not fit the agents.

    Attributes
    ----------
    key : object
        The mapping key at fault (an unknown or repeated agent), or None when
        the value as a whole is (a wrong count, agents left without a value).
    """

    def __init__(self, message: str, key: object = None) -> None:
        super().__init__(message)
        self.key = key


def label_index(labels: Sequence[L]) -> dict[str, L]:
    """``str(label)`` -> label, refusing two labels that print alike.

    Examples
    --------
    >>> label_index([1, "b"])
    {'1': 1, 'b': 'b'}
    """
    index: dict[str, L] = {}
    for label in labels:
        key = str(label)
        if key in index:
            raise ParameterError(f"agent labels {index[key]!r} and {label!r} both read as {key!r}")
        index[key] = label
    return index


def agent_for(key: object, index: Mapping[str, L], where: str = "") -> L:
    """The agent a key names: as it prints, or as it reads as a label (``"04"`` is 4).

    `where` (e.g. ``"--alpha"``) is named in the error of an unknown agent.

    Examples
    --------
    >>> agent_for("04", label_index([4, 5]))
    4
    """
    text = str(key)
    if text in index:
        return index[text]
    try:
        label = parse_label(key)
    except GraphError:
        label = None
    if label is not None and str(label) in index:
        return index[str(label)]
    at = f" in {where}" if where else ""
    raise AgentValueError(
        f"unknown agent {short_text(text, 30)}{at}; agents are {short_list(index)}", key
    )


def is_list(values: object) -> bool:
    """Whether `values` is the list form (a sequence or an array, not a string)."""
    if isinstance(values, str | bytes | Mapping):
        return False
    return isinstance(values, Sequence) or getattr(values, "ndim", 0) > 0


def per_agent(
    values: object,
    labels: Sequence[L],
    *,
    name: str = "value",
    noun: str = "value",
    where: str = "",
    complete: bool = True,
) -> dict[L, object]:
    """Each agent's value from a mapping, a list in agent order, or one value for all.

    Parameters
    ----------
    values : mapping, sequence or object
        The per-agent value as given (see the module docstring).
    labels : sequence
        The graph's agent labels, in graph order.
    name : str
        What the values are (``"alpha"``), as in "no alpha for agent 4".
    noun : str
        One value's noun (``"angle"``), as in "4 angles needed".
    where : str
        Where the values were given (``"--alpha"``), named in errors.
    complete : bool
        A mapping must name every agent; without, the agents it names are returned.

    Returns
    -------
    dict
        The graph's own label objects to the values, in graph order.

    Raises
    ------
    AgentValueError
        On an unknown or repeated agent, a list of the wrong length, or (with
        `complete`) agents a mapping leaves out.

    Examples
    --------
    >>> per_agent({"2": "b", 1: "a"}, [1, 2])
    {1: 'a', 2: 'b'}
    >>> per_agent(0.5, ["x", "y"])
    {'x': 0.5, 'y': 0.5}
    >>> per_agent([1.0], [1, 2], noun="angle", where="--alpha")
    Traceback (most recent call last):
    ...
    cbopt._per_agent.AgentValueError: 2 angles needed (agents 1, 2), got 1 in --alpha
    """
    index = label_index(labels)
    at = f" in {where}" if where else ""
    if isinstance(values, Mapping):
        given: dict[L, object] = {}
        for key, value in values.items():
            label = agent_for(key, index, where)
            if label in given:
                raise AgentValueError(f"agent {label} given twice{at}", key)
            given[label] = value
        missing = [lab for lab in index.values() if lab not in given]
        if complete and missing:
            plural = "s" if len(missing) > 1 else ""
            raise AgentValueError(f"no {name} for agent{plural} {short_list(missing)}")
        return {lab: given[lab] for lab in index.values() if lab in given}
    if is_list(values):
        items = list(values)  # type: ignore[call-overload]
        if len(items) != len(index):
            raise AgentValueError(
                f"{len(index)} {noun}s needed (agents {short_list(index)}), got {len(items)}{at}"
            )
        return dict(zip(index.values(), items, strict=True))
    return dict.fromkeys(index.values(), values)
