"""The suite runner: same records whatever the number of workers, resume, crashes recorded."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arch_bt.suite.metrics import MEASURED_KEYS, Attempt, TrialRecord
from arch_bt.suite.runner import (record_from_json, record_to_json, resolve_trace, run_suite,
                                   trial_path)
from arch_bt.suite.spec import PolicySpec, Randomization, SuiteSpec

REPO = Path(__file__).resolve().parents[1]


def suite(trials: int = 6) -> SuiteSpec:
    return SuiteSpec(name="fake", file="fake.yaml", task=Path("t"), tree=Path("t"),
                     policy=PolicySpec("random"), trials=trials, seed=10, horizon=100, parts=None,
                     perception=False, randomization=Randomization(), faults=())


def fake_trial(s: SuiteSpec, i: int, out: Path) -> TrialRecord:
    """Deterministic in the seed, like a real episode; trial 3 crashes."""
    if i == 3:
        raise RuntimeError("simulated crash in trial 3")
    rng = np.random.default_rng(s.trial_seed(i))
    n_fail = int(rng.integers(0, 3))
    attempts = [Attempt("GRASP", "p", False, "grasp_slip")] * n_fail + [Attempt("GRASP", "p", True),
                                                                       Attempt("INSERT", "p", True)]
    return TrialRecord(trial=i, seed=s.trial_seed(i), success=bool(rng.random() < 0.8),
                       shortest_path=2, attempts=tuple(attempts), sim_s=1.0, wall_s=0.01)


def pid_trial(s: SuiteSpec, i: int, out: Path) -> TrialRecord:
    """Says which process ran it."""
    import os

    return TrialRecord(trial=i, seed=s.trial_seed(i), success=True, shortest_path=2,
                       attempts=(), sim_s=1.0, wall_s=0.01, extra={"pid": os.getpid()})


def strip(records):
    # wall time and the run's fingerprint (it follows the working tree's git state, which an
    # edit during the test changes) are not the episode's result
    return [record_to_json(r) | {"wall_s": 0.0, "error": (r.error or "").splitlines()[-1:],
                                 "fingerprint": None}
            for r in records]


def test_records_round_trip_through_json():
    r = fake_trial(suite(), 0, Path("."))
    assert record_from_json(json.loads(json.dumps(record_to_json(r)))) == r


def test_a_crashing_trial_is_an_error_record_and_the_suite_goes_on(tmp_path):
    recs = run_suite(suite(), tmp_path, fake_trial, progress=False)
    assert len(recs) == 6 and [r.trial for r in recs] == list(range(6))
    assert recs[3].error is not None and "simulated crash in trial 3" in recs[3].error
    assert not recs[3].success
    assert all(r.error is None for i, r in enumerate(recs) if i != 3)
    assert trial_path(tmp_path, 5).is_file()


def test_two_workers_give_the_same_records_as_one(tmp_path):
    one = run_suite(suite(), tmp_path / "one", fake_trial, workers=1, progress=False)
    two = run_suite(suite(), tmp_path / "two", fake_trial, workers=2, progress=False)
    assert strip(one) == strip(two)


def test_resume_skips_finished_trials(tmp_path):
    run_suite(suite(trials=3), tmp_path, fake_trial, progress=False)
    before = {i: trial_path(tmp_path, i).stat().st_mtime_ns for i in range(3)}
    recs = run_suite(suite(trials=5), tmp_path, fake_trial, resume=True, progress=False)
    assert [trial_path(tmp_path, i).stat().st_mtime_ns for i in range(3)] == list(before.values())
    assert len(recs) == 5 and all(trial_path(tmp_path, i).is_file() for i in range(5))


def test_ray_gives_the_same_records_as_the_process_pool(tmp_path):
    import pytest

    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        via_ray = run_suite(suite(), tmp_path / "ray", fake_trial, ray_address="auto",
                            progress=False)
    finally:
        ray.shutdown()
    pool = run_suite(suite(), tmp_path / "pool", fake_trial, workers=2, progress=False)
    assert strip(via_ray) == strip(pool)




def _without_wall_clock(x):
    if isinstance(x, dict):
        return {k: _without_wall_clock(v) for k, v in x.items() if k not in MEASURED_KEYS}
    if isinstance(x, list):
        return [_without_wall_clock(v) for v in x]
    return x


def _trace_events(path: str) -> list[dict]:
    """A trace without its header and its wall-clock measurements (what must be reproducible)."""
    events = [json.loads(line) for line in Path(path).read_text().splitlines()]
    return [_without_wall_clock(e) for e in events if e.get("type") != "header"]


@pytest.mark.sim
def test_real_trials_are_reproducible_whatever_the_number_of_workers(tmp_path):
    """Two real Beam trials (one part each: a leg, then its foot is not spawned) run one after
    the other in this process and in two worker processes: the records and the traces are the
    same. Planning budgets count work and OMPL is re-seeded per query, so neither the machine's
    load nor what ran earlier in the process changes an episode."""
    from arch_bt.suite.episode import run_trial
    from arch_bt.suite.spec import load_suite

    src = tmp_path / "beam_two.yaml"
    src.write_text(
        "schema: arch-bt/suite/1\nname: beam_two\n"
        f"task: {REPO / 'tasks/beam.yaml'}\ntree: {REPO / 'tasks/trees/beam.yaml'}\n"
        "policy: oracle\ntrials: 2\nseed: 11\nhorizon: 6000\nparts: [leg_1]\ninsert: scripted\n")
    s = load_suite(src)
    serial = run_suite(s, tmp_path / "one", run_trial, workers=1, progress=False)
    pool = run_suite(s, tmp_path / "two", run_trial, workers=2, progress=False)
    assert all(r.error is None for r in serial + pool)
    assert all(len(r.attempts) >= 2 for r in serial)  # at least a GRASP and an INSERT ran
    assert [r.sim_s for r in serial] == [r.sim_s for r in pool]
    for a, b in zip(serial, pool):
        d1, d2 = (_without_wall_clock(record_to_json(r)) for r in (a, b))
        for d in (d1, d2):  # the run's own metadata (the fingerprint follows git's state)
            d.pop("trace"), d.pop("fingerprint")
        assert d1 == d2
        # records name their traces relative to their run folder
        assert a.trace == b.trace == f"traces/trial_{a.trial:04d}.jsonl"
        assert _trace_events(resolve_trace(a, tmp_path / "one")) == \
            _trace_events(resolve_trace(b, tmp_path / "two"))


def test_only_runs_the_named_trials_and_returns_their_records_in_that_order(tmp_path):
    recs = run_suite(suite(), tmp_path, fake_trial, only=[5, 1], progress=False)
    assert [r.trial for r in recs] == [5, 1]
    assert strip(recs) == strip([fake_trial(suite(), 5, tmp_path), fake_trial(suite(), 1, tmp_path)])
    assert sorted(p.name for p in (tmp_path / "trials").iterdir()) == ["trial_0001.json",
                                                                        "trial_0005.json"]
    with pytest.raises(ValueError, match="out of range 0..5"):
        run_suite(suite(), tmp_path, fake_trial, only=[6], progress=False)


def test_isolate_runs_every_trial_in_a_fresh_process_even_with_one_worker(tmp_path):
    """(A trial's record otherwise depends, in the last digits, on what its worker ran before.)"""
    import os

    recs = run_suite(suite(4), tmp_path, pid_trial, workers=1, isolate=True, progress=False)
    pids = [r.extra["pid"] for r in recs]
    assert len(set(pids)) == 4 and os.getpid() not in pids
    shared = run_suite(suite(4), tmp_path / "shared", pid_trial, workers=1, progress=False)
    assert {r.extra["pid"] for r in shared} == {os.getpid()}
