"""JSON-ready values: strict JSON has no infinities, so they travel as the strings "Infinity",
"-Infinity" and "NaN" (which Python's ``float()`` and JavaScript's ``Number()`` read back)."""

from __future__ import annotations

from typing import Any

import numpy as np


def json_ready(x: Any) -> Any:
    """Arrays and numbers as nested lists of floats/bools, non-finite floats as strings."""
    arr = np.asarray(x)
    if arr.dtype == bool:
        return arr.tolist()
    if arr.ndim:
        return [json_ready(a) for a in arr]
    v = float(arr)
    if np.isfinite(v):
        return v
    return "NaN" if np.isnan(v) else ("Infinity" if v > 0 else "-Infinity")
