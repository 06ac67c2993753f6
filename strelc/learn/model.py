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

    def initial_state(self, batch: int) -> list[tuple[np.ndarray, np.ndarray]]:
        z = np.zeros((batch, self.hidden))
        return [(z, z) for _ in self.layers]

    def step(self, x: np.ndarray, state: list[tuple[np.ndarray, np.ndarray]], first: Layer | None = None,
             head: Layer | None = None) -> tuple[np.ndarray, list[Any]]:
        """One step; ``first`` and ``head`` replace the first layer's and the head's (weights, bias),
        e.g. with the input scaling folded in (:func:`strelc.learn.closed_loop.closed_loop`)."""
        H = self.hidden
        new = []
        layers = self.layers if first is None else [first, *self.layers[1:]]
        for (w, b), (h, c) in zip(layers, state, strict=True):
            t = np.tanh(np.concatenate([x, h], axis=1) @ w + b)
            s = 0.5 * t[:, : 3 * H] + 0.5
            c = s[:, H: 2 * H] * c + s[:, :H] * t[:, 3 * H:]
            x = s[:, 2 * H: 3 * H] * np.tanh(c)
            new.append((x, c))
        hw, hb = (self.head_w, self.head_b) if head is None else head
        return x @ hw + hb, new
