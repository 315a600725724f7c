"""``cbopt robust`` and the ``robustness`` report: Monte Carlo beside the small-signal answer.

`robust_study` writes a study file for the ``robust`` task (one part, swept
over noise levels and ``runs`` seeds), runs it through the study runner
(resumable: a rerun of the same question reuses the stored runs; Dask when
asked) and summarises each noise level (`cbopt.robust.montecarlo.summarise`),
with the exact sensitivities and stable alpha intervals of
`cbopt.robust.sensitivity` beside them. The ``robustness`` report generator
does the same for every part of a study file (``studies/robustness.toml``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..robot import RobotModel, RobotModelError
from ..study.report import ReportContext
from ..study.tasks import system_from_params
from .montecarlo import named_equilibrium, summarise
from .sensitivity import REACH, sensitivity, stable_alpha_interval

__all__ = ["by_level", "robust_study", "robustness_report", "small_signal", "study_text"]


def small_signal(
    system,
    name: str,
    speed: Sequence[float] | None = None,
    u_max: float = 0.0,
    saturation: str = "hard",
) -> dict:
    """Sensitivities and stable alpha intervals of the station `name` (JSON-ready).

    The answer is that of the unsaturated law, exact for a hard limit ``u_max``
    above the station's steady turn rate (the clip is inactive near it).
    Raises `cbopt.robot.RobotModelError` where the theory does not cover the
    agents: speeds other than 1, a smooth saturation (it moves the station), a
    hard limit the steady turn rate reaches (0: no limit).
    """
    RobotModel(speed=None if speed is None else tuple(speed)).require_analysable(
        system.n, "the small-signal analysis"
    )
    eq = named_equilibrium(system, name)
    rate = float(np.max(np.abs(_steady_turn_rate(eq))))
    if u_max > 0 and saturation == "smooth":
        raise RobotModelError(
            "the small-signal analysis covers a hard turn-rate limit only: u_max tanh(u/u_max) "
            "moves the station itself"
        )
    if u_max > 0 and rate >= u_max:
        raise RobotModelError(
            f"the station turns at {rate:.4g} rad per time (rho_ref = 1), at or above u_max = "
            f"{u_max:g}: it is saturated, and the small-signal analysis does not apply"
        )
    s = sensitivity(eq)
    g = system.graph
    pairs = lambda z: [[float(v.real), float(v.imag)] for v in np.ravel(z)]  # noqa: E731
    return {
        "eigenvalues_tau": pairs(s.eigenvalues_tau),
        "max_real_tau": float(np.max(s.eigenvalues_tau.real)),
        "d_max_real_d_alpha": {
            str(lab): float(s.d_eigenvalues_d_alpha[np.argmax(s.eigenvalues_tau.real), k].real)
            for k, lab in enumerate(g.labels)
        },
        "d_eigenvalues_d_alpha": {
            str(lab): pairs(s.d_eigenvalues_d_alpha[:, k]) for k, lab in enumerate(g.labels)
        },
        "lag": {str(lab): float(s.lag[i]) for i, lab in enumerate(g.labels)},
        "d_lag_d_alpha": {
            str(lab): [float(v) for v in s.d_lag_d_alpha[i]] for i, lab in enumerate(g.labels)
        },
        "d_eigenvalues_d_mu_error": 0.0,
        "transverse_t": [float(v) for v in s.transverse_t],
        "d_transverse_d_mu_error": [float(v) for v in s.d_transverse_d_mu_error],
        "stable_alpha_interval": {
            str(lab): list(stable_alpha_interval(eq, i)) for i, lab in enumerate(g.labels)
        },
        "turn_rate": rate,
    }


def _steady_turn_rate(eq) -> np.ndarray:
    """Each agent's turn rate on the station at reference length 1 (rad per time)."""
    from .._shape_numeric import controls_numeric

    s = eq.system
    return controls_numeric(s.alpha, eq.theta, eq.rho_tilde, s.alpha, s.mu)


def by_level(records, labels: Sequence[str]) -> list[dict]:
    """`summarise` of the done runs at each noise level, in increasing noise."""
    done = [r for r in records if r.status == "done"]
    levels = sorted({float(r.params["noise"]) for r in done})
    out = []
    for level in levels:
        runs = [r.result for r in done if float(r.params["noise"]) == level]
        out.append({"noise": level, **summarise(runs, labels)})
    return out


