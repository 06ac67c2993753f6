"""The explanation tree and its one text renderer.

Each node says which sub-formula, at which step and agent, has which value and why; its
children are the operands that decide it (one, except where a route is shown with the
operand that is its bottleneck).  A node's value is ``sign * child.value`` for its deciding
child, so a reader (or a test) can follow the chain down to an atom.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from strelc.source import Source
from strelc.syntax import ast

#: Source text longer than this is cut with an ellipsis in the rendered tree.
TEXT_WIDTH = 56


@dataclass(frozen=True)
class Explanation:
    """Why ``formula`` has ``value`` at step ``t`` and ``agent`` (0-based; rendered 1-based).

    ``route``: the agents of the deciding route of a spatial operator (``None``: not a spatial
    node, or no admissible route at all) and ``length`` its length in the bound's distance
    function; ``route_values``: (agent, operand value) along the route as the operator combines
    them (reach: the strict prefix's left values, then the endpoint's right value).
    """

    formula: ast.Formula
    t: int
    agent: int
    value: float
    why: str
    children: tuple[Explanation, ...] = ()
    sign: int = 1  # parent value = sign * this value, when this is the parent's deciding child
    route: tuple[int, ...] | None = None
    length: float | None = None
    route_values: tuple[tuple[int, float], ...] = field(default=())


@dataclass(frozen=True)
class Report:
    """An explanation of one spec at (t, agent), with what the header line says."""

    spec: str
    t: int
    agent: int
    team: float | None  # the team value when the agent was chosen as the team's deciding one
    tree: Explanation
    note: str = ""
    source: Source | None = None
    labels: tuple[str, ...] = ()


def fmt_value(v: float) -> str:
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.4g}"


def agent_name(j: int, labels: tuple[str, ...]) -> str:
    return f"{j + 1} ({labels[j]})" if j < len(labels) and labels[j] else str(j + 1)


def source_text(f: ast.Formula, source: Source | None, width: int | None = TEXT_WIDTH) -> str:
    """The sub-formula as written (its span in the file), else its canonical form; one line, cut."""
    from strelc.syntax.printer import format_formula

    span = getattr(f, "span", None)
    if source is not None and span is not None and span.end > span.start:
        text = source.text[span.start:span.end]
    else:
        text = format_formula(f)
    text = " ".join(text.split())
    return text if width is None or len(text) <= width else text[: width - 1] + "…"


def location(f: ast.Formula) -> str:
    span = getattr(f, "span", None)
    return f"{span.line}:{span.column}" if span is not None and span.line else "-"


def render(report: Report) -> str:
    """The tree as indented lines: ``line:col  text  = value  (t, agent): why``."""
    head = f"spec {report.spec} at t={report.t}, agent {agent_name(report.agent, report.labels)}: " \
           f"{fmt_value(report.tree.value)}"
    if report.team is not None:
        head += f"  (the team value {fmt_value(report.team)} is the min over agents; this agent decides it)"
    lines = [head]
    if report.note:
        lines.append(f"note: {report.note}")

    def walk(e: Explanation, depth: int) -> None:
        where = f"t={e.t}, agent {agent_name(e.agent, report.labels)}"
        lines.append(f"{'  ' * depth}{location(e.formula):>6}  {source_text(e.formula, report.source)}"
                     f"  = {fmt_value(e.value)}  [{where}] {e.why}")
        for c in e.children:
            walk(c, depth + 1)

    walk(report.tree, 0)
    return "\n".join(lines)


def report_json(report: Report) -> dict[str, Any]:
    """The report as plain JSON-ready data (infinities as the strings of strelc.jsonio)."""
    from strelc.jsonio import json_ready

    def node(e: Explanation) -> dict[str, Any]:
        span = getattr(e.formula, "span", None)
        out: dict[str, Any] = {"line": span.line if span else 0, "column": span.column if span else 0,
                               "text": source_text(e.formula, report.source, None), "t": e.t, "agent": e.agent + 1,
                               "value": json_ready(e.value), "why": e.why}
        if e.route is not None:
            out["route"] = [a + 1 for a in e.route]
            out["length"] = json_ready(e.length)
        if e.children:
            out["children"] = [node(c) for c in e.children]
        return out

    return {"spec": report.spec, "t": report.t, "agent": report.agent + 1, "team": json_ready(report.team),
            "note": report.note, "tree": node(report.tree)}


def deciding_route(e: Explanation) -> Explanation | None:
    """The first node (top down) with a route of at least one hop, else the first with any route."""
    found: list[Explanation] = []

    def walk(n: Explanation) -> None:
        if n.route is not None:
            found.append(n)
        for c in n.children:
            walk(c)

    walk(e)
    return next((n for n in found if len(n.route or ()) > 1), found[0] if found else None)
