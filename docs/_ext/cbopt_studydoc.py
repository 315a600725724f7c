"""Generate the study-file tables from the code (at ``builder-inited``).

Writes ``_generated/study_*.md``, which ``studies/reference.md`` includes: the
keys a study file may hold, the parameter kinds, every registered task with its
parameters (kind, default, constraints, description) and metrics (kind, usable,
description), the plot kinds and their options, the sweep modes and functions, the
random-sweep distributions, the closed-form boundaries and the report generators.
Everything listed comes from `cbopt.study`; the few hand-written descriptions here
are checked against the code's lists, and a name the code has but this file does not
describe is a Sphinx warning (so ``-W`` fails the build instead of letting it drift).
"""

from __future__ import annotations

import inspect
from pathlib import Path

from sphinx.util import logging

from cbopt.study import axes, plan, registry, report, spec, sweeps, values
from cbopt.study.boundaries import BOUNDARIES
from cbopt.study.executors import EXECUTORS

LOG = logging.getLogger(__name__)

TOP_KEYS = {
    "name": "folder-safe name; results go to `<results>/<name>/` (`<name>-tiny` in tiny mode)",
    "description": "free text, printed at the top of the report",
    "task": "the task of a one-part study, or the default task of every part",
    "imports": "modules imported first (they may register tasks and report generators)",
    "chunk_size": "cases per worker task (integer >= 1; default automatic)",
    "fixed": "parameters shared by every case (with parts: by every part)",
    "sweep": "the sweep of a one-part study (one of `grid`, `zip`, `random`, `cases`)",
    "metrics": "result keys reported and exported (default metrics of every part)",
    "plots": "figures of a one-part study",
    "parts": "`[parts.<name>]` tables, each a task with its own fixed values, sweep, plots",
    "report": "`generators = [...]`, extra report sections, and their option tables",
    "tiny": "overrides of the same shape as the file, applied by `--tiny`",
}
PART_KEYS = {
    "task": "the part's task (default: the top-level `task`)",
    "description": "free text, printed in the part's report section",
    "fixed": "the part's fixed parameters (they win over the top-level `[fixed]`)",
    "sweep": "the part's sweep",
    "metrics": "the part's metrics (default: the top-level `metrics`)",
    "plots": "the part's figures",
}
KINDS = {
    "angle": 'a number (radians) or an angle expression: `"pi/3"`, `"30deg"`, `"(s + d)/2"`',
    "number": 'a number or a unit-free expression: `"2*pi"`, `"1e-3"`',
    "int": "an integer",
    "bool": "`true` or `false`",
    "str": "a string (some parameters take one of a fixed set)",
    "label": "an agent label of the graph (integer or string)",
    "graph": 'a graph string such as `"1>2,2>3,3>1,4>1"`',
    "angles": "per-agent angles: a list in agent order, a table `{label = angle}`, or one angle",
    "numbers": "per-agent numbers, in the same forms",
}
PLOTS = {
    "outcome_map": "categorical map of `metric` (default `outcome`) over two swept parameters",
    "stability_map": "verdicts and largest real part of `<equilibrium>` over two parameters",
    "histogram": "counts of each value of `metric` (default `outcome`)",
    "loss_matrix": "fraction of runs in which each agent changed when another was lost",
    "line": "a numeric metric `y` against a swept parameter `x`",
}
OPTIONS = {
    "x": "swept numeric parameter on the horizontal axis",
    "y": "swept numeric parameter on the vertical axis (`line`: a numeric metric)",
    "xlabel": "axis label (default: the parameter name)",
    "ylabel": "axis label (default: the parameter or metric name)",
    "boundary": "a closed-form boundary drawn over the map (see below)",
    "metric": "the categorical metric drawn",
    "equilibrium": "an equilibrium name (`pure_shape_k1`, `circling`, ...)",
    "title": "figure title",
}
SWEEPS = {
    "grid": "every combination of the listed values (`[sweep.grid]`, one list per parameter)",
    "zip": "lists of equal length taken row by row",
    "random": "`n` draws (`sampler_seed`, default 0) from one distribution per parameter",
    "cases": "explicit cases, `[[sweep.cases]]` tables of parameters (any form `[fixed]` takes)",
}
DISTRIBUTIONS = {
    "uniform": "`uniform(lo, hi)`: uniform on [lo, hi)",
    "normal": "`normal(mean, std)`",
    "integers": "`integers(lo, hi)`: integers lo <= k < hi",
    "choice": "`choice([v1, v2, ...])`: one of the listed values, equally likely",
}


