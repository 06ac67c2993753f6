"""Where a dotted key is set in a TOML text (tomllib gives values, not positions), for errors at
FILE:LINE:COL: scenario files and training recipes."""

from __future__ import annotations

import re

from strelc.source import Span


def locate(text: str, dotted: str) -> Span | None:
    """Where ``dotted`` (``graph.rules[0].radius``) is set in the TOML text, as well as a line search can tell."""
    parts = [p.split("[")[0] for p in dotted.split(".")]
    lines = [code_only(line) for line in text.splitlines()]
    start = 0
    for depth in range(len(parts) - 1, 0, -1):  # after the deepest [table] header that exists
        header = re.compile(r"^\s*\[+\s*" + re.escape(".".join(parts[:depth])) + r"\s*\]+")
        hit = next((i for i, line in enumerate(lines) if header.match(line)), None)
        if hit is not None:
            start = hit
            break
    key = re.compile(r"(^|[\s{,])(" + re.escape(parts[-1]) + r")\s*=")
    for i in range(start, len(lines)):
        m = key.search(lines[i])
        if m:
            col = m.start(2) + 1
            return Span(i + 1, col, i + 1, col + len(parts[-1]))
    return None


def code_only(line: str) -> str:
    """A TOML line with its comment and the insides of its strings blanked (same columns), so that
    ``# radius = 2`` or ``name = "radius = 2"`` is not taken for where a key is set."""
    out, quote, i = [], "", 0
    while i < len(line):
        c = line[i]
        if quote:
            if c == "\\" and quote == '"' and i + 1 < len(line):
                out.append("  ")
                i += 2
                continue
            out.append(c if c == quote else " ")
            quote = "" if c == quote else quote
        elif c == "#":
            break
        else:
            out.append(c)
            quote = c if c in "\"'" else ""
        i += 1
    return "".join(out)
