"""Diagnostics are values; this module renders them and defines the user-error exceptions.

User mistakes raise a :class:`StrelError` subclass (the CLI turns them into exit code 1);
anything else escaping is a compiler bug (exit code 4, with its traceback).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from strelc.source import Source, Span


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One message about one place in a source file."""

    message: str
    span: Span | None = None
    severity: str = "error"
    code: str = ""
    source: Source | None = field(default=None, compare=False)

    @property
    def line(self) -> int:
        return self.span.line if self.span else 0

    @property
    def column(self) -> int:
        return self.span.column if self.span else 0

    def render(self) -> str:
        """``FILE:LINE:COL: error: message``, the source line, and a caret under the column."""
        name = self.source.name if self.source else "<input>"
        if self.span is None:
            return f"{name}: {self.severity}: {self.message}"
        head = f"{name}:{self.span.line}:{self.span.column}: {self.severity}: {self.message}"
        if self.source is None:
            return head
        text = self.source.line_text(self.span.line).expandtabs(1)
        if not text:
            return head
        width = 1
        if self.span.end_line == self.span.line and self.span.end_column > self.span.column:
            width = self.span.end_column - self.span.column
        caret = " " * (self.span.column - 1) + "^" + "~" * (width - 1)
        return f"{head}\n    {text}\n    {caret}"


def render_all(diagnostics: Sequence[Diagnostic]) -> str:
    return "\n".join(d.render() for d in diagnostics)


class StrelError(Exception):
    """Base of every error caused by the user's input (spec, trace, scenario, arguments)."""

    def __init__(self, message: str, diagnostics: Sequence[Diagnostic] = ()) -> None:
        super().__init__(message)
        self.message = message
        self.diagnostics: tuple[Diagnostic, ...] = tuple(diagnostics)

    @property
    def line(self) -> int:
        return self.diagnostics[0].line if self.diagnostics else 0

    @property
    def column(self) -> int:
        return self.diagnostics[0].column if self.diagnostics else 0

    def render(self) -> str:
        if self.diagnostics:
            return render_all(self.diagnostics)
        return self.message if " error: " in f" {self.message}" else f"error: {self.message}"

    def __str__(self) -> str:
        return self.render()


class StrelSyntaxError(StrelError):
    """The text does not parse.  ``recovered``: when the declarations around each syntax error
    were skipped and the rest parsed, (that Program, the skipped texts), so that the checker
    can report the later mistakes too; else None."""

    recovered: tuple[Any, tuple[str, ...]] | None = None


class StrelCheckError(StrelError):
    """The text parses but is ill-formed (names, types, intervals, cycles)."""


class TraceError(StrelError):
    """A trace (arrays or .npz file) has a wrong key, shape, dtype or value."""


class ScenarioError(StrelError):
    """A scenario file has a missing or ill-typed key."""


class UnsupportedError(StrelError):
    """The spec is valid STREL but this backend/semantics cannot evaluate it."""


def error_from(source: Source, span: Span | None, message: str, cls: type[StrelError] = StrelCheckError) -> StrelError:
    """One-diagnostic error at ``span`` of ``source``."""
    d = Diagnostic(message, span, source=source)
    return cls(d.render(), [d])
