"""Which seeds each purpose draws: named, disjoint ranges of start seeds, and keyed streams.

A *start seed* i names an initial state, ``scenario.sample_initial(1, seed=i)[0]`` (dataset
job i solves from it, with the optimiser seeded i).  Each purpose owns one range of start
seeds, so that no start is both learnt from and scored on:

    training     0 .. 899999          dataset jobs (strelc dataset: 0..N-1), fine-tuning's fresh draws
    validation   900000 .. 999999     the starts that choose the kept weights (fine-tuning, DAgger rounds)
    held_out     1000000 .. 1999999   strelc evaluate (default: 1000000..)
    relabel      2000000 .. 2999999   DAgger's relabelled starts, round r's block after round r - 1's
    held_out_2   3000000 .. 3999999   further held-out sets (docs/results.md's 2000 starts)

A stream that is not a start (the disturbance a start meets) is drawn from
``SeedSequence(i, spawn_key=(KEY,))``: the spawn key pads the entropy to five words, so such a
stream is never one that an integer seed or a two-word list ``[seed, k]`` gives (the starts, the
trainer's shuffles ``[seed, epoch]``, fine-tuning's ``[seed, step]``, DAgger's tracking noise
``[seed, TRACKING_NOISE]`` and its screening draw ``[seed, SCREENING]``).  Dataset and fine-tuning
starts share the training range on purpose: both are what the controller learns from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strelc.diagnostics import StrelError


@dataclass(frozen=True)
class SeedRange:
    """Start seeds ``first`` .. ``stop - 1``, owned by one purpose."""

    name: str
    first: int
    stop: int

    def take(self, n: int, offset: int = 0) -> range:
        """Seeds ``first + offset`` .. ``first + offset + n - 1``; an error where they leave the range."""
        lo = self.first + offset
        if n < 0 or offset < 0 or lo + n > self.stop:
            raise StrelError(f"{n} {self.name} starts from seed {lo} leave the {self.name} seeds "
                             f"{self.first}..{self.stop - 1}")
        return range(lo, lo + n)

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int | np.integer) and self.first <= int(seed) < self.stop


TRAINING = SeedRange("training", 0, 900_000)
VALIDATION = SeedRange("validation", 900_000, 1_000_000)
HELD_OUT = SeedRange("held-out", 1_000_000, 2_000_000)
RELABEL = SeedRange("relabel", 2_000_000, 3_000_000)
HELD_OUT_2 = SeedRange("further held-out", 3_000_000, 4_000_000)
RANGES: tuple[SeedRange, ...] = (TRAINING, VALIDATION, HELD_OUT, RELABEL, HELD_OUT_2)

# purpose keys of the streams that are not starts (spawn keys and second words; see the module doc)
DISTURBANCE = 0xD157  # the disturbance start i meets: SeedSequence(i, spawn_key=(DISTURBANCE,))
TRACKING_NOISE = 0xDA66E  # DAgger's noisy tracking runs: default_rng([seed, TRACKING_NOISE])
SCREENING = 0x5C4EE  # which of a DAgger round's satisfied starts are relabelled: default_rng([seed, SCREENING])


def validation_starts(n: int) -> range:
    """The first ``n`` validation start seeds (900000..)."""
    return VALIDATION.take(n)


def relabel_starts(round: int, starts: int) -> range:
    """DAgger round ``round``'s (1-based) ``starts`` start seeds: the block after round ``round - 1``'s."""
    return RELABEL.take(starts, (round - 1) * starts)


def disturbance_rng(seed: int | None) -> np.random.Generator:
    """The stream of start ``seed``'s disturbance (fresh entropy for ``None``)."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(DISTURBANCE,)))


def tracking_rng(seed: int) -> np.random.Generator:
    """The stream of DAgger's noisy tracking runs of the relabel set learnt with ``seed``."""
    return np.random.default_rng([seed, TRACKING_NOISE])


def screening_rng(seed: int) -> np.random.Generator:
    """The stream that draws which satisfied starts a DAgger round relabels (``[dagger] successes``)."""
    return np.random.default_rng([seed, SCREENING])
