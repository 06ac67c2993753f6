"""``--no-cache``, shared by the subcommands that compile (docs/cache.md)."""

from __future__ import annotations

import argparse
from typing import Any


def add_cache_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-cache", action="store_true",
                   help="neither read nor write the compile cache ($STRELC_CACHE_DIR, else ~/.cache/strelc); "
                        "worker processes inherit it")


def configure(args: argparse.Namespace) -> None:
    """Apply ``--no-cache``, and print jax's warnings about its cache entries as one line."""
    from strelc import cache

    if getattr(args, "no_cache", False):
        cache.disable()
    _one_line_cache_warnings()


_HOOKED: list[bool] = []


def _one_line_cache_warnings() -> None:
    import warnings

    if _HOOKED:
        return
    _HOOKED.append(True)
    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int, file: Any = None,
             line: str | None = None) -> None:
        text = str(message)
        if "persistent compilation cache" in text:
            from strelc import cache

            cache.warn(text.splitlines()[0] + " (compiled afresh; delete the cache directory to clear it)")
            return
        shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show
