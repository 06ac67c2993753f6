"""The seed ranges of strelc.seeds: disjoint, where the case study has always drawn, and the
disturbance stream apart from every start's."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from strelc import seeds
from strelc.diagnostics import StrelError
from strelc.synth.mpc import disturbance


def test_ranges_are_disjoint_and_named_once() -> None:
    for a, b in itertools.combinations(seeds.RANGES, 2):
        assert a.stop <= b.first or b.stop <= a.first, (a, b)
    assert len({r.name for r in seeds.RANGES}) == len(seeds.RANGES)
    assert sorted(seeds.RANGES, key=lambda r: r.first)[0].first == 0


def test_the_case_study_draws_where_it_did() -> None:
    assert seeds.validation_starts(4) == range(900_000, 900_004)
    assert seeds.relabel_starts(1, 2000) == range(2_000_000, 2_002_000)
    assert seeds.relabel_starts(3, 2000) == range(2_004_000, 2_006_000)
    assert seeds.HELD_OUT.first == 1_000_000 and 1_000_274 in seeds.HELD_OUT
    assert 899_999 in seeds.TRAINING and 900_000 not in seeds.TRAINING
    rng = seeds.tracking_rng(7)  # DAgger's tracking noise stream, unchanged
    assert rng.normal() == np.random.default_rng([7, 0xDA66E]).normal()


def test_a_purpose_that_outgrows_its_range_is_an_error() -> None:
    with pytest.raises(StrelError, match="validation starts from seed 900000 leave the validation seeds"):
        seeds.validation_starts(100_001)
    with pytest.raises(StrelError, match="relabel"):
        seeds.relabel_starts(501, 2000)  # round 501 of 2000 starts would reach 3000000


def test_a_starts_disturbance_is_no_other_starts_stream() -> None:
    # before: start s met default_rng(s + 1000003), so evaluation start 1000000's disturbance was the
    # stream that drew DAgger's relabel start 2000003
    push = disturbance(1_000_000, 1.0, 5, 3)
    assert not np.allclose(push, np.random.default_rng(2_000_003).standard_normal((5, 3, 2)))
    assert not np.allclose(push, np.random.default_rng(1_000_000).standard_normal((5, 3, 2)))
    again = disturbance(1_000_000, 1.0, 5, 3)
    assert np.array_equal(push, again)  # every controller from the start meets the same draw
    key = np.random.SeedSequence(1_000_000, spawn_key=(seeds.DISTURBANCE,))
    assert np.array_equal(push, np.random.default_rng(key).standard_normal((5, 3, 2)))
    assert disturbance(1_000_000, 0.5, 5, 3) == pytest.approx(0.5 * push)


def test_dagger_refuses_rounds_that_outgrow_the_relabel_seeds_before_any_work(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from strelc.learn.dagger import dagger
    from strelc.learn.settings import DaggerSettings, TrainSettings

    with pytest.raises(StrelError, match=r"2000 relabel starts from seed 3000000 leave the relabel seeds 2000000\.\."):
        dagger(tmp_path / "ds", tmp_path / "m.pt", TrainSettings(dagger=DaggerSettings(rounds=501, starts=2000)))
    assert not (tmp_path / "m.pt.dagger").exists()
