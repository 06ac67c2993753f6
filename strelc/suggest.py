"""Nearest-word suggestions for diagnostics ("did you mean 'reach'?").

One rule for the parser (operators, functions) and the checker (declared names, labels):
a case-insensitive match wins; otherwise the closest word by :mod:`difflib`'s ratio, if it
is close enough that the suggestion is more likely help than noise.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

#: How alike two words must be (difflib ratio) to be suggested: 'reahc'/'reach' is 0.8,
#: 'evently'/'eventually' 0.82, 'xx'/'x' 0.67 (not suggested).
CUTOFF = 0.72


def edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance: insertions, deletions, substitutions, adjacent swaps."""
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            d = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb))
            if i > 1 and j > 1 and ca == b[j - 2] and a[i - 2] == cb:
                d = min(d, prev2[j - 2] + 1)
            cur.append(d)
        prev2, prev = prev, cur
    return prev[-1]


def nearest(word: str, candidates: Iterable[str]) -> str | None:
    """The candidate the user most likely meant by ``word``, or None.

    A case-insensitive match wins; then the fewest edits (one for words of 3-5 letters, two
    from 6, so that 'adn' finds 'and'), then difflib's ratio (for dropped syllables).
    """
    pool = [c for c in dict.fromkeys(candidates) if c != word]
    low = word.lower()
    folded = [c for c in pool if c.lower() == low]
    if folded:
        return folded[0]
    if len(word) >= 3:
        allowed = 1 if len(word) <= 5 else 2
        scored = sorted((edit_distance(low, c.lower()), i) for i, c in enumerate(pool))
        if scored and scored[0][0] <= allowed:
            return pool[scored[0][1]]
    lowered = {c.lower(): c for c in reversed(pool)}
    close = difflib.get_close_matches(low, list(lowered), n=1, cutoff=CUTOFF)
    return lowered[close[0]] if close else None


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the nearest candidate, or ``""`` when none is close."""
    best = nearest(word, candidates)
    return f"; did you mean '{best}'?" if best is not None else ""
