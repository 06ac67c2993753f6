"""vx, vy, speed and heading from the model's state: hand values, zero for agents at rest, exact gradients."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.diagnostics import ScenarioError

SPEC = "signal x, vx, vy, speed, heading;\nspec s = G[0, 3] (speed <= 2 & vx > -5 & vy > -5 & heading < 3 & x > -9);\n"


def _scenario(tmp_path: Path, model: str = "double_integrator") -> Path:
    (tmp_path / "m.strel").write_text(SPEC)
    f = tmp_path / "m.toml"
    f.write_text(f"""horizon = 3
[spec]
file = "m.strel"
[semantics]
beta = 5.0
[agents]
controlled = [1]
[initial]
positions = [[0.0, 0.0], [3.0, 0.0]]
velocities = [[0.3, -0.4]]
[dynamics]
model = "{model}"
bounds = "none"
""")
    return f


def test_motion_signals_by_hand(tmp_path: Path) -> None:
    s = load_scenario(_scenario(tmp_path))
    assert s.signals.builtin == ("heading", "speed", "vx", "vy", "x")  # what the spec reads
    u = np.array([[[0.1, 0.2]], [[-0.3, 0.0]], [[0.0, 0.5]]])
    tr = s.rollout(u)
    v = np.array([[0.3, -0.4], [0.4, -0.2], [0.1, -0.2], [0.1, 0.3]])  # v_k+1 = v_k + u_k
    np.testing.assert_allclose(tr.signals["vx"][:, 0], v[:, 0], atol=1e-15)
    np.testing.assert_allclose(tr.signals["vy"][:, 0], v[:, 1], atol=1e-15)
    np.testing.assert_allclose(tr.signals["speed"][:, 0], np.linalg.norm(v, axis=1), atol=1e-15)
    np.testing.assert_allclose(tr.signals["heading"][:, 0], np.arctan2(v[:, 1], v[:, 0]), atol=1e-15)
    assert np.all(tr.signals["speed"][:, 1] == 0) and np.all(tr.signals["heading"][:, 1] == 0)  # agent 2 at rest


def test_motion_signals_have_exact_gradients(tmp_path: Path) -> None:
    pytest.importorskip("jax")
    from strelc.synth import Problem

    s = load_scenario(_scenario(tmp_path))
    p = Problem.from_scenario(s)
    x = np.random.default_rng(0).uniform(-0.5, 0.5, p.dim)
    _, g = p.f_and_grad(x)
    assert np.all(np.isfinite(g)) and np.any(g != 0)
    for i in range(p.dim):
        e = np.zeros(p.dim)
        e[i] = 1e-6
        fd = (p.f(x + e)[0] - p.f(x - e)[0]) / 2e-6
        assert g[i] == pytest.approx(fd, rel=1e-4, abs=1e-7)


def test_motion_signals_need_a_model_that_has_them(tmp_path: Path) -> None:
    f = _scenario(tmp_path, "single_integrator")
    f.write_text(f.read_text().replace("velocities = [[0.3, -0.4]]\n", ""))
    with pytest.raises(ScenarioError, match="signal 'heading' needs a model whose state has it; the "
                                            "single_integrator model's state gives none"):
        load_scenario(f)
