"""Plan a study: resolve every case's parameters and give it a stable id.

Resolution merges a part's ``[fixed]`` values with each sweep row (the row
wins), evaluates study variables (``var.<name>``) first and every expression
with them, fills the task's defaults, and writes the result as one flat
mapping in canonical order: ``graph`` (normalised), ``alpha.<label>`` and
``mu.<label>`` for every agent in graph order, the task's parameters, the
variables, and ``tag`` when given. Per-agent values are layered: a part's
fixed ``alpha`` (one angle for all, a list in agent order, or a table), then
fixed ``alpha.<label>`` entries, then the same from the sweep row; each layer
is read by the one per-agent rule of cbopt (`cbopt._per_agent.per_agent`).

The number of cases is known from the sweeps' typed values before any case is
made, and so is a bound on the plan's memory: a plan that cannot fit is
refused before it is built.

The case id (`cbopt.study.records.case_id`) hashes the task name, its version
and these parameters; the study's name and the part are not part of it.

Planning also checks every metric a part names (``metrics``, and the metric a
plot reads) against its task's described result keys: an unknown name, or one
that selects a list or table, is a `StudyError` listing the usable names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .._per_agent import AgentValueError, agent_for, label_index, per_agent
from ..errors import CBoptError, TooLargeError
from ..graph import PursuitGraph
from .errors import StudyError
from .records import case_id
from .registry import Param, Task, metrics_selected, usable_metrics
from .spec import PartSpec, StudySpec
from .sweeps import Row
from .values import VECTOR_KINDS, PerAgent, Value, checked, element_param

__all__ = [
    "CASE_BYTES",
    "PLOT_METRICS",
    "Case",
    "Plan",
    "check_metrics",
    "check_size",
    "plan_study",
    "resolve",
]

CASE_BYTES = 4096
"""Memory of one planned case, an upper bound (its parameters, id and bookkeeping)."""


@dataclass(frozen=True)
class Case:
    """One planned case: id, part, task name and resolved parameters."""

    id: str
    part: str
    task: str
    params: dict


@dataclass(frozen=True)
class Plan:
    """Every case of a study, part by part (ids may repeat across parts).

    Attributes
    ----------
    spec : StudySpec
    cases : tuple of Case
    duplicates : tuple of (str, int)
        Per part, sweep rows dropped because they resolve to an earlier case.
    """

    spec: StudySpec
    cases: tuple[Case, ...]
    duplicates: tuple[tuple[str, int], ...] = ()

    def part_cases(self, part: str) -> tuple[Case, ...]:
        """The cases of one part, in sweep order."""
        return tuple(c for c in self.cases if c.part == part)

    def unique(self) -> dict[str, Case]:
        """Cases by id (first occurrence)."""
        out: dict[str, Case] = {}
        for c in self.cases:
            out.setdefault(c.id, c)
        return out


def plan_study(spec: StudySpec) -> Plan:
    """Resolve every case of `spec` (StudyError naming the key path on bad values).

    Examples
    --------
    >>> plan = plan_study(load_study("studies/basin.toml", tiny=True))  # doctest: +SKIP
    >>> len(plan.cases)  # doctest: +SKIP
    6
    """
    if _LAST_PLAN and _LAST_PLAN[0].spec is spec:  # one study file is planned once per process
        return _LAST_PLAN[0]
    cases: list[Case] = []
    duplicates = []
    graphs: dict[str, PursuitGraph] = {}
    memo: dict = {}  # per-agent values of the fixed table, evaluated once
    with spec.located():
        check_size(spec)
        for part in spec.parts:
            check_metrics(part)
            seen: set[str] = set()
            dropped = 0
            for row in part.sweep.rows():
                params = resolve(part, row, graphs, memo)
                _check_simulation(part, params)
                cid = case_id(part.task.name, part.task.version, params)
                if cid in seen:
                    dropped += 1
                    continue
                seen.add(cid)
                cases.append(Case(cid, part.name, part.task.name, params))
            duplicates.append((part.name, dropped))
    _LAST_PLAN[:] = [Plan(spec, tuple(cases), tuple(duplicates))]
    return _LAST_PLAN[0]


_LAST_PLAN: list[Plan] = []
"""The latest plan (a frozen `StudySpec` always resolves to the same cases)."""


def check_size(spec: StudySpec) -> None:
    """Refuse a plan whose cases would not fit in memory (from the sweep sizes alone)."""
    from .._limits import check_memory

    total = sum(part.sweep.size for part in spec.parts)
    try:
        check_memory(total * CASE_BYTES, f"a plan of {total} cases", "sweep fewer cases")
    except TooLargeError as exc:
        raise StudyError(str(exc)) from None


_CATEGORICAL = ("str", "bool", "int", "label")
PLOT_METRICS = {
    "histogram": ("metric", "outcome", _CATEGORICAL),
    "outcome_map": ("metric", "outcome", _CATEGORICAL),
    "line": ("y", None, ("number", "int")),
}
"""Plot kind -> (the option naming the metric it draws, its default, the metric kinds)."""


def check_metrics(part: PartSpec) -> None:
    """Refuse metric names the part's task does not produce as scalars.

    Covers ``metrics`` and the metric each plot reads (a histogram's or outcome
    map's ``metric``, a line's ``y``, a stability map's ``<equilibrium>.verdict``).
    Tasks registered without metric descriptions are not checked.
    """
    task = part.task
    if task.metrics is None:
        return
    where = "" if part.name == "main" else f"parts.{part.name}."
    for i, name in enumerate(part.metrics):
        _metric(task, name, f"{where}metrics[{i}]", None)
    for i, plot in enumerate(part.plots):
        path = f"{where}plots[{i}]"
        if plot.kind == "stability_map":
            eq = str(plot.get("equilibrium"))
            _metric(task, f"{eq}.verdict", f"{path}.equilibrium", ("str",))
        elif plot.kind in PLOT_METRICS:
            option, default, kinds = PLOT_METRICS[plot.kind]
            _metric(task, str(plot.get(option, default)), f"{path}.{option}", kinds)


def _metric(task: Task, name: str, path: str, kinds: tuple[str, ...] | None) -> None:
    usable = usable_metrics(task)
    hint = f"usable metrics of task {task.name}: {', '.join(usable)}"
    selected = metrics_selected(task, name)
    if not selected:
        raise StudyError(f"{path}: task {task.name} has no metric {name!r}; {hint}")
    bad = [(m, d) for m, d in selected if not d.usable]
    if bad:
        m, d = bad[0]
        what = f"{name!r} is" if m == name or len(selected) == 1 else f"{name!r} selects {m!r},"
        raise StudyError(f"{path}: {what} a {d.kind} ({d.doc}), which cannot be a metric; {hint}")
    if kinds is not None:
        wrong = [m for m, d in selected if d.kind not in kinds]
        if wrong or len(selected) > 1:
            raise StudyError(f"{path}: {name!r} must name one {' or '.join(kinds)} metric; {hint}")


_SIMULATION_KEYS = frozenset({"t_final", "samples", "method", "rtol", "atol"})


def _check_simulation(part: PartSpec, params: dict) -> None:
    """Refuse a case `cbopt.simulate` would refuse (RK4 unstable, too stiff), at planning.

    Applies to system tasks that simulate with the `cbopt.study.tasks` options.
    """
    if not (part.task.system and _SIMULATION_KEYS <= params.keys()):
        return
    from .._limits import check_memory, trajectory_bytes
    from ..errors import SimulationError, TooLargeError
    from ..simulate import STIFF_LIMIT, check_method
    from .tasks import sample_count, timepts

    mu = [v for k, v in params.items() if k.startswith("mu.")]
    where = "fixed" if part.name == "main" else f"parts.{part.name}"
    t_final = float(params["t_final"])
    samples = sample_count(params)
    try:
        check_memory(trajectory_bytes(samples, len(mu)), f"{samples} samples", "fewer samples")
    except TooLargeError as exc:
        raise StudyError(f"{where}: a case with t_final = {t_final:g}: {exc}") from None
    if params["method"] != "rk" and max(mu) * t_final <= STIFF_LIMIT:
        return  # the common case, without building the output grid
    t = timepts(params) if params["method"] == "rk" else [0.0, t_final]
    try:
        check_method(mu, t, method=params["method"], rtol=params["rtol"], atol=params["atol"])
    except SimulationError as exc:
        raise StudyError(f"{where}: a case with mu up to {max(mu):g}: {exc}") from None


def resolve(
    part: PartSpec,
    row: Row,
    graphs: dict[str, PursuitGraph] | None = None,
    memo: dict | None = None,
) -> dict:
    """The resolved, flat parameters of one sweep row of `part`.

    `graphs` and `memo` are caches a planner keeps across the rows of a part
    (parsed graphs; evaluated per-agent values of the fixed table).
    """
    task = part.task
    layers = (dict(part.fixed), dict(row))
    prefix = "fixed" if part.name == "main" else f"parts.{part.name}.fixed"
    variables: dict[str, float] = {}
    for layer in layers:
        for name, value in layer.items():
            if name.startswith("var."):
                v = value.evaluate({})  # type: ignore[union-attr]
                variables[name[4:]] = checked(Param("angle"), v, name, value.path)  # type: ignore[arg-type]
    out: dict = {}
    labels: tuple = ()
    if task.system:
        graph = _graph(_last(layers, "graph"), prefix, graphs)
        labels = graph.labels
        out["graph"] = graph.to_string()
        for name, param in task.all_params().items():
            if param.kind in VECTOR_KINDS:  # alpha, mu and any per-agent task parameter
                values = _per_agent(name, param, layers, labels, variables, prefix, memo)
                out.update({f"{name}.{lab}": values[lab] for lab in labels})
    for name, param in task.params:
        if param.kind not in VECTOR_KINDS:
            out[name] = _scalar(name, param, _last(layers, name), variables, labels, prefix)
    for name in sorted(variables):
        out[f"var.{name}"] = variables[name]
    tag = _last(layers, "tag")
    if tag is not None:
        out["tag"] = tag.raw
    return out


def _last(layers: Sequence[Mapping[str, Value]], name: str) -> Value | None:
    for layer in reversed(layers):
        if name in layer:
            return layer[name]
    return None


def _graph(value: Value | None, prefix: str, graphs) -> PursuitGraph:
    if value is None:
        raise StudyError(f'{prefix}.graph: missing; set graph = "1>2,2>1" in [fixed]')
    text = str(value.raw)
    if graphs is not None and text in graphs:
        return graphs[text]
    try:
        graph = PursuitGraph.from_string(text)
    except CBoptError as exc:
        raise StudyError(f"{value.path}: {exc}") from None
    if graphs is not None:
        graphs[text] = graph
    return graph


def _per_agent(
    name: str, param: Param, layers, labels, variables, prefix: str, memo: dict | None = None
) -> dict:
    """Each agent's value: the layers' per-agent values and entries, later ones winning.

    Agents without a value take the parameter's default (``mu``: 1); ``alpha``
    has none, so every agent must get one.
    """
    entry = element_param(param)
    got: dict = {}
    for k, layer in enumerate(layers):
        base = layer.get(name)
        if base is not None:  # the fixed table (layer 0) is the same for every row
            keep = memo if k == 0 else None
            got.update(_memo_agents(keep, base, labels, entry, variables, name))
        entries = {k[len(name) + 1 :]: v for k, v in layer.items() if k.startswith(name + ".")}
        if entries:
            got.update(_agents(PerAgent(entries, prefix, entries), labels, entry, variables, name))
    if param.required and len(got) < len(labels):
        try:
            per_agent(got, labels, name=name)
        except AgentValueError as exc:
            first = next(lab for lab in labels if lab not in got)
            raise StudyError(
                f"{prefix}: {exc}: give {name} in [fixed] or {name}.{first} in the sweep"
            ) from None
    return {lab: got.get(lab, param.default) for lab in labels}


def _memo_agents(memo: dict | None, value, labels, entry: Param, variables, name: str) -> dict:
    """`_agents`, evaluated once per value, labels and variables when a `memo` is kept."""
    if memo is None:
        return _agents(value, labels, entry, variables, name)
    key = (id(value), labels, name, tuple(sorted(variables.items())))
    if key not in memo:
        memo[key] = (value, _agents(value, labels, entry, variables, name))  # value kept: its id
    return memo[key][1]


def _agents(value: PerAgent, labels, entry: Param, variables, name: str) -> dict:
    """The agents one per-agent value gives (per-agent rule), evaluated and range-checked."""
    try:
        given = per_agent(value.given, labels, noun=entry.kind, complete=False)
    except AgentValueError as exc:
        at = value.path
        if exc.key is not None and isinstance(value.given, Mapping):
            at = value.given[exc.key].path
        raise StudyError(f"{at}: {exc}") from None
    return {
        lab: checked(entry, float(scalar.evaluate(variables)), name, scalar.path)  # type: ignore[union-attr]
        for lab, scalar in given.items()
    }


def _scalar(name: str, param: Param, value: Value | None, variables, labels, prefix):
    if value is None:
        if param.required:
            raise StudyError(
                f"{prefix}.{name}: parameter {name!r} is required: set it in [fixed] or the sweep"
            )
        return param.default
    v = value.evaluate(variables)  # type: ignore[union-attr]
    if param.kind in ("angle", "number"):
        return checked(param, float(v), name, value.path)  # type: ignore[arg-type]
    if param.kind == "int":
        return int(checked(param, v, name, value.path))  # type: ignore[arg-type]
    if param.kind == "label":
        try:
            return agent_for(v, label_index(labels))
        except AgentValueError as exc:
            raise StudyError(f"{value.path}: {exc}") from None
    return v
