"""Array kernels of the STREL semantics, written once against a backend ``B``.

Shapes: node values are (*batch, T, N); adjacency (*batch, T, N, N) bool with
adjacency[..., t, i, j] meaning an edge i -> j at step t; weights the same shape, float
(None means ``hops``: every edge weighs 1).  Every kernel is backend-generic: it only
calls methods of ``B`` (see :class:`strelc.backends.numpy.NumpyBackend`), so that the
same code runs on NumPy, PyTorch and JAX and can be inlined by ``strelc compile``.
The equations are in docs/semantics.md; the bodies live in :mod:`strelc.lower.smooth`,
:mod:`strelc.lower.temporal` and :mod:`strelc.lower.spatial` and are re-exported here.
"""

from __future__ import annotations

from strelc.lower.bound import Bound
from strelc.lower.sampled import temporal_sampled, until_sampled
from strelc.lower.smooth import BIG, smax, smax_all, smin, smin_all, team
from strelc.lower.spatial import escape, reach
from strelc.lower.temporal import temporal, until

__all__ = ["BIG", "Bound", "escape", "reach", "smax", "smax_all", "smin", "smin_all", "team", "temporal",
           "temporal_sampled", "until", "until_sampled"]
