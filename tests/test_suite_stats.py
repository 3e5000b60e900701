"""The statistics of every comparison: Wilson intervals and the exact McNemar test."""

import pytest

from arch_bt.suite.stats import mcnemar_p, wilson


@pytest.mark.parametrize("k, n, lo, hi", [
    (20, 20, 0.839, 1.0),   # 20/20 still leaves 16 points below
    (10, 20, 0.299, 0.701),  # 20 trials: about +-20 points
    (25, 50, 0.366, 0.634),
    (0, 10, 0.0, 0.278),
])
def test_wilson_intervals_match_the_textbook_values(k, n, lo, hi):
    a, b = wilson(k, n)
    assert a == pytest.approx(lo, abs=2e-3) and b == pytest.approx(hi, abs=2e-3)


def test_no_trials_says_nothing():
    assert wilson(0, 0) == (0.0, 1.0)


def test_exact_mcnemar_counts_only_discordant_pairs():
    assert mcnemar_p(0, 0) == 1.0
    assert mcnemar_p(6, 0) == pytest.approx(2 / 64)
    assert mcnemar_p(0, 6) == mcnemar_p(6, 0)
    assert mcnemar_p(5, 1) == pytest.approx(2 * 7 / 64)
