"""Every fenced command and Python block of README.md and docs/*.md runs, and quoted output is compared.

The blocks are found afresh in each file (a new block is tested without touching this file) and
run by Sybil in document order, one test per file, in a scratch directory holding a copy of
``examples/`` (so commands that write files write there).  Kinds:

* ```` ```python ````: executed in the file's namespace (later blocks see earlier names).
* ```` ```console ````: ``$ CMD`` lines run in bash (``strelc`` and ``python`` of this
  interpreter); the lines after a command, up to the next ``$``, are its expected output
  (stdout, stderr, or both).  Nothing quoted: only the exit status is checked (0, or not 0
  where the quoted output is an error).  A last quoted line ``...`` compares a prefix.
* ```` ```bash ````: each line a command, no output quoted.

An HTML comment just above a block changes how it runs (invisible on the rendered page):

* ``<!-- docs: skip REASON -->``: not run (installing, the whole test suite, minutes of training).
* ``<!-- docs: run CMD -->``: the block is the quoted output of CMD (a console block without ``$``).
* ``<!-- docs: replace OLD => NEW -->``: a long command shrunk: OLD becomes NEW before it runs.
* ``<!-- docs: numbers vary -->``: every number of the output compares as any number.
* ``<!-- docs: timings vary -->``: only durations (``0.151 s``) compare as any duration.
* ``<!-- docs: file NAME -->``: the block (of any kind: a spec, a scenario) is written to NAME.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

sybil = pytest.importorskip("sybil")
from sybil import Document, Example, Region, Sybil  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
FENCE = re.compile(r"^```(?P<kind>[A-Za-z]*)[^\n]*\n(?P<body>.*?)^```[ \t]*$", re.M | re.S)
DIRECTIVE = re.compile(r"<!--\s*docs:\s*(?P<word>skip|run|replace|numbers vary|timings vary|file)\b\s*(?P<rest>.*?)"
                       r"\s*-->", re.S)
NUMBER = re.compile(r"[-+]?(\d+\.\d*|\.\d+|\d+)([eE][-+]?\d+)?")
DURATION = re.compile(r"\d+(\.\d+)? s\b")
COMMAND_TIMEOUT = 300


@dataclass
class Block:
    kind: str  # python, console or bash (or any, with ``file``)
    body: str
    line: int
    skip: str | None = None
    file: str | None = None  # write the body to this file (a spec or scenario the next blocks read)
    run: str | None = None
    replace: list[tuple[str, str]] = field(default_factory=list)
    numbers: bool = False
    timings: bool = False


def parse_blocks(document: Document) -> Any:
    """A Sybil parser: one Region per python, console or bash block, with the directives above it."""
    text = document.text
    last = 0
    for m in FENCE.finditer(text):
        kind = m.group("kind")
        between = text[last:m.start()]
        last = m.end()
        block = Block(kind, m.group("body"), text.count("\n", 0, m.start()) + 1)
        for d in DIRECTIVE.finditer(between):
            word, rest = d.group("word"), d.group("rest")
            if word == "skip":
                block.skip = rest or "no reason given"
            elif word == "run":
                block.run = rest
            elif word == "replace":
                old, arrow, new = rest.partition(" => ")
                assert arrow, f"{document.path}: <!-- docs: replace OLD => NEW --> expected, got {rest!r}"
                block.replace.append((old, new))
            elif word == "numbers vary":
                block.numbers = True
            elif word == "file":
                block.file = rest
            else:
                block.timings = True
        if kind in ("python", "console", "bash") or block.file:
            yield Region(m.start(), m.end(), block, evaluate)


def evaluate(example: Example) -> str | None:
    block: Block = example.parsed
    where = f"{Path(example.path).name}:{block.line}"
    if block.skip:
        return None
    if block.file:
        Path(block.file).write_text(block.body)
        return None
    if block.kind == "python":
        exec(compile(block.body, where, "exec"), example.namespace)  # the docs' own code
        return None
    for cmd, expected in commands(block, where):
        for old, new in block.replace:
            cmd = cmd.replace(old, new)
        stdout, stderr, status = shell(cmd)
        out = "\n".join(x for x in (stdout, stderr) if x)
        error = [line for line in expected if ": error: " in line]
        if (status != 0) != bool(error):
            return f"{where}: `{cmd}` exited {status}:\n{out}"
        if expected and not any(matches(expected, x.splitlines(), block) for x in (stdout, stderr, out)):
            return f"{where}: `{cmd}` printed\n{out}\nwhere the docs quote\n" + "\n".join(expected)
    return None


def commands(block: Block, where: str) -> list[tuple[str, list[str]]]:
    """(command, quoted output lines) of a block."""
    lines = block.body.rstrip("\n").splitlines()
    if block.kind == "bash":
        return [(line, []) for line in lines if line.strip()]
    if block.run is not None:
        return [(block.run, lines)]
    out: list[tuple[str, list[str]]] = []
    for line in lines:
        if line.startswith("$ "):
            out.append((line[2:], []))
        elif out:
            out[-1][1].append(line)
        else:
            raise AssertionError(f"{where}: a console block must start with '$ CMD' "
                                 "(or say <!-- docs: run CMD --> or <!-- docs: skip REASON --> above it)")
    return out


def shell(cmd: str) -> tuple[str, str, int]:
    """Run ``cmd`` in bash as a user would (this interpreter's strelc and python first on PATH)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}  # the tests' x64 is not the user's
    env.update(PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}", PYTHONPATH=str(ROOT),
               MPLBACKEND="Agg", OMP_NUM_THREADS="1", COLUMNS="200")
    r = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, env=env, timeout=COMMAND_TIMEOUT)
    return r.stdout.rstrip("\n"), r.stderr.rstrip("\n"), r.returncode


