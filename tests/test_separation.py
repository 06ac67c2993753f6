"""The separation filter (strelc.agents.separation): hand-worked projections, the box, never worse,
batched = per team = the plain loop, torch = NumPy, the evaluation summary, bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.agents.dynamics import Bounds, Dynamics
from strelc.agents.separation import Filtered, SeparationFilter
from strelc.agents.simulate import OpenLoop, simulate
from strelc.backends import get_backend
from strelc.cli import main
from strelc.diagnostics import StrelError

ROOT = Path(__file__).resolve().parents[1]
HARD = ROOT / "examples" / "manet" / "hard.toml"
NP = get_backend("numpy")
R = 0.151  # separation 0.15 + slack 0.001


@pytest.fixture(scope="module")
def hard():  # type: ignore[no-untyped-def]
    return load_scenario(HARD)


def team(s, first, second=(2.5, 2.5)) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The hard layout's fixed agents (coordinators at (0, +-0.55), routers on the 1.9 circle) with
    the two endDevices at ``first`` and ``second``: (1, 7, 2)."""
    q = np.array(s.initial, dtype=np.float64)
    q[0], q[1] = first, second
    return q[None]


def filtered(s, q, u, **kw) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.asarray(SeparationFilter(0.15, **kw).bind(s)(NP, q, np.asarray(u, dtype=np.float64)))