def study_text(
    system, name: str, noise: Sequence[float], runs: int, options: Mapping[str, object]
) -> str:
    """The TOML study file of a `robust_study` question."""
    g = system.graph
    fixed = {
        "graph": g.to_string(),
        "alpha": [float(a) for a in system.alpha],
        "mu": [float(m) for m in system.mu],
        "equilibrium": name,
        **options,
    }
    body = json.dumps([fixed, list(noise), runs], sort_keys=True)
    digest = hashlib.sha256(body.encode()).hexdigest()[:12]
    lines = [f'name = "robust-{digest}"', 'task = "robust"', "", "[fixed]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in fixed.items()]
    lines += ["", "[sweep.grid]", f"noise = {json.dumps([float(v) for v in noise])}"]
    lines += [f'seed = "range(0, {int(runs)})"', ""]
    return "\n".join(lines)


def robust_study(
    system,
    name: str,
    noise: Sequence[float],
    runs: int,
    options: Mapping[str, object],
    results: str | Path,
    executor: str = "serial",
    scheduler: str | None = None,
    workers: int | None = None,
) -> dict:
    """Run (or resume) the Monte-Carlo study and return its JSON-ready answer."""
    from ..study import collect, load_study, plan_study, run_study

    named_equilibrium(system, name)  # refuse before anything is written
    folder = Path(results)
    folder.mkdir(parents=True, exist_ok=True)
    text = study_text(system, name, noise, runs, options)
    path = folder / f"{text.split(chr(34))[1]}.toml"
    path.write_text(text)
    spec = load_study(path)
    run_study(
        spec,
        results=folder,
        executor=executor,
        scheduler=scheduler,
        workers=workers,
        progress=False,
    )
    records = next(iter(collect(plan_study(spec), folder).values()))
    labels = [str(lab) for lab in system.graph.labels]
    out = {"equilibrium": name, "study": str(path), "levels": by_level(records, labels)}
    try:
        limit = (float(options.get("u_max", 0.0)), str(options.get("saturation", "hard")))
        out["small_signal"] = small_signal(system, name, options.get("speed"), *limit)
    except RobotModelError as exc:
        out["small_signal"], out["small_signal_refused"] = None, str(exc)
    return out


def robustness_report(context: ReportContext) -> list[str]:
    """Per part: fractions with intervals per noise level, the small-signal answer, figures."""
    from ..plotting.robust import robust_figures

    lines: list[str] = []
    for part in context.spec.parts:
        records = context.records.get(part.name, [])
        done = [r for r in records if r.status == "done"]
        if not done:
            continue
        system = system_from_params(done[0].params)
        name = str(done[0].params["equilibrium"])
        labels = [str(lab) for lab in system.graph.labels]
        levels = by_level(records, labels)
        lines += [f"## Robustness: {part.name} ({name})", ""]
        lines += _level_table(levels, labels)
        first = done[0].params
        speed = [float(first[f"speed.{lab}"]) for lab in labels]
        limit = (float(first["u_max"]), str(first["saturation"]))
        try:
            lines += _signal_lines(small_signal(system, name, speed, *limit), labels)
        except RobotModelError as exc:
            lines += [f"Small signal: not covered ({exc}).", ""]
        for fig in robust_figures(levels, context.folder, part.name):
            lines += [f"![{fig.stem}]({fig.name})", ""]
    return lines


def _level_table(levels: list[dict], labels: Sequence[str]) -> list[str]:
    head = ["noise (rad)", "runs", "all hold (95 % CI)", "collide"]
    head += [f"agent {lab} holds" for lab in labels] + ["worst lag error (rad)", "peak abs u"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    ci = lambda f: f"{f['fraction']:.2f} [{f['low']:.2f}, {f['high']:.2f}]"  # noqa: E731
    for lv in levels:
        cells = [f"{lv['noise']:.3g}", str(lv["within"]["runs"]), ci(lv["within"])]
        cells += [ci(lv["collided"])] + [ci(lv["agents"][lab]["within"]) for lab in labels]
        cells += [f"{lv['worst_lag_error']:.3g}", f"{lv['peak_u']:.3g}"]
        rows.append("| " + " | ".join(cells) + " |")
    return [*rows, ""]


def _signal_lines(signal: dict, labels: Sequence[str]) -> list[str]:
    out = [
        f"Small signal: largest real part {signal['max_real_tau']:+.4f} per unit tau; "
        f"steady turn rate {signal['turn_rate']:.4f} rad per time at rho_ref = 1.",
        "",
        "| agent | d(max Re)/d alpha | d lag / d own alpha | stable alpha error interval (rad) |",
        "|---|---|---|---|",
    ]
    for i, lab in enumerate(labels):
        lo, hi = (
            f"{v:+.4f}" if abs(v) < REACH else f"beyond {v:+.1f}"
            for v in signal["stable_alpha_interval"][lab]
        )
        out.append(
            f"| {lab} | {signal['d_max_real_d_alpha'][lab]:+.4f} | "
            f"{signal['d_lag_d_alpha'][lab][i]:+.4f} | [{lo}, {hi}] |"
        )
    return [*out, "", "Gain errors move no reduced eigenvalue or lag (mu is absent from the "
            "reduced model); they scale the transverse rates -mu_i.", ""]  # fmt: skip
