"""The wheel must carry every subpackage and the grammar; these read pyproject.toml and the tree."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _declared_packages() -> set[str]:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return set(data["tool"]["setuptools"]["packages"])


def test_every_subpackage_is_listed_in_pyproject() -> None:
    found = {"strelc"} | {
        "strelc." + ".".join(p.parent.relative_to(ROOT / "strelc").parts)
        for p in (ROOT / "strelc").rglob("__init__.py")
        if p.parent != ROOT / "strelc"
    }
    found |= {"strelc.grammar", "strelc.backends"}  # top-level grammar/ and backends/, linked into strelc/
    assert found == _declared_packages()


def test_grammar_is_shipped_as_package_data() -> None:
    text = resources.files("strelc.grammar").joinpath("strel.lark").read_text()
    assert "reach" in text


def test_backends_ship_from_the_top_level_folder() -> None:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert data["tool"]["setuptools"]["package-dir"]["strelc.backends"] == "backends"
    assert (ROOT / "backends" / "numpy.py").is_file()
    assert (ROOT / "strelc" / "backends").resolve() == (ROOT / "backends").resolve()


def test_torch_is_pinned_to_the_cpu_build_on_disk() -> None:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    extras = data["project"]["optional-dependencies"]
    torch_reqs = [r for reqs in extras.values() for r in reqs if r.startswith("torch")]
    assert torch_reqs and all(r == "torch==2.13.0" for r in torch_reqs)


def test_readme_opens_with_the_commands_ci_runs() -> None:
    readme = (ROOT / "README.md").read_text()
    blocks = [b.split("```", 1)[0].strip() for b in readme.split("```bash\n")[1:3]]
    ci = (ROOT / ".ci" / "run").read_text()
    assert len(blocks) == 2
    for cmd in blocks:
        assert cmd.replace("pip install", "pip install -q") in ci or cmd in ci, cmd


def test_every_benchmark_creates_the_directory_it_writes() -> None:
    """benchmarks/results/ is absent on a fresh clone: each writer makes its parent first."""
    import ast as pyast

    bench = Path(__file__).resolve().parents[1] / "benchmarks"
    for path in sorted(bench.glob("*.py")):
        tree = pyast.parse(path.read_text())
        for fn in [n for n in pyast.walk(tree) if isinstance(n, pyast.FunctionDef)]:
            calls = [c.func.attr for c in pyast.walk(fn) if isinstance(c, pyast.Call)
                     and isinstance(c.func, pyast.Attribute)]
            if "write_text" in calls or "write_bytes" in calls:
                assert "mkdir" in calls, f"{path.name}:{fn.name} writes a file without creating its directory"
