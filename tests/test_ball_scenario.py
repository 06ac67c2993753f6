"""``[semantics] ball``: the sparse (ball) spatial forms through scenarios and synthesis.

The synthesis objective (value and gradient) on a ring layout is the dense forms' to 1e-9 with
any sufficient capacity; a capacity too small grows (a recompilation), never a wrong value; the
key's mistakes are one-line errors at the key.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from strelc.agents.layouts import Ring
from strelc.diagnostics import ScenarioError
from tests.scenarios import scenario_text

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "ring" / "scaled.strel"


def _plans(s: object, k: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.2, 0.2, (k, s.horizon, s.n_controlled, 2))  # type: ignore[attr-defined]


def _objective(ring: Ring, ball: object, backend: str) -> object:
    from strelc.synth.problem import Objective

    return Objective(ring.scenario(SPEC, ball=ball), backend)


@pytest.mark.parametrize("backend", ["torch", pytest.param("jax", marks=pytest.mark.slow)])
def test_ring_objective_with_the_ball_forms_equals_the_dense_forms(backend: str) -> None:
    """Ring of 14 agents (6 controlled), the case-study counting semantics at beta = 20: J over a batch
    of random plans and J's gradient at one of them, with the ball forms at the probed capacity, equal
    the dense forms' (eager torch: no second compilation) to 1e-9; the objective says which it compiled.
    jax: about a minute of compilation on a loaded machine."""
    pytest.importorskip(backend)
    pytest.importorskip("torch")
    ring = Ring(14, 6)
    q0 = ring.starts(1)
    dense = _objective(ring, None, "torch")
    need = _needed(ring)
    ball = _objective(ring, need, backend)
    assert (dense.form, ball.form) == ("dense", f"ball {need}")  # type: ignore[attr-defined]
    assert need < 14
    U = _plans(ring.scenario(SPEC), 4)
    np.testing.assert_allclose(ball.values(U, q0), dense.values(U, q0), rtol=0, atol=1e-9)  # type: ignore[attr-defined]
    vb, gb = ball.value_and_grad(U[2], q0)  # type: ignore[attr-defined]
    vd, gd = dense.value_and_grad(U[2], q0)  # type: ignore[attr-defined]
    assert abs(vb - vd) <= 1e-9 and np.abs(gd).max() > 1e-3
    np.testing.assert_allclose(gb, gd, rtol=0, atol=1e-9)
    assert ball.regrown == 0  # type: ignore[attr-defined]


def _needed(ring: Ring) -> int:
    """The largest ball of the ring's reach over the random plans the tests use (torch, eager)."""
    import torch

    from strelc.lower.spatial_sparse import ball_needs

    s = ring.scenario(SPEC)
    mon = s.monitor("torch", ball=s.n_agents)
    with ball_needs() as got:
        mon(s.rollout(torch.as_tensor(_plans(s, 4)), initial=torch.as_tensor(ring.starts(1))))
    return max(got)


@pytest.mark.parametrize("backend", ["torch", pytest.param("jax", marks=pytest.mark.slow)])
def test_a_capacity_too_small_grows_and_gives_the_dense_value(backend: str) -> None:
    """ball = 2 on a 7-agent ring: the first call overflows inside the monitor (jax: inside its host
    callback), the objective grows the capacity to what the plan needs and compiles again, and the
    value and gradient are the dense forms' (eager torch's)."""
    pytest.importorskip(backend)
    ring = Ring(7, 2)
    q0 = ring.starts(0)
    pytest.importorskip("torch")
    small = _objective(ring, 2, backend)
    dense = _objective(ring, None, "torch")
    U = _plans(ring.scenario(SPEC), 3, seed=4)
    np.testing.assert_allclose(small.values(U, q0), dense.values(U, q0), rtol=0, atol=1e-9)  # type: ignore[attr-defined]
    assert small.regrown >= 1 and small.ball > 2  # type: ignore[attr-defined]
    v, g = small.value_and_grad(U[0], q0)  # type: ignore[attr-defined]
    vd, gd = dense.value_and_grad(U[0], q0)  # type: ignore[attr-defined]
    assert abs(v - vd) <= 1e-9
    np.testing.assert_allclose(g, gd, rtol=0, atol=1e-9)


