"""``MODEL.pt``, the one file format of a trained controller: every save and load goes through here.

The file is a ``torch.save`` dict readable with ``torch.load(..., weights_only=True)``:
``format``, ``version``, ``model`` (the factory config), ``state_dict``, ``normalizer``,
``scenario`` (the fingerprint ``strelc evaluate`` checks), ``dataset``, ``train`` (the training
settings) and ``history``; a DAgger round adds ``dagger``, a model fine-tuned again ``start``.
"""

from __future__ import annotations

import io
import os
from typing import Any

from strelc.learn.trainer import TrainError
from strelc.traces import atomic_write

FORMAT = "strelc-controller"
VERSION = 1


def read_model(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The stored dict of ``MODEL.pt``, checked to be a strelc controller (one-line errors)."""
    import torch

    try:
        d = torch.load(path, weights_only=True)
    except FileNotFoundError as e:
        raise TrainError(f"{path}: no such model file (make one with strelc train)") from e
    except Exception as e:
        raise TrainError(f"{path}: cannot read the model ({type(e).__name__})") from e
    return _checked(d, str(path))


def model_from_bytes(data: bytes, name: str = "the model") -> dict[str, Any]:
    """The stored dict of a MODEL.pt's bytes (a policy sent to a worker process)."""
    import torch

    try:
        d = torch.load(io.BytesIO(data), weights_only=True)
    except Exception as e:
        raise TrainError(f"{name}: cannot read the model ({type(e).__name__})") from e
    return _checked(d, name)


def write_model(path: str | os.PathLike[str], d: dict[str, Any]) -> None:
    """Write ``d`` (a dict as :func:`read_model` returns, ``format`` included) to ``path`` atomically."""
    import torch

    _checked(d, str(path))
    atomic_write(path, lambda f: torch.save(d, f))


def _checked(d: Any, name: str) -> dict[str, Any]:
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise TrainError(f"{name}: not a strelc controller (made by strelc train)")
    return d