def _checked(described: dict, actual, what: str) -> None:
    """Warn (an error under -W) when the code has a name this file does not describe."""
    missing = [k for k in actual if k not in described]
    if missing:
        LOG.warning("study reference: %s not described here: %s", what, ", ".join(missing))


def _code(text: object) -> str:
    return f"`{text}`"


def _default(param: registry.Param) -> str:
    if param.required:
        return "required"
    value = param.default
    if value is None:
        return "automatic"
    if isinstance(value, bool):
        return _code("true" if value else "false")
    if isinstance(value, str):
        return _code(f'"{value}"')
    return _code(repr(value))


def _notes(param: registry.Param) -> str:
    notes = []
    if param.choices:
        notes.append("one of " + ", ".join(_code(f'"{c}"') for c in param.choices))
    if param.positive:
        notes.append("> 0")
    return "; ".join(notes)


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return [*out, ""]


def _keys() -> list[str]:
    _checked(TOP_KEYS, spec.TOP_KEYS, "top-level keys")
    _checked(PART_KEYS, spec.PART_KEYS, "part keys")
    lines = ["(study-keys-table)=", "## Keys of a study file", ""]
    lines += _table(["key", "meaning"], [[_code(k), TOP_KEYS[k]] for k in spec.TOP_KEYS])
    lines += ["Keys of a `[parts.<name>]` table:", ""]
    lines += _table(["key", "meaning"], [[_code(k), PART_KEYS[k]] for k in spec.PART_KEYS])
    return lines


def _kinds() -> list[str]:
    kinds = values.SCALAR_KINDS + values.VECTOR_KINDS
    _checked(KINDS, kinds, "parameter kinds")
    lines = ["(study-kinds-table)=", "### Parameter kinds", ""]
    lines += _table(["kind", "accepted values"], [[_code(k), KINDS[k]] for k in kinds])
    return lines


def _params_table(task: registry.Task) -> list[str]:
    rows = [
        [_code(name), p.kind, _default(p), _notes(p), p.doc]
        for name, p in task.all_params().items()
    ]
    return _table(["parameter", "kind", "default", "constraint", "meaning"], rows)


def _metrics_table(task: registry.Task) -> list[str]:
    if task.metrics is None:
        return ["This task does not describe its metrics; they are not checked.", ""]
    rows = [[_code(name), m.kind, "yes" if m.usable else "no", m.doc] for name, m in task.metrics]
    return _table(["metric", "kind", "usable", "meaning"], rows)


def _tasks() -> list[str]:
    lines = ["(study-tasks-table)=", "### The registered tasks", ""]
    rows = []
    for name in registry.task_names():
        task = registry.get_task(name)
        rows.append([f"[{_code(name)}](#study-task-{name})", task.version, task.doc])
    lines += _table(["task", "version", "what one case computes"], rows)
    for name in registry.task_names():
        task = registry.get_task(name)
        fn = f"{task.fn.__module__}.{task.fn.__qualname__}"
        summary = (inspect.getdoc(task.fn) or "").split("\n\n")[0].replace("\n", " ")
        lines += [f"(study-task-{name})=", f"### Task `{name}`", ""]
        lines += [f"{summary} Version {task.version}; function {{func}}`{fn}`.", ""]
        lines += ["Parameters:", "", *_params_table(task), "Metrics:", "", *_metrics_table(task)]
    holders = [[_code(f"<{k}>"), doc] for k, (_, doc) in registry.PLACEHOLDERS.items()]
    lines += ["(study-placeholders-table)=", "### Placeholders in metric names", ""]
    lines += _table(["placeholder", "stands for"], holders)
    return lines


