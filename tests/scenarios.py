"""The test scenarios several test modules start from, each test stating only what it varies: two
agents (agent 1 moves, agent 0 stays put, robust semantics, a proximity graph), and one unbounded
double integrator that must end far out (``far``)."""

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


FAR_SPEC = "signal x, y;\nspec far = F[6, 6] (x + y >= 5);\n"


def far_text(velocities: str = "[[0.0, 0.0]]", dt: float | None = None, extra: str = "") -> str:
    """One double integrator from the origin, unbounded controls, PSO's box [-1, 1], no [graph];
    ``extra`` (whole tables: cost, constraints) goes at the end."""
    dt_line = "" if dt is None else f"dt = {dt}\n"
    return f"""horizon = 6
[spec]
file = "far.strel"
[agents]
count = 1
[initial]
positions = [[0.0, 0.0]]
velocities = {velocities}
[dynamics]
model = "double_integrator"
{dt_line}bounds = "none"
[synth]
search_box = [-1.0, 1.0]
{extra}"""


def write_far(folder: Path, **options: object) -> Path:
    """``folder/far.strel`` and ``folder/far.toml`` (:func:`far_text` with ``options``)."""
    (folder / "far.strel").write_text(FAR_SPEC)
    path = folder / "far.toml"
    path.write_text(far_text(**options))  # type: ignore[arg-type]
    return path
