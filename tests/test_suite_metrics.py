"""SR, SPL, % Grasped and % Inserted exactly as the paper defines them, on hand-built trials."""

import pytest

from arch_bt.suite.metrics import (Attempt, TrialRecord, failure_counts, grasp_rate, insert_rate,
                                   spl, success_rate, summarize)

G, GF = Attempt("GRASP", "leg_1", True), Attempt("GRASP", "leg_1", False, "grasp_slip")
I, IF = Attempt("INSERT", "leg_1", True), Attempt("INSERT", "leg_1", False, "jam")


def trial(i, success, attempts, shortest=2, **kw):
    return TrialRecord(trial=i, seed=i, success=success, shortest_path=shortest,
                       attempts=tuple(attempts), **kw)


def test_success_rate_counts_completed_trials():
    assert success_rate([trial(0, True, [G, I]), trial(1, False, [GF])]) == 0.5


def test_spl_is_one_for_shortest_paths_and_penalises_detours():
    perfect = trial(0, True, [G, I])
    retried = trial(1, True, [GF, G, I])  # 3 primitives where 2 suffice
    failed = trial(2, False, [G, IF])
    assert spl([perfect]) == 1.0
    assert spl([retried]) == pytest.approx(2 / 3)
    assert spl([perfect, retried, failed]) == pytest.approx((1 + 2 / 3 + 0) / 3)


def test_spl_never_rewards_fewer_primitives_than_the_shortest_path():
    lucky = trial(0, True, [I], shortest=2)  # p < l: max(p, l) = l
    assert spl([lucky]) == 1.0


def test_stage_rates_are_per_attempt_and_per_part():
    trials = [trial(0, True, [GF, G, I]), trial(1, False, [G, IF, Attempt("GRASP", "foot_1", True)])]
    assert grasp_rate(trials) == (pytest.approx(3 / 4), 4)
    assert grasp_rate(trials, "leg_1") == (pytest.approx(2 / 3), 3)
    assert insert_rate(trials) == (0.5, 2)
    assert insert_rate(trials, "foot_1") == (None, 0)


def test_failure_reasons_are_counted_and_crashes_are_failures():
    crashed = trial(2, False, [], error="Traceback ...")
    s = summarize([trial(0, True, [GF, G, I]), crashed])
    assert s.errors == 1 and s.sr == 0.5
    assert failure_counts([trial(0, True, [GF, G, I]), crashed]) == {"GRASP:grasp_slip": 1,
                                                                      "episode:error": 1}


def test_metrics_need_trials():
    with pytest.raises(ValueError):
        success_rate([])


def test_moving_home_is_not_part_of_the_path():
    home = Attempt("MOVE", None, True)
    assert spl([trial(0, True, [G, I, home])]) == 1.0