def test_a_monitor_with_a_capacity_too_small_raises_naming_the_capacity_it_needs() -> None:
    """Outside synthesis nothing regrows: the torch monitor of a ball = 1 scenario raises, naming
    the capacity to compile with."""
    torch = pytest.importorskip("torch")
    from strelc.lower.spatial_sparse import BallOverflow, ball_overflow_need

    ring = Ring(7, 2)
    s = ring.scenario(SPEC, ball=1)
    assert s.monitor("torch").params.ball == 1 and s.monitor("numpy").params.ball is None
    with pytest.raises(BallOverflow, match=r"ball capacity 1 is too small.*compile with ball=\d+ or more") as e:
        s.monitor("torch")(s.rollout(torch.zeros((s.horizon, 2, 2), dtype=torch.float64)))
    need = ball_overflow_need(e.value)
    assert need is not None and need > 1
    assert ball_overflow_need(ValueError("ball capacity 1 is too small; compile with ball=3 or more")) is None


def test_auto_is_dense_for_small_teams_and_probes_large_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    """ball = "auto": dense below AUTO_MIN_AGENTS; above, the probed largest ball plus a quarter, at most
    the team, and at least the largest ball of the start and of the gathering at the centroid."""
    pytest.importorskip("torch")
    from strelc.agents import ball

    ring = Ring(14, 6)
    assert ring.scenario(SPEC, ball="auto").ball_capacity is None  # 14 < AUTO_MIN_AGENTS
    monkeypatch.setattr(ball, "AUTO_MIN_AGENTS", 10)
    s = ring.scenario(SPEC, ball="auto")
    need = ball.probe(s)
    assert s.ball_capacity == min(14, int(np.ceil(1.25 * need))) and s.ball_capacity >= need
    assert s.monitor("jax").params.ball == s.ball_capacity
    assert ball.grown(10, 100) == 13 and ball.grown(90, 100) == 100 and ball.grown(1, 5) == 2


@pytest.mark.parametrize(("value", "shown"), [("0", "0"), ("-3", "-3"), ("2.5", "2.5"), ("true", "True"),
                                             ('"big"', "'big'")])
def test_bad_ball_key_is_a_one_line_error_at_the_key(tmp_path: Path, value: str, shown: str) -> None:
    (tmp_path / "s.strel").write_text("signal x, y;\nspec p = F[0, 3] (x > 1);\n")
    f = tmp_path / "s.toml"
    f.write_text(scenario_text().replace('name = "robust"\n', f'name = "robust"\nball = {value}\n'))
    with pytest.raises(ScenarioError) as e:
        from strelc.agents.scenario import load_scenario

        load_scenario(f)
    msg = str(e.value)
    line = next(i for i, ln in enumerate(f.read_text().splitlines(), 1) if ln.startswith("ball ="))
    assert msg.splitlines()[0] == (f"{f}:{line}:1: error: key 'semantics.ball': expected a positive whole number "
                                   f"of agents or \"auto\", got {shown}")


def test_ball_key_loads(tmp_path: Path) -> None:
    from strelc.agents.scenario import load_scenario

    (tmp_path / "s.strel").write_text("signal x, y;\nspec p = F[0, 3] (x > 1);\n")
    for value, want in (("2", 2), ('"auto"', "auto")):
        f = tmp_path / "s.toml"
        f.write_text(scenario_text().replace('name = "robust"\n', f'name = "robust"\nball = {value}\n'))
        s = load_scenario(f)
        assert s.ball == want
    assert s.ball_capacity is None  # auto: two agents keep the dense forms
    assert dataclasses.replace(s, ball=None).ball_capacity is None


