"""The two-agent test scenario several test modules start from (agent 1 moves, agent 0 stays put,
robust semantics, a proximity graph): each test states only what it varies."""

from __future__ import annotations

from pathlib import Path


def scenario_text(horizon: int = 4, controlled: str = "[1]", beta: float | None = None, extra: str = "") -> str:
    """The scenario TOML; ``extra`` (whole tables) goes at the end."""
    beta_line = "" if beta is None else f"beta = {beta}\n"
    return f"""horizon = {horizon}
[spec]
file = "s.strel"
[semantics]
name = "robust"
{beta_line}[agents]
controlled = {controlled}
[initial]
positions = [[0.0, 0.0], [1.0, 0.0]]
[graph]
rules = [{{ kind = "proximity", radius = 2.0 }}]
[signals]
builtin = ["x", "y"]
{extra}"""


def write_scenario(folder: Path, spec: str, text: str | None = None, **options: object) -> Path:
    """``folder/s.strel`` holding ``spec`` and ``folder/s.toml`` (``text``, else :func:`scenario_text`)."""
    (folder / "s.strel").write_text(spec)
    path = folder / "s.toml"
    path.write_text(scenario_text(**options) if text is None else text)  # type: ignore[arg-type]
    return path
