"""Bad input never reaches the user as a traceback (issue 19): each defect found by trying the
command line as a new user would, and a seeded mutation test over the shipped task, tree and
suite files (every mutant is accepted or refused with its file and, where there is one, its
line)."""

from __future__ import annotations

import copy
import os
import zlib
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from arch_bt.cli import main
from arch_bt.errors import ConfigError
from arch_bt.suite.metrics import TrialRecord
from arch_bt.suite.runner import run_suite, suite_fingerprint
from arch_bt.suite.spec import load_suite
from arch_bt.tasks import load_task
from tests.conftest import REPO

BEAM_TASK = REPO / "tasks" / "beam.yaml"
BEAM_TREE = REPO / "tasks" / "trees" / "beam.yaml"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _suite_text(**over) -> str:
    d = {"schema": "arch-bt/suite/1", "name": "s", "task": str(BEAM_TASK), "tree": str(BEAM_TREE),
         "policy": "oracle", "trials": 2, "seed": 1000}
    d.update(over)
    return yaml.safe_dump({k: v for k, v in d.items() if v is not None}, sort_keys=False)


def _refusal(tmp_path, capsys, *argv) -> str:
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    return err


# ---------------------------------------------------------------- 1-3, 6, 10-12: the files

@pytest.mark.parametrize("missing", ["task", "tree"])
def test_a_suite_without_task_or_tree_is_one_located_problem(tmp_path, missing):
    p = _write(tmp_path, "s.yaml", _suite_text(**{missing: None}))
    with pytest.raises(ConfigError) as e:
        load_suite(p)
    assert [i.message for i in e.value.issues] == [f"missing required key {missing!r}"]


def test_a_cad_entry_without_kind_says_only_that(tmp_path):
    text = BEAM_TASK.read_text().replace("cad: {kind: beam_leg}", "cad: {}", 1).replace(
        "workcell: workcells/", f"workcell: {REPO}/tasks/workcells/")
    p = _write(tmp_path, "t.yaml", text)
    with pytest.raises(ConfigError) as e:
        load_task(p)
    msgs = [i.message for i in e.value.issues]
    assert msgs == ["missing required key 'kind'"] and "object at 0x" not in str(e.value)


def test_a_workcell_loaded_after_other_problems_is_not_called_invalid():
    from arch_bt.workcell import load_workcell
    from arch_bt.yamlio import Issues, YamlDoc

    issues = Issues()
    issues.add(YamlDoc("task.yaml", {}, {}), ("parts",), "an earlier problem")
    wc = load_workcell(REPO / "tasks" / "workcells" / "panda_table.yaml", issues)
    assert wc is not None and len(issues.items) == 1


@pytest.mark.parametrize("description, why", [
    ({"a": {"b": 1}}, "expected a string"), (float("inf"), "expected a string"),
    ("x" * 2001, "at most 2000"),
])
def test_a_bad_description_is_refused(tmp_path, description, why):
    p = _write(tmp_path, "s.yaml", _suite_text(description=description))
    with pytest.raises(ConfigError, match=why):
        load_suite(p)


@pytest.mark.parametrize("name", ["../../escaped", "a/b", ".hidden", "x" * 5000, ""])
def test_a_suite_name_that_is_not_a_folder_name_is_refused(tmp_path, name):
    p = _write(tmp_path, "s.yaml", _suite_text(name=name))
    if name == "":
        assert load_suite(p).name == ""  # empty: the default output folder needs --out
        return
    with pytest.raises(ConfigError, match="invalid suite name"):
        load_suite(p)


def test_a_suite_task_that_is_a_directory_says_so(tmp_path):
    p = _write(tmp_path, "s.yaml", _suite_text(task=str(tmp_path)))
    with pytest.raises(ConfigError, match="is a directory"):
        load_suite(p)


