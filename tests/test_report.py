"""Tests for the Markdown stability report, ``cbopt stability --report``.

The report is read back as a user would: its summary table and sections are matched
against the same run's ``--json`` answer, its figures are opened with PIL, and the
branch eigenvalues it prints are compared, at the printed precision, with the numeric
ones beside them and with the general branch block recomputed here (circling
and pure shape: roots of l^2 - tr l + det; rectilinear: -cos(alpha_b)/rho_tilde_b and 0).
"""

import contextlib
import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cbopt.cli import main

PI = math.pi
FIG2 = "1>2,2>3,3>1,4>1"
FIG2A = "pi/3,4*pi/3,pi/3,pi/6"
FIG2B = "pi/3,pi/4,5*pi/12,pi/6"
PRINTED = 1e-6  # the report prints 6 decimals
_NUM = r"[+-]\d+\.\d+"
COMPLEX = re.compile(rf"^({_NUM}) ([+-]) (\d+\.\d+)j$")


def report(folder: Path, graph: str, alpha: str, name: str = "report.md"):
    """Run ``cbopt stability --report --json``; return (path, markdown, JSON answer)."""
    path = folder / "reports" / name  # the folder does not exist yet
    out = io.StringIO()
    argv = ["stability", "--graph", graph, "--alpha", alpha, "--report", str(path), "--json"]
    try:
        with contextlib.redirect_stdout(out):
            code = main(argv)
    except Exception as exc:
        pytest.fail(f"cbopt {' '.join(argv)} raised {type(exc).__name__}: {exc}")
    assert code == 0
    answer = json.loads(out.getvalue())
    assert answer["report"] == str(path)
    return path, path.read_text(), answer


@pytest.fixture(scope="module")
def fig2b(tmp_path_factory):
    return report(tmp_path_factory.mktemp("fig2b"), FIG2, FIG2B, "fig2b.md")


@pytest.fixture(scope="module")
def fig2a(tmp_path_factory):
    return report(tmp_path_factory.mktemp("fig2a"), FIG2, FIG2A, "fig2a.md")


def cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def table_rows(lines: list[str]) -> list[list[str]]:
    """Body rows of the first Markdown table in `lines` (header and rule skipped)."""
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append(cells(line))
    return rows


def sections(markdown: str) -> dict[str, list[list[str]]]:
    """``## heading`` -> its lines; a repeated heading keeps a list of bodies."""
    out: dict[str, list[list[str]]] = {}
    heading = None
    for line in markdown.splitlines():
        if line.startswith("## "):
            heading = line[3:].strip()
            out.setdefault(heading, [])
            out[heading].append([])
        elif heading is not None:
            out[heading][-1].append(line)
    return out


def summary(markdown: str) -> list[list[str]]:
    lines = markdown.splitlines()
    return table_rows(lines[lines.index("## Summary") :])


def parse_complex(text: str) -> complex:
    m = COMPLEX.match(text)
    assert m, text
    imag = float(m[3]) * (1 if m[2] == "+" else -1)
    return complex(float(m[1]), imag)


def eigenvalue_rows(body: list[str]) -> list[tuple[str, complex, complex, complex | None]]:
    """(block, tau, t, closed form or None) from a section's eigenvalue table."""
    start = next(i for i, line in enumerate(body) if line.startswith("| block |"))
    out = []
    for row in table_rows(body[start:]):
        block, tau, t, closed = row
        cf = parse_complex(closed) if closed else None
        out.append((block, parse_complex(tau), parse_complex(t), cf))
    return out


def branch_eigenvalues(a_ref, a_b, tau=0.0):
    """General branch block: roots of l^2 - tr l + det."""
    det = 2 * math.sin(a_ref - tau) ** 2
    tr = -(math.sin(a_ref - tau) / math.sin(a_b - tau)) * (
        2 * math.cos(a_b - 2 * tau) - math.cos(a_b)
    )
    return np.roots([1.0, -tr, det])


def assert_close_multiset(got, want, tol):
    got, want = list(got), list(want)
    assert len(got) == len(want), (got, want)
    for w in want:
        j = min(range(len(got)), key=lambda i: abs(got[i] - w))
        assert abs(got[j] - w) <= tol, (got, want)
        got.pop(j)


def image_links(markdown: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)


def assert_report_matches_json(path: Path, markdown: str, answer: dict) -> None:
    """Figures exist and are PNGs; each equilibrium is named once, with its verdict."""
    for link in image_links(markdown):
        assert Path(link).name == link  # beside the report
        with Image.open(path.parent / link) as im:
            assert im.format == "PNG"
    rows = summary(markdown)
    assert len(rows) == len(answer["equilibria"])
    names = [row[0] for row in rows]
    assert len(set(names)) == len(names), f"equilibria share a name: {names}"
    bodies = sections(markdown)
    for row, e in zip(rows, answer["equilibria"], strict=True):
        name, exists, verdict, _, neutral = row
        assert e["kind"] in name
        if e["k"] is not None:
            assert f"k = {e['k']}" in name
        assert exists == ("yes" if e["exists"] else "no")
        assert verdict == (e["verdict"] if e["exists"] else "-")
        (body,) = bodies[name]
        text = "\n".join(body)
        if e["exists"]:
            assert neutral == str(e["neutral_modes"])
            assert f"**Verdict: {e['verdict']}**" in text
        else:
            assert f"Does not exist: {e['reason']}" in text


# --- Fig 2b: circling, a stable and an unstable pure shape --------------------------------


