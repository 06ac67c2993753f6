"""The ``strelc`` command: ``main(argv) -> int``; one module per subcommand.

Each subcommand module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``, and keeps heavy imports (torch, jax, matplotlib) inside ``run``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from enum import IntEnum
from typing import Any, NoReturn


class ExitCode(IntEnum):
    """Every status the command exits with (README.md, "Exit codes")."""

    OK = 0
    USER_ERROR = 1  # an error in the input: spec, trace, scenario, dataset, model, an option's value
    USAGE = 2  # the command line itself: unknown option, missing argument
    NOT_SATISFIED = 3  # strelc synth --require-satisfied: the run does not satisfy the spec
    INTERNAL = 4  # a bug in strelc (a Python traceback is printed)
    INTERRUPTED = 130  # Ctrl-C (128 + SIGINT, as shells report it)
    TERMINATED = 143  # SIGTERM, e.g. `kill PID` (128 + SIGTERM)


class Terminated(KeyboardInterrupt):
    """SIGTERM raised in the main thread, so that a command ends as after Ctrl-C: worker processes
    stopped, stored jobs kept, the same "run again to continue" message (a ``kill`` of a job started
    with ``&``, whose shell ignores SIGINT for it, used to leave the workers running)."""


class _TerminateAsInterrupt:
    """While a command runs, SIGTERM raises :class:`Terminated`; the previous handler comes back after
    (``main`` is also called in-process, by tests and embedders)."""

    def __enter__(self) -> None:
        import signal
        import threading

        self._previous: Any = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._raise)

    @staticmethod
    def _raise(signum: int, frame: object) -> None:
        raise Terminated

    def __exit__(self, *exc: object) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)


SUBCOMMANDS: tuple[str, ...] = ("check", "fmt", "compile", "monitor", "plot", "synth", "dataset", "train", "evaluate",
                                "import", "export")
#: Subcommands whose module name differs from the command (``import`` is a Python keyword).
MODULES: dict[str, str] = {"import": "import_mls", "export": "export_mls"}
#: Subcommands that compile (jax programs, the parser) and so take ``--no-cache``.
COMPILING: frozenset[str] = frozenset({"check", "fmt", "monitor", "synth", "dataset", "train", "evaluate", "plot"})


def _available() -> dict[str, Any]:
    mods: dict[str, Any] = {}
    for name in SUBCOMMANDS:
        try:
            mods[name] = importlib.import_module(f"strelc.cli.{MODULES.get(name, name)}")
        except ModuleNotFoundError as e:  # a subcommand not written yet
            if e.name != f"strelc.cli.{MODULES.get(name, name)}":
                raise
    return mods


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # usage errors exit 2, as argparse does, but quietly
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(ExitCode.USAGE)


def _command(argv: Sequence[str] | None) -> str | None:
    """The subcommand ``argv`` names (its first word, the top-level options being flags), or None."""
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    return words[0] if words and words[0] in SUBCOMMANDS else None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser; given ``command``, only that subcommand gets its options (another's
    ``add_arguments`` may import what it lists, e.g. synth's methods: a process pays only for its own)."""
    from strelc import __version__

    parser = _Parser(prog="strelc", description="STREL compiler: check, format, compile and monitor specs.")
    parser.add_argument("--version", action="version", version=f"strelc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, mod in _available().items():
        p = sub.add_parser(name, help=getattr(mod, "HELP", None), description=getattr(mod, "HELP", None))
        if command is not None and name != command:
            continue
        mod.add_arguments(p)  # type: ignore[attr-defined]
        if name in COMPILING:
            from strelc.cli._cache import add_cache_argument

            add_cache_argument(p)
        p.set_defaults(_run=mod.run)  # type: ignore[attr-defined]
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from strelc.diagnostics import StrelError
    from strelc.memory import fewer_collections, keep_freed_memory

    keep_freed_memory()
    fewer_collections()

    parser = build_parser(_command(argv))
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return int(e.code) if isinstance(e.code, int) else ExitCode.USAGE
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return ExitCode.USAGE
    from strelc.cli._cache import configure

    configure(args)
    try:
        with _TerminateAsInterrupt():
            return int(args._run(args))
    except StrelError as e:
        print(e.render(), file=sys.stderr)
        return ExitCode.USER_ERROR
    except Terminated:
        print("strelc: terminated", file=sys.stderr)
        return ExitCode.TERMINATED
    except KeyboardInterrupt:
        print("strelc: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except BrokenPipeError:
        return ExitCode.OK
    except Exception:  # not the user's mistake: say so, with the traceback to report
        import traceback

        traceback.print_exc()
        print("strelc: internal error (a bug in strelc; the traceback above helps to report it)", file=sys.stderr)
        return ExitCode.INTERNAL


def entry() -> None:
    """Console-script entry point.  Once the command is done (its exit handlers run, its output flushed, no
    other thread left), the process ends without tearing the interpreter down: freeing every object of
    jax and SciPy one by one cost a synthesis a quarter of a CPU second for memory the system reclaims
    at once."""
    import atexit
    import os
    import threading

    code = main()
    if any(t is not threading.main_thread() and t.is_alive() and not t.daemon for t in threading.enumerate()):
        sys.exit(code)  # a thread still working: the ordinary exit waits for it
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing left to write to
            pass
    os._exit(code)
