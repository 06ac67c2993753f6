"""The generic trainer: fits a tiny synthetic task, resumes from a checkpoint; the NumPy LSTM equals torch's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from strelc.learn.features import Normalizer  # noqa: E402
from strelc.learn.model import LSTMController, NumpyLSTM  # noqa: E402
from strelc.learn.trainer import SequenceData, TrainConfig, Trainer, adam, plot_history  # noqa: E402


def synthetic(m: int = 48, t: int = 8, seed: int = 0) -> SequenceData:
    """Targets that need memory: the running mean of the first input feature, and its sign."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(m, t, 3))
    run = np.cumsum(x[..., :1], axis=1) / np.arange(1, t + 1)[:, None]
    return SequenceData(x, np.concatenate([run, 0.5 * np.tanh(3 * run)], axis=-1), np.arange(m))


def small(epochs: int, checkpoint_every: int = 25, callbacks: tuple = ()) -> Trainer:  # type: ignore[type-arg]
    return Trainer(lambda: LSTMController(3, 2, hidden=16, layers=1), optimizer=adam(1e-2),
                   config=TrainConfig(epochs=epochs, batch_size=16, seed=1, checkpoint_every=checkpoint_every),
                   callbacks=callbacks)


def test_fits_a_tiny_synthetic_dataset(tmp_path: Path) -> None:
    train, val = synthetic().split(0.25, seed=0)
    assert len(train) == 36 and len(val) == 12 and not set(train.ids) & set(val.ids)
    h = small(150).fit(train, val)
    assert h["train"][-1] < 0.02 < h["train"][0]
    assert h["val"][-1] < 0.05
    plot_history(h, tmp_path / "loss.png")
    assert (tmp_path / "loss.png").stat().st_size > 1000


def test_a_checkpoint_resumes_to_the_same_weights(tmp_path: Path) -> None:
    data = synthetic(m=24)
    straight = small(6, checkpoint_every=2)
    straight.fit(data)

    class Stop(Exception):
        pass

    def stop_at_5(trainer: Trainer, epoch: int, logs: dict[str, float]) -> None:
        if epoch == 5:
            raise Stop

    ckpt = tmp_path / "run.ckpt"
    with pytest.raises(Stop):
        small(6, checkpoint_every=2, callbacks=(stop_at_5,)).fit(data, checkpoint=ckpt)
    assert torch.load(ckpt, weights_only=True)["epoch"] == 4
    resumed = small(6, checkpoint_every=2)
    h = resumed.fit(data, checkpoint=ckpt)
    assert len(h["train"]) == 6
    for (k, a), b in zip(straight.model.state_dict().items(), resumed.model.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    with pytest.raises(Exception, match="other settings"):
        small(7, checkpoint_every=2).fit(data, checkpoint=ckpt)


def test_the_numpy_lstm_steps_like_torch() -> None:
    torch.manual_seed(0)
    model = LSTMController(5, 4, hidden=8, layers=3)
    z = np.random.default_rng(0).normal(size=(3, 6, 5))
    with torch.no_grad():
        y, _ = model(torch.as_tensor(z, dtype=torch.float32))
    net = NumpyLSTM(model)
    for batch, dtype in ((3, np.float32), (3, np.float64), (1, np.float32)):  # matrix and vector paths
        step = net.stepper(batch, dtype=dtype)
        out = np.stack([step(z[:batch, k]).copy() for k in range(6)], axis=-2)
        np.testing.assert_allclose(out.reshape(batch, 6, 4), y.numpy()[:batch], atol=1e-5)


def test_normalizer_inputs_and_targets() -> None:
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(10, 5, 3, 2))
    pos[:, :, 2] = 1.0  # an agent that never moves
    norm = Normalizer.fit(pos, np.array([0.2, 0.2]), horizon=4)
    z = norm.sequence(pos)
    assert z.shape == (10, 4, 7)
    np.testing.assert_allclose(z[..., 4:6], 0.0)  # the fixed agent: mean removed, std floored
    np.testing.assert_allclose(z[0, :, -1], [0, 0.25, 0.5, 0.75])
    u = rng.uniform(-0.2, 0.2, size=(10, 4, 2, 2))
    np.testing.assert_allclose(norm.controls(norm.targets(u), 2), u)
    again = Normalizer.from_dict(norm.to_dict())
    np.testing.assert_array_equal(again.sequence(pos), z)


def test_distance_features_against_a_brute_force_on_numpy_and_torch() -> None:
    from strelc.learn.features import distance_pairs, pair_distances

    rng = np.random.default_rng(1)
    q = rng.normal(size=(3, 5, 2))
    ctrl = (0, 3)
    brute = np.array([[np.hypot(*(q[b, c] - q[b, j])) for c in ctrl for j in range(5) if j != c] for b in range(3)])
    pairs = distance_pairs(5, ctrl)
    np.testing.assert_allclose(pair_distances(q, pairs), brute, atol=1e-9)
    t = torch.tensor(q, requires_grad=True)
    d = pair_distances(t, pairs)
    np.testing.assert_allclose(d.detach().numpy(), brute, atol=1e-9)
    d.sum().backward()
    assert t.grad is not None and torch.isfinite(t.grad).all()
    pos = rng.normal(size=(10, 5, 5, 2))
    norm = Normalizer.fit(pos, np.array([0.2, 0.2]), horizon=4, controlled=ctrl)
    z = norm.sequence(pos)
    assert z.shape == (10, 4, 2 * 5 + 1 + 2 * 4) == (10, 4, norm.n_inputs)
    flat = z[..., 11:].reshape(-1, 8)
    np.testing.assert_allclose(flat.mean(0), 0, atol=1e-9)  # each distance normalised by its own statistics
    np.testing.assert_allclose(flat.std(0), 1, atol=1e-9)
    again = Normalizer.from_dict(norm.to_dict())
    np.testing.assert_array_equal(again.sequence(pos), z)
    plain = Normalizer.from_dict({k: v for k, v in norm.to_dict().items() if not k.startswith(("d_", "controlled"))})
    assert plain.n_inputs == 11  # a model stored without the distance features reads as before