def test_a_half_written_insert_checkpoint_is_called_truncated(tmp_path):
    from skills.insert.policy import InsertPolicy, PolicyLoadError
    from skills.insert.skill import DEFAULT_CHECKPOINT

    data = Path(DEFAULT_CHECKPOINT).read_bytes()
    half = tmp_path / "half.zip"
    half.write_bytes(data[: len(data) // 2])
    with pytest.raises(PolicyLoadError, match="truncated or corrupt") as e:
        InsertPolicy.load(half)
    assert "archive/" not in str(e.value)  # not the members of the embedded torch archive


@pytest.mark.parametrize("path, why", [
    ("[GRASP]", "must end with its one INSERT"),
    ("[GRASP, INSERT, INSERT]", "must end with its one INSERT"),
    ("[INSERT, GRASP]", "must end with its one INSERT"),
])
def test_a_shortest_path_that_cannot_assemble_a_part_is_refused(tmp_path, path, why):
    text = BEAM_TASK.read_text().replace("upright: [GRASP, INSERT]", f"upright: {path}").replace(
        "workcell: workcells/", f"workcell: {REPO}/tasks/workcells/")
    with pytest.raises(ConfigError, match=why):
        load_task(_write(tmp_path, "t.yaml", text))


def test_a_goal_depth_of_zero_is_refused(tmp_path):
    text = BEAM_TASK.read_text().replace("site: socket_1, depth: 0.030", "site: socket_1, depth: 0",
                                         1).replace("workcell: workcells/",
                                                    f"workcell: {REPO}/tasks/workcells/")
    with pytest.raises(ConfigError, match="must be > 0"):
        load_task(_write(tmp_path, "t.yaml", text))


def test_run_check_validates_without_running(tmp_path, capsys):
    assert main(["run", str(REPO / "scenarios" / "beam_perception.yaml"), "--check",
                 "--out", str(tmp_path / "never")]) == 0
    assert "is valid" in capsys.readouterr().out and not (tmp_path / "never").exists()
    bad = _write(tmp_path, "s.yaml", _suite_text(policy={"name": "oracle",
                                                         "options": {"insert_retry": 3}}))
    err = _refusal(tmp_path, capsys, "run", bad, "--check")
    assert "policy.options.insert_retry" in err and "insert_retries" in err


def test_demo_record_check_validates_without_recording(tmp_path, capsys):
    out, work = tmp_path / "never.hdf5", tmp_path / "work"
    assert main(["demo", "record", str(REPO / "scenarios" / "demos" / "stool_regrasp.yaml"),
                 "--check", "--out", str(out), "--work", str(work)]) == 0
    assert "suite 'demos_stool_regrasp' is valid (10 trials" in capsys.readouterr().out
    assert not out.exists() and not work.exists()


def test_a_learned_policy_with_a_bad_option_value_is_refused_at_load(tmp_path, capsys):
    bad = _write(tmp_path, "s.yaml", _suite_text(policy={"name": "dit", "options": {
        "checkpoint": str(REPO / "checkpoints" / "arbiter" / "beam.pt"), "params": "maybe"}}))
    err = _refusal(tmp_path, capsys, "run", bad, "--check")
    assert "params must be" in err


# ---------------------------------------------------------------- 4, 5, 9: the commands

def test_trace_commands_given_a_directory_answer_in_one_line(tmp_path, capsys):
    for cmd in ("show", "summary", "view"):
        err = _refusal(tmp_path, capsys, "trace", cmd, tmp_path)
        assert "is a directory" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("out", ["missing_dir/schema.json", "a_file/schema.json"])
def test_an_unwritable_output_is_one_line_not_a_traceback(tmp_path, capsys, out):
    (tmp_path / "a_file").write_text("x")
    err = _refusal(tmp_path, capsys, "tree", "schema", "--out", tmp_path / out)
    assert len(err.strip().splitlines()) == 1 and "schema.json" in err


def test_an_existing_file_as_a_suite_output_is_refused(tmp_path, capsys):
    (tmp_path / "out").write_text("x")
    _refusal(tmp_path, capsys, "run", REPO / "scenarios" / "smoke.yaml", "--out",
             tmp_path / "out", "--trials", "1")


def test_the_summary_of_an_incomplete_trace_says_it_has_no_result():
    from arch_bt.engine.report import format_summary

    s = {"task": "beam", "tree": "beam", "policy": "oracle", "seed": 1, "status": None,
         "reason": "incomplete trace", "ticks": None, "sim_time": None, "decisions": 3,
         "recoveries": 0, "primitives": {}, "failure_reasons": {}, "done": None}
    text = format_summary(s)
    assert "None" not in text and "no result record" in text


@pytest.mark.parametrize("argv", [
    ["task", "validate"], ["task", "show"], ["tree", "validate"], ["tree", "show"],
    ["trace", "show"], ["trace", "summary"], ["trace", "view"], ["trace", "follow", "--once"],
    ["demo", "show"], ["run"],
])
@pytest.mark.parametrize("given", ["directory", "missing", "empty"])
def test_every_file_command_refuses_a_directory_a_missing_or_an_empty_file(tmp_path, capsys,
                                                                           argv, given):
    target = {"directory": tmp_path / "d", "missing": tmp_path / "missing.yaml",
              "empty": tmp_path / "empty.yaml"}[given]
    (tmp_path / "d").mkdir()
    (tmp_path / "empty.yaml").write_text("")
    err = _refusal(tmp_path, capsys, *argv, target)
    assert target.name in err


# ---------------------------------------------------------------- 7, 13: resume, ray

def _suite(tmp_path, seed=1000):
    return load_suite(_write(tmp_path, f"s{seed}.yaml", _suite_text(seed=seed)))


def _fake_trial(s, i, out):
    trace = Path(out) / "traces" / f"trial_{i:04d}.jsonl"
    trace.parent.mkdir(parents=True, exist_ok=True)
    trace.write_text("{}\n")
    return TrialRecord(trial=i, seed=s.trial_seed(i), success=True, shortest_path=2,
                       trace=str(trace))


def test_resume_keeps_only_records_of_this_suite_with_their_traces(tmp_path, caplog):
    out = tmp_path / "run"
    first = run_suite(_suite(tmp_path, 1000), out, _fake_trial, progress=False)
    assert [r.seed for r in first] == [1000, 1001]
    assert first[0].trace == "traces/trial_0000.jsonl"  # relative: a copied folder stays whole
    fp = json.loads((out / "suite.json").read_text())["fingerprint"]
    assert all(r.fingerprint == fp for r in first)
    # the same suite: nothing re-runs
    calls = []

    def counting(s, i, o):
        calls.append(i)
        return _fake_trial(s, i, o)

    run_suite(_suite(tmp_path, 1000), out, counting, resume=True, progress=False)
    assert calls == []
    # the seed changed: every record is another suite's, and re-runs (it used to report seed
    # 2000 over records made with seeds 1000-1001)
    again = run_suite(_suite(tmp_path, 2000), out, counting, resume=True, progress=False)
    assert calls == [0, 1] and [r.seed for r in again] == [2000, 2001]
    assert "re-running 2 finished trial(s)" in caplog.text
    # a record whose trace is gone re-runs
    calls.clear()
    (out / "traces" / "trial_0001.jsonl").unlink()
    run_suite(_suite(tmp_path, 2000), out, counting, resume=True, progress=False)
    assert calls == [1] and "its trace is missing" in caplog.text


def test_resume_in_a_copied_folder_uses_the_copy_s_traces(tmp_path):
    import shutil

    out = tmp_path / "run"
    run_suite(_suite(tmp_path), out, _fake_trial, progress=False)
    copy_ = tmp_path / "copy"
    shutil.copytree(out, copy_)
    shutil.rmtree(out)
    calls = []
    run_suite(_suite(tmp_path), copy_, lambda s, i, o: calls.append(i) or _fake_trial(s, i, o),
              resume=True, progress=False)
    assert calls == []


def test_the_fingerprint_follows_the_files_the_records_depend_on(tmp_path):
    s = _suite(tmp_path)
    a = suite_fingerprint(s)["fingerprint"]
    assert suite_fingerprint(s)["fingerprint"] == a
    import dataclasses

    assert suite_fingerprint(dataclasses.replace(s, trials=50))["fingerprint"] == a
    assert suite_fingerprint(dataclasses.replace(s, horizon=10))["fingerprint"] != a
    tree = tmp_path / "tree.yaml"
    tree.write_text(BEAM_TREE.read_text() + "\n# edited\n")
    assert suite_fingerprint(dataclasses.replace(s, tree=tree))["fingerprint"] != a


def test_a_local_ray_cluster_keeps_its_session_files_with_the_run(tmp_path, monkeypatch):
    import sys
    import types

    seen = {}
    fake = types.ModuleType("ray")
    fake.is_initialized = lambda: False
    fake.init = lambda **kw: seen.update(kw)
    fake.shutdown = lambda: None
    class Ref:  # an object reference: hashable by identity
        def __init__(self, args):
            self.args = args

    fake.remote = lambda fn: types.SimpleNamespace(remote=lambda *a: Ref(a))
    fake.wait = lambda pending, num_returns: (list(pending)[:1], [])
    fake.get = lambda ref: _fake_trial(*ref.args[1:4])
    monkeypatch.setitem(sys.modules, "ray", fake)
    out = tmp_path / "run"
    run_suite(_suite(tmp_path), out, _fake_trial, ray_address="local", progress=False)
    assert Path(seen["_temp_dir"]) == (out / "ray").resolve()
    run_suite(_suite(tmp_path), tmp_path / "r2", _fake_trial, ray_address="local",
              progress=False, ray_temp_dir=tmp_path / "elsewhere")
    assert Path(seen["_temp_dir"]) == (tmp_path / "elsewhere").resolve()


# ---------------------------------------------------------------- 8: faults

class _World:
    source = "ground_truth"

    def __init__(self, task):
        from arch_bt.world import AssemblyState

        self.state = AssemblyState()
        self._task = task

    def part_pose(self, name):
        from arch_bt.geometry import Pose

        return Pose()


def _insert_failures(faults, attempts=4, seed=0) -> list[bool]:
    """Which of ``attempts`` INSERT attempts on leg_1 see the shifted receptacle."""
    from arch_bt.suite.faults import NoisyWorld
    from arch_bt.suite.spec import PoseNoise

    task = load_task(BEAM_TASK)
    w = NoisyWorld(_World(task), PoseNoise(), np.random.default_rng(seed), task, tuple(faults),
                   clock=lambda: 12.5)
    out = []
    for _ in range(attempts):
        w.notify("primitive_start", {"skill": "INSERT", "params": {"part": "leg_1"}})
        out.append(w.part_pose("base").p[0] != 0.0)
        w.notify("primitive_end", {"skill": "INSERT", "params": {"part": "leg_1"}})
    return out, w.log.events


def test_insert_fail_honours_its_probability_and_adds_up_entries():
    from arch_bt.suite.spec import Fault

    never, _ = _insert_failures([Fault("insert_fail", probability=0.0, part="leg_1", attempts=3)])
    assert never == [False] * 4
    two, log = _insert_failures([Fault("insert_fail", part="leg_1", attempts=1),
                                 Fault("insert_fail", part="leg_1", attempts=1)])
    assert two == [True, True, False, False]
    assert [e["t"] for e in log] == [12.5, 12.5]  # logged when it fired, not at t = 0
    some = [_insert_failures([Fault("insert_fail", probability=0.5, part="leg_1",
                                    attempts=4)], seed=k)[0] for k in range(20)]
    n = sum(map(sum, some))
    assert 20 < n < 60  # about half of 80


# ---------------------------------------------------------------- mutation test

SHIPPED = sorted([*(REPO / "tasks").glob("*.yaml"), *(REPO / "tasks" / "trees").glob("*.yaml"),
                  *(REPO / "scenarios").glob("*.yaml")])
WEIRD = [None, 0, -1, 1e9, float("inf"), float("nan"), "", "x" * 300, [], {}, [1, [2]],
         {"a": {"b": {}}}, True, "../../etc/passwd"]


def _mutants(doc, rng, n):
    """Seeded mutants: a value replaced by a weird one, a key deleted, a bogus key added."""
    paths = []

    def walk(node, path):
        if isinstance(node, dict):
            for k, v in node.items():
                paths.append(path + (k,))
                walk(v, path + (k,))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                paths.append(path + (i,))
                walk(v, path + (i,))

    walk(doc, ())
    for _ in range(n):
        m = copy.deepcopy(doc)
        path = paths[int(rng.integers(len(paths)))]
        parent = m
        for k in path[:-1]:
            parent = parent[k]
        op = int(rng.integers(3))
        if op == 0:
            parent[path[-1]] = WEIRD[int(rng.integers(len(WEIRD)))]
        elif op == 1:
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent["bogus_key"] = 1
        else:
            parent.append({"bogus": 1})
        yield m


def _load(kind, path):
    if kind == "suite":
        from arch_bt.suite.episode import check_suite

        check_suite(load_suite(path))
    elif kind == "tree":
        from arch_bt.engine import Engine
        from skills.library import default_skills

        Engine(default_skills()).load(path)
    else:
        load_task(path)


@pytest.mark.parametrize("src", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_mutant_of_a_shipped_file_is_accepted_or_refused_with_its_location(tmp_path, src):
    kind = "suite" if src.parent.name == "scenarios" else "tree" if src.parent.name == "trees" \
        else "task"
    doc = yaml.safe_load(src.read_text())
    rng = np.random.default_rng(zlib.crc32(src.name.encode()))
    for k, m in enumerate(_mutants(doc, rng, int(os.environ.get("ARCH_MUTANTS", "10")))):
        p = src.parent / f".mutant_{k}_{src.name}"  # beside the original: relative paths hold
        try:
            p.write_text(yaml.safe_dump(m, sort_keys=False))
            try:
                _load(kind, p)
            except ConfigError as e:
                for issue in e.issues:
                    assert issue.file and issue.message, str(e)
                    assert str(p) in issue.file or issue.file.endswith(".yaml"), str(e)
        finally:
            p.unlink(missing_ok=True)


def test_a_knock_out_of_the_fixture_has_a_chance_at_every_placement():
    """A peg placed in the fixture, picked up and placed again gets a second chance of being
    knocked out (it used to get one per episode)."""
    from arch_bt.geometry import Pose
    from arch_bt.suite.faults import FaultyBackend
    from arch_bt.suite.spec import Fault

    task = load_task(REPO / "tasks" / "fmb.yaml")
    slot = task.fixed_pose("fixture") @ task.geometry("fixture").sites["slot"]

    class Inner:
        sim_time = 0.0
        pushes: list = []

        def body_names(self):
            return ["fixture", *task.movable_parts]

        def body_pose(self, name):
            if name == "fixture":
                return task.fixed_pose("fixture")
            return slot if name == "hexagon" else Pose((-5.0, -5.0, 0.0))

        def body_velocity(self, name):
            return np.zeros(3)

        def apply_force(self, name, force, duration):
            self.pushes.append(name)

        def step(self):
            pass

    world = _World(task)
    inner = Inner()
    be = FaultyBackend(inner, (Fault("knock_out_of_fixture", probability=1.0),),
                       np.random.default_rng(0), world, task)
    be.step(3)
    assert inner.pushes == ["hexagon"]  # once per placement, not every step
    world.state.held = "hexagon"  # picked up again ...
    be.step()
    world.state.held = None  # ... and placed again
    be.step(3)
    assert inner.pushes == ["hexagon", "hexagon"]


@pytest.mark.parametrize("argv", [
    ["task", "render", BEAM_TASK, "--out"], ["perceive", BEAM_TASK, "--out"],
    ["run", REPO / "scenarios" / "smoke.yaml", "--out"],
    ["demo", "record", REPO / "scenarios" / "demos" / "beam.yaml", "--out"],
    ["train", "arbiter", REPO / "data" / "demos_beam_10.hdf5", "--config",
     REPO / "arch_dit" / "configs" / "beam.yaml", "--out"],
    ["tree", "schema", "--out"],
])
@pytest.mark.parametrize("where", ["/proc/arch_bt_out", "missing_dir/sub/out", "a_file/out"])
def test_every_command_refuses_an_unwritable_output_before_working(tmp_path, capsys, argv,
                                                                   where):
    (tmp_path / "a_file").write_text("x")
    out = Path(where) if where.startswith("/") else tmp_path / where
    if argv[0] == "run" and where == "missing_dir/sub/out":
        return  # a folder output: its missing parents are created
    err = _refusal(tmp_path, capsys, *argv, out)
    assert len(err.strip().splitlines()) == 1 and str(out) in err


def test_a_training_config_names_its_task_from_the_repository_root(tmp_path, monkeypatch):
    from arch_dit.train import task_path

    monkeypatch.chdir(tmp_path)  # arch train run from elsewhere
    assert task_path("tasks/beam.yaml") == BEAM_TASK
    assert task_path(str(BEAM_TASK)) == BEAM_TASK


@pytest.mark.parametrize("only, why", [("x", "comma-separated trial indices"),
                                       ("0,99", "must be in 0.."), ("3-1", "a range goes up"),
                                       ("0-99", "must be in 0..")])
def test_run_only_with_bad_trial_indices_is_refused(tmp_path, capsys, only, why):
    err = _refusal(tmp_path, capsys, "run", REPO / "scenarios" / "smoke.yaml", "--out",
                   tmp_path / "out", "--only", only)
    assert why in err and not (tmp_path / "out").exists()


def test_run_only_reads_indices_and_inclusive_ranges():
    from arch_bt.cli import _parse_only

    assert _parse_only("1, 4-6,9", 10) == [1, 4, 5, 6, 9]
    assert _parse_only(None, 10) is None