def test_synth_ball_flag_rejects_a_bad_value() -> None:
    from strelc.cli.synth import _ball
    from strelc.synth.problem import SynthError

    assert (_ball("auto"), _ball("dense"), _ball("12")) == ("auto", None, 12)
    with pytest.raises(SynthError, match="--ball takes a positive whole number of agents, 'auto' or 'dense', got '0'"):
        _ball("0")


def test_jax_host_callbacks_keep_float64_where_the_x64_context_is_off() -> None:
    """The ball forms' host callback may run on a thread of XLA's where the caller's ``jax.enable_x64``
    context is off (as a program compiled inside the context and called outside it): float64 operands
    and results cross as their bits, so the host sees float64 and 1e-300 survives."""
    jax = pytest.importorskip("jax")
    import jax.numpy as jnp

    from strelc.backends import get_backend

    B, seen = get_backend("jax"), []

    def fn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        seen.append(np.asarray(x).dtype)
        return np.asarray(x) * 2, np.asarray(x > 0.5, dtype=np.int32)

    with jax.enable_x64(True):
        x = jnp.asarray([1.0, 1e-300, 1 / 3], dtype=jnp.float64)
        run = jax.jit(lambda x: B.host(fn, x, shapes=[((3,), np.float64), ((3,), np.int32)])).lower(x).compile()
    twice, big = run(x)
    assert seen == [np.float64] and twice.dtype == jnp.float64
    assert np.asarray(twice).tolist() == [2.0, 2e-300, 2 / 3] and np.asarray(big).tolist() == [1, 0, 0]


def test_an_overflow_inside_a_jax_host_callback_is_recognised() -> None:
    """jax re-raises a host callback's exception as its own runtime error: the capacity asked for is
    still read from it (what the objective grows to), and any other callback error is not taken for one."""
    jax = pytest.importorskip("jax")
    import jax.numpy as jnp

    from strelc.backends import get_backend
    from strelc.lower.spatial_sparse import BallOverflow, ball_overflow_need

    B = get_backend("jax")

    def boom(exc: Exception) -> object:
        def fn(x: np.ndarray) -> tuple[np.ndarray]:
            raise exc
        return jax.jit(lambda x: B.host(fn, x, shapes=[((2,), np.int32)]))

    with pytest.raises(Exception) as e:
        boom(BallOverflow("ball capacity 3 is too small: agent 1 has 5 agents within the reach's bound 2 (at "
                          "flat step 0); compile with ball=5 or more"))(jnp.zeros(2))
    assert type(e.value).__name__ == "JaxRuntimeError" and ball_overflow_need(e.value) == 5
    with pytest.raises(Exception) as e:
        boom(RuntimeError("something else"))(jnp.zeros(2))
    assert ball_overflow_need(e.value) is None


@pytest.mark.slow
def test_the_receding_horizon_tail_objective_grows_its_capacity_too() -> None:
    """MPC's tail objective (jax) of a ball = 2 ring: the first call overflows, the capacity grows, and
    -J and its gradient in the tail are the dense forms'."""
    pytest.importorskip("jax")
    from strelc.backends import get_backend
    from strelc.synth.mpc import TailObjective

    ring = Ring(7, 2)
    q0 = ring.starts(0)
    small, dense = TailObjective(ring.scenario(SPEC, ball=2)), TailObjective(ring.scenario(SPEC))
    s = ring.scenario(SPEC)
    H, k = s.horizon, 2
    past = np.repeat(q0[None], H + 1, axis=0)
    states = np.repeat(np.asarray(s.initial_state(get_backend("numpy"), q0))[None], H + 1, axis=0)
    tail = _plans(s, 1, seed=7)[0, k:].ravel()
    v, g = small.loss_and_grad(tail, past, k, states)
    vd, gd = dense.loss_and_grad(tail, past, k, states)
    assert small.regrown >= 1 and small.ball is not None and small.ball > 2 and dense.ball is None
    assert abs(v - vd) <= 1e-9 and np.abs(gd).max() > 1e-4
    np.testing.assert_allclose(g, gd, rtol=0, atol=1e-9)
