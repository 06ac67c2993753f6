"""The paper's controller: an LSTM (four hidden layers of 64) and a linear head, h[k] = R(z[k], h[k-1]),
u^[k] = N(h[k]); plus :class:`NumpyLSTM`, the same network stepped in NumPy for closed loop.

A closed-loop step of one team is a handful of (1 x 64) products; in NumPy that is about
ten times cheaper than a torch call's dispatch, which is what makes the < 0.1 ms per step.
Tests check that both forms give the same controls.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn


class LSTMController(nn.Module):
    """(B, T, n_inputs) -> (B, T, n_outputs); ``forward`` also takes and returns the LSTM state."""

    def __init__(self, n_inputs: int, n_outputs: int, hidden: int = 64, layers: int = 4) -> None:
        super().__init__()
        self.config: dict[str, Any] = {"kind": "lstm", "n_inputs": n_inputs, "n_outputs": n_outputs, "hidden": hidden,
                       "layers": layers}
        self.lstm = nn.LSTM(n_inputs, hidden, num_layers=layers, batch_first=True)
        self.head = nn.Linear(hidden, n_outputs)

    def forward(self, z: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        h, state = self.lstm(z, state)
        return self.head(h), state


def lstm_factory(n_inputs: int, n_outputs: int, hidden: int = 64, layers: int = 4) -> LSTMController:
    """The default model factory (the paper's LSTM)."""
    return LSTMController(n_inputs, n_outputs, hidden, layers)


MODELS = {"lstm": lstm_factory}


def build_model(config: dict[str, Any]) -> nn.Module:
    """A model from its stored ``config`` (``kind`` names a factory in MODELS)."""
    kw = {k: v for k, v in config.items() if k != "kind"}
    return MODELS[config["kind"]](**kw)


Layer = tuple[np.ndarray, np.ndarray]


class NumpyLSTM:
    """A trained :class:`LSTMController` in float64 NumPy: ``step(z (B, F), state) -> (y (B, O), state)``.

    Per layer one product of [x, h] with the stacked weights.  The gates are reordered from
    torch's (input, forget, cell, output) to (input, forget, output, cell) and the sigmoid
    gates' rows halved, so one ``tanh`` gives all four: sigmoid(a) = (1 + tanh(a / 2)) / 2.
    """

    def __init__(self, model: LSTMController) -> None:
        sd = {k: v.detach().double().numpy() for k, v in model.state_dict().items()}
        H = self.hidden = int(model.config["hidden"])
        order = np.r_[0:2 * H, 3 * H:4 * H, 2 * H:3 * H]
        scale = np.r_[np.full(3 * H, 0.5), np.ones(H)]
        self.layers = []
        for i in range(model.config["layers"]):
            w = np.concatenate([sd[f"lstm.weight_ih_l{i}"], sd[f"lstm.weight_hh_l{i}"]], axis=1)[order]
            b = (sd[f"lstm.bias_ih_l{i}"] + sd[f"lstm.bias_hh_l{i}"])[order]
            self.layers.append((np.ascontiguousarray((w * scale[:, None]).T), b * scale))
        self.head_w = np.ascontiguousarray(sd["head.weight"].T)
        self.head_b = sd["head.bias"]

    def stepper(self, batch: int, first: Layer | None = None, head: Layer | None = None,
                dtype: Any = np.float32) -> LSTMStepper:
        """A closed-loop stepper for ``batch`` teams; ``first`` and ``head`` replace the first layer's and
        the head's (weights, bias), e.g. with the input scaling folded in
        (:func:`strelc.learn.closed_loop.closed_loop`)."""
        layers = self.layers if first is None else [first, *self.layers[1:]]
        return LSTMStepper(layers, (self.head_w, self.head_b) if head is None else head, batch, self.hidden, dtype)


class LSTMStepper:
    """One step of the network per call, ``y = stepper(x, bias0)``, for a fixed batch, with no allocation:

    * one buffer holds [x, h_0, h_1, ..., h_L-1]; layer i multiplies its contiguous slice
      [h_i-1, h_i] (new h_i-1, old h_i) by its stacked weights and writes its new h_i in place,
      where layer i+1 reads it next;
    * every slice is made once; one team (``batch`` = 1) uses vectors, whose products take the
      BLAS gemv path (twice as fast as a 1-row matrix product);
    * float32 by default, the precision the network was trained in: the weights of a 4 x 64
      LSTM are 1 MB in float64, and reading them once per step is most of a step's time.

    ``bias0`` (B, 4h), if given, replaces the first layer's bias (the closed loop folds the clock
    and the fixed agents into it).  The returned ``y`` is the stepper's own buffer: copy it to keep it.
    """

    def __init__(self, layers: list[Layer], head: Layer, batch: int, hidden: int, dtype: Any = np.float32) -> None:
        H = hidden
        lead = () if batch == 1 else (batch,)
        self.dtype = np.dtype(dtype)
        self.weights = [np.ascontiguousarray(w, dtype=self.dtype) for w, _ in layers]
        self.biases = [np.asarray(b, dtype=self.dtype) for _, b in layers]
        n_in = self.weights[0].shape[0] - H
        self.buffer = np.zeros((*lead, n_in + H * len(layers)), dtype=self.dtype)
        starts = [0] + [n_in + H * i for i in range(len(layers) - 1)]
        ends = [n_in + H * (i + 1) for i in range(len(layers))]
        self.inputs = [self.buffer[..., a:b] for a, b in zip(starts, ends, strict=True)]
        self.x = self.buffer[..., :n_in]
        self.h = [self.buffer[..., b - H: b] for b in ends]
        self.z = [np.empty((*lead, 4 * H), dtype=self.dtype) for _ in layers]
        self.c = [np.zeros((*lead, H), dtype=self.dtype) for _ in layers]
        self.tmp = [np.empty((*lead, H), dtype=self.dtype) for _ in layers]
        self.gates = [(z[..., : 3 * H], z[..., :H], z[..., H: 2 * H], z[..., 2 * H: 3 * H], z[..., 3 * H:])
                      for z in self.z]
        self.head_w = np.ascontiguousarray(head[0], dtype=self.dtype)
        self.head_b = np.asarray(head[1], dtype=self.dtype)
        self.y = np.empty((*lead, self.head_w.shape[1]), dtype=self.dtype)
        self.single = batch == 1

    def reset(self) -> None:
        """Zero the LSTM state, for a new run."""
        self.buffer[...] = 0
        for c in self.c:
            c[...] = 0

    def __call__(self, x: np.ndarray, bias0: np.ndarray | None = None) -> np.ndarray:
        np.copyto(self.x, x[0] if self.single and np.ndim(x) == 2 else x, casting="same_kind")
        for i, (w, inp, z, c, tmp, h) in enumerate(zip(self.weights, self.inputs, self.z, self.c, self.tmp, self.h,
                                                         strict=True)):
            sig, gi, gf, go, gg = self.gates[i]
            np.matmul(inp, w, out=z)
            if i or bias0 is None:
                z += self.biases[i]
            else:
                np.add(z, bias0[0] if self.single and np.ndim(bias0) == 2 else bias0, out=z, casting="same_kind")
            np.tanh(z, out=z)
            sig *= 0.5  # sigmoid(a) = (1 + tanh(a / 2)) / 2 (the rows were halved)
            sig += 0.5
            np.multiply(gf, c, out=c)
            np.multiply(gi, gg, out=tmp)
            c += tmp
            np.tanh(c, out=tmp)
            np.multiply(go, tmp, out=h)
        np.matmul(self.h[-1], self.head_w, out=self.y)
        self.y += self.head_b
        return self.y