def matches(expected: list[str], got: list[str], block: Block) -> bool:
    def norm(line: str) -> str:
        line = line.rstrip()
        if block.numbers:
            return NUMBER.sub("N", line)
        return DURATION.sub("N s", line) if block.timings else line

    want = [norm(x) for x in expected]
    have = [norm(x) for x in got]
    if want and want[-1] == "...":
        return have[:len(want) - 1] == want[:-1]
    return have == want


SYBIL = Sybil(parsers=[parse_blocks])


def sandbox(folder: Path) -> None:
    """The scratch directory a document runs in: a copy of examples/ and an empty docs/img/."""
    shutil.copytree(ROOT / "examples", folder / "examples")
    (folder / "docs" / "img").mkdir(parents=True)


@pytest.mark.parametrize("doc", DOCS, ids=[p.relative_to(ROOT).as_posix() for p in DOCS])
def test_every_block_runs(doc: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sandbox(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(ROOT))
    document = SYBIL.parse(doc)
    for example in document:
        example.evaluate()


def test_the_harness_reads_blocks_directives_and_outputs() -> None:
    text = ("<!-- docs: replace --particles 64 => --particles 4 -->\n<!-- docs: timings vary -->\n"
            "```console\n$ echo run 0.151 s\nrun 9.9 s\n$ true\n```\n\n```toml\nx = 1\n```\n"
            "<!-- docs: skip needs a GPU -->\n```python\nraise SystemExit\n```\n")
    path = Path("doc.md")
    doc = Document(text, str(path))
    blocks = [r.parsed for r in parse_blocks(doc)]
    assert [(b.kind, b.line, b.skip) for b in blocks] == [("console", 3, None), ("python", 13, "needs a GPU")]
    assert [r.parsed.file for r in parse_blocks(Document("<!-- docs: file t.strel -->\n```strel\nsignal x;\n```\n",
                                                             "d.md"))] == ["t.strel"]
    assert blocks[0].replace == [("--particles 64", "--particles 4")] and blocks[0].timings
    assert commands(blocks[0], "doc.md:3") == [("echo run 0.151 s", ["run 9.9 s"]), ("true", [])]
    assert matches(["run 9.9 s"], ["run 0.151 s"], blocks[0])
    assert not matches(["run 9.9 s"], ["ran 0.151 s"], blocks[0])
    assert matches(["a", "..."], ["a", "b", "c"], Block("console", "", 1))
    assert not matches(["a", "b"], ["a", "b", "c"], Block("console", "", 1))