def test_fig2b_report_names_every_equilibrium_with_its_verdict(fig2b):
    path, markdown, answer = fig2b
    assert path.exists()
    assert markdown.startswith(f"# Stability report: `{FIG2}`")
    assert_report_matches_json(path, markdown, answer)
    assert len(image_links(markdown)) >= 3  # an eigenvalue plane per existing equilibrium
    verdicts = {(e["kind"], e["k"]): e.get("verdict") for e in answer["equilibria"]}
    assert verdicts[("circling", 1)] == "stable"
    assert verdicts[("pure_shape", 2)] == "unstable"


def test_fig2b_branch_eigenvalues_match_the_closed_form(fig2b):
    _, markdown, answer = fig2b
    a1, a4 = PI / 3, PI / 6
    bodies = sections(markdown)
    checked = 0
    for row, e in zip(summary(markdown), answer["equilibria"], strict=True):
        if not e["exists"]:
            continue
        (body,) = bodies[row[0]]
        table = eigenvalue_rows(body)
        agent4 = [(tau, t, cf) for block, tau, t, cf in table if block == "agent 4"]
        cycle = [(tau, t, cf) for block, tau, t, cf in table if block == "cycle"]
        for tau, t, cf in agent4:  # printed closed form equals the numeric eigenvalue
            assert abs(cf - tau) <= PRINTED * 1.01
            assert t == tau  # rho_ref = 1
        assert all(cf is None for _, _, cf in cycle)  # no closed form for a 3-cycle
        assert_close_multiset([r[0] for r in agent4], branch_eigenvalues(a1, a4, e["tau"]), 1e-6)
        numeric = [complex(*p) for p in e["agents"]["4"]["eigenvalues_tau"]]
        assert_close_multiset([r[0] for r in agent4], numeric, PRINTED)
        cycle_json = [complex(*p) for p in e["cycle_eigenvalues_tau"]]
        assert_close_multiset([r[0] for r in cycle], cycle_json, PRINTED)
        checked += 1
    assert checked == 3  # circling, pure shape k = 1 (the same) and k = 2


def test_fig2b_report_gives_the_circle(fig2b):
    _, markdown, _ = fig2b
    (body,) = sections(markdown)["circling (k = 1)"]
    text = "\n".join(body)
    radius = 1 / (2 * math.sin(PI / 3))  # circling: R = rho_12 / (2 |sin alpha_1|)
    assert f"radius {radius:.6f} rho_ref" in text
    rows = {row[0]: row for row in table_rows(body)}
    assert float(rows["4"][4]) == pytest.approx(60.0, abs=1e-3)  # lag of agent 4, deg


# --- Fig 2a: rectilinear, collinear bearings ----------------------------------------------


def test_fig2a_neutral_modes_are_explained(fig2a):
    path, markdown, answer = fig2a
    assert_report_matches_json(path, markdown, answer)
    (body,) = sections(markdown)["rectilinear"]
    line = next(line for line in body if line.startswith("Neutral modes:"))
    m = re.fullmatch(r"Neutral modes: (\d+); (.+)\.", line)
    assert m, line
    assert m[1] == "2"
    why = m[2]
    assert "collinear" in why and "non-collinear" not in why
    assert "side-length" in why  # the free ratio of the cycle's sides
    assert "branch" in why  # the free distance of agent 4


def test_fig2a_rectilinear_eigenvalues(fig2a):
    _, markdown, answer = fig2a
    rect = next(e for e in answer["equilibria"] if e["kind"] == "rectilinear")
    (body,) = sections(markdown)["rectilinear"]
    table = eigenvalue_rows(body)
    rt4 = rect["agents"]["4"]["rho_tilde"]
    agent4 = [tau for block, tau, _, _ in table if block == "agent 4"]
    closed = [cf for block, _, _, cf in table if block == "agent 4"]
    assert_close_multiset(agent4, closed, PRINTED * 1.01)
    # remark after Prop 4.1: branch eigenvalues -cos(alpha_4)/rho_tilde_4 and 0
    assert_close_multiset(agent4, [-math.cos(PI / 6) / rt4, 0.0], PRINTED)
    # collinear 3-cycle: transverse eigenvalue -sum cos(alpha_i)/rho_tilde_i
    alpha = {"1": PI / 3, "2": 4 * PI / 3, "3": PI / 3}
    transverse = -sum(math.cos(a) / rect["agents"][i]["rho_tilde"] for i, a in alpha.items())
    cycle = [tau for block, tau, _, _ in table if block == "cycle"]
    assert_close_multiset(cycle, [0.0, transverse], PRINTED)


# --- graphs of several components ---------------------------------------------------------


@pytest.mark.filterwarnings("error")  # its eigenvalue planes are empty: no legend warning
def test_disconnected_graph_of_two_2_cycles(tmp_path):
    # both pairs circle (alphas sum to pi); a lone 2-cycle has no shape modes
    path, markdown, answer = report(tmp_path, "1>2,2>1,3>4,4>3", "pi/3,2*pi/3,pi/4,3*pi/4")
    assert {e["component"] for e in answer["equilibria"]} == {0, 1}
    assert_report_matches_json(path, markdown, answer)


def test_disconnected_graph_names_each_component(tmp_path):
    graph = "1>2,2>1,3>1,4>5,5>4,6>4"
    path, markdown, answer = report(tmp_path, graph, "pi/3,2*pi/3,0.4,pi/4,3*pi/4,0.3")
    assert {e["component"] for e in answer["equilibria"]} == {0, 1}
    assert_report_matches_json(path, markdown, answer)