def gaps(s, q, u) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Brute force: per team, the smallest distance from a controlled agent's next position to any other's."""
    nxt = q.copy()
    nxt[:, list(s.controlled)] += u
    d = np.linalg.norm(nxt[:, :, None] - nxt[:, None], axis=-1)
    d[:, np.arange(s.n_agents), np.arange(s.n_agents)] = np.inf
    return d[:, list(s.controlled)].min(axis=(1, 2))


def test_heading_straight_into_a_fixed_agent_stops_at_separation_plus_slack(hard) -> None:  # type: ignore[no-untyped-def]
    q = team(hard, (0.0, 0.25))  # 0.3 below the coordinator at (0, 0.55), heading up at full speed
    v = filtered(hard, q, [[[0.0, 0.2], [0.0, 0.0]]])
    np.testing.assert_allclose(v, [[[0.0, 0.55 - R - 0.25], [0.0, 0.0]]], atol=1e-12)  # 0.149 up, not 0.2
    assert abs(np.linalg.norm(q[0, 0] + v[0, 0] - q[0, 2]) - R) < 1e-12


def test_a_glancing_approach_slides_onto_the_circle(hard) -> None:  # type: ignore[no-untyped-def]
    q = team(hard, (0.0, 0.25))
    v = filtered(hard, q, [[[0.1, 0.2], [0.0, 0.0]]])  # would end at (0.1, 0.45), 0.1 sqrt 2 from (0, 0.55)
    c = R / np.sqrt(2.0)  # the nearest point of the circle: along (1, -1) from the coordinator
    np.testing.assert_allclose(v[0, 0], [c, 0.55 - c - 0.25], atol=1e-12)


def test_where_the_projection_leaves_the_box_the_control_slides_along_its_edge(hard) -> None:  # type: ignore[no-untyped-def]
    q = team(hard, (0.0, 0.39))  # 0.16 below the coordinator, heading up: its radial projection (0, 0.311)
    v = filtered(hard, q, [[[0.0, 0.2], [0.0, 0.0]]])  # is outside the box; the nearest clear control in it
    np.testing.assert_allclose(v[0, 0], [np.sqrt(R**2 - 0.04**2), 0.2], atol=1e-12)  # is on the top edge
    assert np.all(np.abs(v) <= 0.2)


def test_two_controlled_agents_share_the_correction(hard) -> None:  # type: ignore[no-untyped-def]
    q = team(hard, (-0.2, -1.5), (0.2, -1.5))
    v = filtered(hard, q, [[[0.15, 0.0], [-0.15, 0.0]]])  # would end 0.1 apart: each gives up 0.0255
    np.testing.assert_allclose(v, [[[0.15 - (R - 0.1) / 2, 0.0], [-0.15 + (R - 0.1) / 2, 0.0]]], atol=1e-12)


def test_far_from_everyone_nothing_changes(hard) -> None:  # type: ignore[no-untyped-def]
    q = team(hard, (-2.5, 0.0), (2.5, 0.0))
    u = np.array([[[0.2, -0.13], [-0.2, 0.07]]])
    p = SeparationFilter(0.15).bind(hard)
    assert p(NP, q, u) is u and p.changed == 0 and p.team_steps == 1


def test_never_worse_and_inside_the_box_on_random_proposals(hard) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    q = np.repeat(np.array(hard.initial)[None], 4000, axis=0)
    fixed = q[:, 2:]
    near = fixed[np.arange(4000), rng.integers(0, 5, 4000)]  # each endDevice starts near a random fixed agent
    for i in (0, 1):
        q[:, i] = near + rng.uniform(-0.45, 0.45, (4000, 2))
    u = rng.uniform(-0.2, 0.2, (4000, 2, 2))
    p = SeparationFilter(0.15).bind(hard)
    v = p(NP, q, u)
    before, after = gaps(hard, q, u), gaps(hard, q, v)
    assert np.all(np.abs(v) <= 0.2)
    assert np.all(np.minimum(after, R) >= np.minimum(before, R) - 1e-12)  # the worst pair never worse
    apart = before >= R
    np.testing.assert_array_equal(v[apart], u[apart])  # a team already apart is left exactly as proposed
    now = gaps(hard, q, np.zeros_like(u))
    clear = now >= R  # apart now: standing still is clear, so the filter clears every pair
    assert np.all(after[clear] >= R - 1e-12) and (~apart & clear).sum() > 400
    assert p.changed == int(np.sum(np.any(v != u, axis=(1, 2)))) and p.team_steps == 4000
    one = SeparationFilter(0.15).bind(hard)  # batched = one team at a time
    rows = np.flatnonzero(~apart)[:30]
    np.testing.assert_array_equal(np.concatenate([one(NP, q[i:i + 1], u[i:i + 1]) for i in rows]), v[rows])


def test_torch_gives_the_numpy_values_and_a_gradient(hard) -> None:  # type: ignore[no-untyped-def]
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(1)
    q = np.repeat(np.array(hard.initial)[None], 200, axis=0)
    q[:, 0] = q[:, 2] + rng.uniform(-0.4, 0.4, (200, 2))
    q[:, 1] = q[:, 0] + rng.uniform(-0.4, 0.4, (200, 2))
    u = rng.uniform(-0.2, 0.2, (200, 2, 2))
    p = SeparationFilter(0.15).bind(hard)
    expect = p(NP, q, u)
    ut = torch.tensor(u, requires_grad=True)
    got = p(get_backend("torch"), torch.tensor(q), ut)
    np.testing.assert_allclose(got.detach().numpy(), expect, atol=1e-12)
    got.sum().backward()
    assert ut.grad is not None and torch.isfinite(ut.grad).all() and (ut.grad != 1).any()


def test_a_filtered_plan_keeps_apart_in_the_plain_loop(hard) -> None:  # type: ignore[no-untyped-def]
    from strelc.agents import heading_controls

    q0 = np.stack([hard.sample_initial(1, seed=1_000_000 + i)[0] for i in range(20)])
    plans = np.stack([heading_controls(hard, 0.0 * q[list(hard.controlled)], 12, initial=q) for q in q0])
    bare = simulate(hard, OpenLoop(plans), q0)
    policy = Filtered(hard, OpenLoop(plans), SeparationFilter(0.15))
    run = simulate(hard, policy, q0)
    d = np.linalg.norm(run.positions[:, :, :, None] - run.positions[:, :, None], axis=-1)
    d[:, :, np.arange(7), np.arange(7)] = np.inf
    assert d[:, 1:, :2].min() >= R - 1e-12  # straight to the origin runs into a coordinator: not here
    db = np.linalg.norm(bare.positions[:, :, :, None] - bare.positions[:, :, None], axis=-1)
    db[:, :, np.arange(7), np.arange(7)] = np.inf
    assert db[:, 1:, :2].min() < 0.15 and policy.projection.changed > 0
    alone = [simulate(hard, Filtered(hard, OpenLoop(plans[i:i + 1]), SeparationFilter(0.15)), q0[i:i + 1])
             for i in range(20)]  # batched = one team at a time, bit for bit (float64 throughout)
    np.testing.assert_array_equal(np.concatenate([r.positions for r in alone]), run.positions)


def test_the_learned_controller_batched_equals_per_team_and_the_plain_loop(hard) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("torch")
    from strelc.learn.closed_loop import closed_loop, controller_policy, initial_states
    from strelc.learn.controller import load_controller

    ctl = load_controller(ROOT / "examples" / "manet" / "hard-rnn.pt")
    q0 = initial_states(hard, range(1_000_000, 1_000_030))
    f = SeparationFilter(0.15)
    together, u = closed_loop(hard, ctl, q0, shield=f)
    alone = np.concatenate([closed_loop(hard, ctl, q[None], shield=f)[0] for q in q0])
    np.testing.assert_allclose(together, alone, atol=1e-5)  # float32 BLAS rounds one team and many apart
    plain = simulate(hard, controller_policy(hard, ctl, f), q0, fast=False)  # the fast form: float32 rounding
    np.testing.assert_allclose(plain.positions, together, atol=1e-5)  # (bit for bit on one BLAS thread only)
    np.testing.assert_allclose(plain.controls, u, atol=1e-5)
    bare = closed_loop(hard, ctl, q0)[0]
    d = np.linalg.norm(together[:, :, :, None] - together[:, :, None], axis=-1)
    d[:, :, np.arange(7), np.arange(7)] = np.inf
    assert d[:, 1:, :2].min() >= R - 1e-12 and not np.array_equal(bare, together)


def test_the_summary_records_the_filter(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from strelc.learn.evaluate import evaluate

    model = ROOT / "examples" / "manet" / "hard-rnn.pt"
    kw = {"n": 12, "batch_teams": 0, "plot": 0, "progress": False}
    off = evaluate(model, HARD, tmp_path / "off", **kw)
    on = evaluate(model, HARD, tmp_path / "on", shield=SeparationFilter(0.15, slack=0.002, sweeps=4), **kw)
    assert off["filter"] is None
    assert {k: on["filter"][k] for k in ("kind", "separation", "slack", "sweeps")} == \
        {"kind": "separation", "separation": 0.15, "slack": 0.002, "sweeps": 4}
    assert 0 < on["filter"]["changed_team_steps"] < 1
    assert json.loads((tmp_path / "on" / "summary.json").read_text())["filter"] == on["filter"]


def test_bad_input_is_one_line(hard, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    for bad, match in (({"separation": 0}, "separation must be a positive number, got 0"),
                       ({"separation": 0.15, "slack": -1}, "slack must be a number >= 0"),
                       ({"separation": 0.15, "sweeps": 0}, "sweeps must be an integer >= 1")):
        with pytest.raises(StrelError, match=match):
            SeparationFilter(**bad)
    double = dataclasses.replace(hard, dynamics=Dynamics("double_integrator", Bounds.symmetric(0.1)))
    with pytest.raises(StrelError, match=r"needs position control .* has double_integrator dynamics"):
        SeparationFilter(0.15).bind(double)
    tanh = dataclasses.replace(hard, dynamics=Dynamics(bounds=Bounds.symmetric(0.2, "tanh")))
    with pytest.raises(StrelError, match=r"needs clipped control bounds; .* bound_mode = 'tanh'"):
        SeparationFilter(0.15).bind(tanh)
    model = str(ROOT / "examples" / "manet" / "hard-rnn.pt")
    for argv, match in (([model, str(HARD), "--filter-separation", "-1"], "separation must be a positive number"),
                        ([str(HARD), "--controller", "mpc", "--filter-separation", "0"],
                         "separation must be a positive number, got 0.0")):
        assert main(["evaluate", *argv, "--out", str(tmp_path / "e")]) == 1
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "Traceback" not in err and match in err, err
    uni = tmp_path / "unicycle.toml"  # the receding horizon behind the filter on dynamics it refuses: before any solve
    uni.write_text(HARD.read_text().replace('"single_integrator"', '"unicycle"')
                   .replace('"../manet.strel"', f'"{(HARD.parent.parent / "manet.strel").as_posix()}"'))
    assert main(["evaluate", str(uni), "--controller", "mpc", "--filter-separation", "0.15", "--out",
                 str(tmp_path / "u")]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "needs position control" in err and "unicycle dynamics" in err, err
    assert not (tmp_path / "u").exists()


def test_the_torch_loop_filters_as_numpy_does_and_the_robustness_has_a_gradient(hard) -> None:  # type: ignore[no-untyped-def]
    torch = pytest.importorskip("torch")
    from strelc.learn.closed_loop import closed_loop, initial_states
    from strelc.learn.controller import load_controller
    from strelc.learn.finetune import TorchLSTMPolicy

    ctl = load_controller(ROOT / "examples" / "manet" / "hard-rnn.pt")
    q0 = initial_states(hard, range(1_000_000, 1_000_012))
    f = SeparationFilter(0.15)
    expect = closed_loop(hard, ctl, q0, shield=f)[0]
    policy = Filtered(hard, TorchLSTMPolicy(hard, ctl.torch_model, ctl.normalizer), f)
    run = simulate(hard, policy, torch.as_tensor(q0), backend="torch")
    np.testing.assert_allclose(run.positions.detach().numpy(), expect, atol=1e-5)  # the float32 network's rounding
    assert not np.array_equal(expect, closed_loop(hard, ctl, q0)[0])  # the filter acted on these starts
    rho = hard.monitor("torch")(run.trace).team[..., 0].sum()
    rho.backward()
    grads = [p.grad for p in ctl.torch_model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)
