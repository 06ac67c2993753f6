"""What a dynamics model's state says about motion: the velocity and the heading, where it has them.

One table, read by the signals (``vx``, ``vy``, ``speed``, ``heading``), the cost (``[cost]
velocity``), the constraints (``[constraints] speed``) and the scenario checks: the double
integrator's state (x, y, vx, vy) carries a velocity (and so a heading, its direction); the
unicycle's (x, y, theta) a heading; the single integrator's (x, y) neither (its velocity is the
control).  Everything is written against a backend and differentiable; the heading of a zero
velocity is 0 with a zero gradient (no NaN from atan2 at the origin).
"""

from __future__ import annotations

from typing import Any

Array = Any
VELOCITY_MODELS: tuple[str, ...] = ("double_integrator",)
HEADING_MODELS: tuple[str, ...] = ("double_integrator", "unicycle")
MOTION_SIGNALS: tuple[str, ...] = ("vx", "vy", "speed", "heading")


def has_velocity(model: str) -> bool:
    return model in VELOCITY_MODELS


def motion_signals(model: str) -> tuple[str, ...]:
    """The motion signals a model's state gives."""
    out = ("vx", "vy", "speed") if has_velocity(model) else ()
    return out + (("heading",) if model in HEADING_MODELS else ())


def velocity(model: str, states: Array) -> Array:
    """The velocity (*batch, T, n, 2) of states (*batch, T, n, S) of a model with one."""
    if not has_velocity(model):
        raise ValueError(f"the {model} model's state has no velocity")
    return states[..., 2:4]


def speed(B: Any, v: Array) -> Array:
    """||v|| (*...,), safe at zero (value 0, gradient 0)."""
    s2 = B.sum(v * v, axis=-1)
    pos = s2 > 0
    return B.where(pos, B.sqrt(B.where(pos, s2, B.full_like(s2, 1.0))), B.full_like(s2, 0.0))


def heading(B: Any, model: str, states: Array) -> Array:
    """The heading (*batch, T, n) in radians: theta of the unicycle, the direction of the velocity otherwise."""
    if model == "unicycle":
        return states[..., 2]
    v = velocity(model, states)
    vx, vy = v[..., 0], v[..., 1]
    moving = (vx * vx + vy * vy) > 0
    one = B.full_like(vx, 1.0)
    return B.where(moving, B.arctan2(B.where(moving, vy, 0.0 * vy), B.where(moving, vx, one)), 0.0 * vx)


def signals(B: Any, model: str, states: Array, names: tuple[str, ...]) -> dict[str, Array]:
    """The motion signals ``names`` (*batch, T, n) of states (*batch, T, n, S)."""
    out: dict[str, Array] = {}
    for name in names:
        if name == "heading":
            out[name] = heading(B, model, states)
        elif name == "speed":
            out[name] = speed(B, velocity(model, states))
        else:
            out[name] = velocity(model, states)[..., 0 if name == "vx" else 1]
    return out
