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
_PRUNED: set[str] = set()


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
            from strelc.backends.jax_cache import prune_damaged

            first = text.splitlines()[0]
            if first not in _PRUNED:  # once per message: the damaged entries go, the next process writes them anew
                _PRUNED.add(first)
                prune_damaged()
            cache.warn(first + " (compiled afresh; the damaged entry is removed)")
            return
        shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show
