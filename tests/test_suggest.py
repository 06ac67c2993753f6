"""The nearest-word rule behind every "did you mean"."""

from __future__ import annotations

import pytest

from strelc.suggest import did_you_mean, edit_distance, nearest

OPS = ("F", "G", "U", "eventually", "always", "until", "reach", "escape", "and", "or")


@pytest.mark.parametrize(("word", "meant"), [
    ("reahc", "reach"), ("g", "G"), ("evently", "eventually"), ("alway", "always"), ("untill", "until"),
    ("adn", "and"), ("Reach", "reach"), ("escpae", "escape"),
])
def test_misspellings_find_the_keyword(word: str, meant: str) -> None:
    assert nearest(word, OPS) == meant


@pytest.mark.parametrize("word", ["foo", "x", "xx", "drone", "E"])
def test_far_words_get_no_suggestion(word: str) -> None:
    assert nearest(word, OPS) is None
    assert did_you_mean(word, OPS) == ""


def test_did_you_mean_text_and_case_first() -> None:
    assert did_you_mean("Drone", ["base", "drone", "drones"]) == "; did you mean 'drone'?"
    assert nearest("x", ["x"]) is None  # the word itself is no suggestion


def test_edit_distance_counts_a_swap_as_one() -> None:
    assert edit_distance("reahc", "reach") == 1
    assert edit_distance("adn", "and") == 1
    assert edit_distance("evently", "eventually") == 3
    assert edit_distance("", "abc") == 3