def _plots() -> list[str]:
    _checked(PLOTS, spec.PLOT_OPTIONS, "plot kinds")
    every = {o for options in spec.PLOT_OPTIONS.values() for o in options}
    _checked(OPTIONS, every, "plot options")
    lines = ["(study-plots-table)=", "### Plot kinds and options", ""]
    rows = []
    for kind, options in spec.PLOT_OPTIONS.items():
        opts = ", ".join(f"**`{o}`**" if req else _code(o) for o, req in options.items())
        rows.append([_code(kind), PLOTS[kind], opts])
    lines += _table(["kind", "draws", "options (bold: required)"], rows)
    reads = {k: f"{o} (default `{d}`)" if d else o for k, (o, d, _) in plan.PLOT_METRICS.items()}
    lines += ["Options:", ""]
    lines += _table(["option", "meaning"], [[_code(o), OPTIONS[o]] for o in OPTIONS])
    lines += [
        "The metric a plot reads is checked at planning like `metrics`: "
        + "; ".join(f"`{k}` reads {v}" for k, v in reads.items())
        + "; `stability_map` reads `<equilibrium>.verdict` and `.max_real`.",
        "",
    ]
    rows = [[_code(b.name), _code(b.graph), b.label, b.note] for b in BOUNDARIES.values()]
    lines += ["(study-boundaries-table)=", "### Boundaries", ""]
    lines += _table(["boundary", "graph", "curve", "meaning"], rows)
    return lines


def _sweeps() -> list[str]:
    _checked(SWEEPS, sweeps.MODES, "sweep modes")
    _checked(DISTRIBUTIONS, axes.DISTRIBUTIONS, "distributions")
    lines = ["(study-sweeps-table)=", "### Sweep modes", ""]
    lines += _table(["mode", "cases"], [[_code(m), SWEEPS[m]] for m in sweeps.MODES])
    lines += [f"A study expands to at most {sweeps.MAX_CASES:,} cases per part.", ""]
    lines += ["(study-distributions-table)=", "### Distributions of a random sweep", ""]
    rows = [
        [_code(d), DISTRIBUTIONS[d], ", ".join(kinds)] for d, kinds in axes.DISTRIBUTIONS.items()
    ]
    lines += _table(["distribution", "draws", "parameter kinds"], rows)
    return lines


def _runtime() -> list[str]:
    lines = ["(study-generators-table)=", "### Report generators", ""]
    rows = []
    for name, fn in report.report_generators().items():
        doc = (inspect.getdoc(fn) or "").split("\n\n")[0].replace("\n", " ")
        rows.append([_code(name), doc or "(undocumented)"])
    lines += _table(["generator", "adds"], rows)
    lines += [f"Executors: {', '.join(_code(e) for e in EXECUTORS)}.", ""]
    return lines


def tables() -> dict[str, str]:
    """The Markdown of every generated table, by file name."""
    registry.task_names()  # registers the built-in tasks and their report generators
    head = ["<!-- generated by docs/_ext/cbopt_studydoc.py from cbopt.study -->", ""]
    parts = {
        "study_keys.md": _keys,
        "study_kinds.md": _kinds,
        "study_tasks.md": _tasks,
        "study_plots.md": _plots,
        "study_sweeps.md": _sweeps,
        "study_generators.md": _runtime,
    }
    return {name: "\n".join(head + fn()) for name, fn in parts.items()}


def generate(app) -> None:
    """Write ``_generated/study_*.md`` where their text changed."""
    out = Path(app.srcdir) / "_generated"
    out.mkdir(parents=True, exist_ok=True)
    for name, text in tables().items():
        path = out / name
        if not path.exists() or path.read_text() != text:
            path.write_text(text)


def setup(app):
    app.connect("builder-inited", generate)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
