"""Suite files are validated strictly, with every problem reported together."""

from pathlib import Path

import pytest

from arch_bt.errors import ConfigError
from arch_bt.suite.spec import load_suite

GOOD = """\
schema: arch-bt/suite/1
name: stool_faults
task: task.yaml
tree: tree.yaml
policy: {name: random, options: {temperature: 1.0}}
trials: 5
seed: 100
parts: [leg_1, foot_1]
randomization:
  pose_noise: {translation_mm: 2.0, rotation_deg: 2.0}
  friction_scale: [0.8, 1.2]
faults:
  - {kind: grasp_slip, probability: 0.25}
  - {kind: push, after: "INSERT:leg_1", part: leg_1, force_n: 20}
  - {kind: insert_fail, part: foot_1, attempts: 2}
"""
PARTS = {"leg_1", "foot_1", "leg_2"}


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "task.yaml").write_text("x: 1\n")
    (tmp_path / "tree.yaml").write_text("x: 1\n")
    f = tmp_path / "suite.yaml"
    f.write_text(text)
    return f


def test_a_valid_suite_loads_into_typed_values(tmp_path):
    s = load_suite(write(tmp_path, GOOD), PARTS)
    assert s.trials == 5 and s.trial_seed(3) == 103 and s.horizon == 25000
    assert s.policy.name == "random" and s.policy.options == {"temperature": 1.0}
    assert s.parts == ("leg_1", "foot_1")
    assert s.randomization.pose_noise.translation_mm == 2.0
    assert [f.kind for f in s.faults] == ["grasp_slip", "push", "insert_fail"]
    assert s.faults[1].after == "INSERT:leg_1" and s.faults[2].attempts == 2
    assert s.faults[2].shift_mm is None  # four times the clearance
    assert s.task == (tmp_path / "task.yaml").resolve()


def test_defaults_are_twenty_trials_and_no_faults(tmp_path):
    s = load_suite(write(tmp_path, "schema: arch-bt/suite/1\nname: a\ntask: task.yaml\n"
                                   "tree: tree.yaml\npolicy: oracle\n"))
    assert s.trials == 20 and s.faults == () and not s.perception and s.parts is None
    assert s.unbook_after is None  # a booked part is never withdrawn by the camera


def test_perception_may_withdraw_a_booking_after_n_contradicting_checks(tmp_path):
    s = load_suite(write(tmp_path, GOOD + "perception: {enabled: true, unbook_after: 2}\n"), PARTS)
    assert s.perception and s.unbook_after == 2


@pytest.mark.parametrize("old,new,path,fragment", [
    ("trials: 5", "trials: 5\ncolour: red", "colour", "unknown key 'colour'"),
    ("trials: 5", "trials: 0", "trials", "out of range"),
    ("[leg_1, foot_1]", "[leg_1, leg_9]", "parts[1]", "undefined part 'leg_9'"),
    ("[0.8, 1.2]", "[1.2, 0.8]", "randomization.friction_scale", "range [1.2, 0.8] is empty"),
    ("kind: grasp_slip, probability: 0.25", "kind: grasp_slip, probability: 1.5",
     "faults[0].probability", "out of range"),
    ("kind: grasp_slip,", "kind: gremlins,", "faults[0].kind", "unknown value 'gremlins'"),
    ('after: "INSERT:leg_1", ', "", "faults[1]", "exactly one of 'at_s'"),
    ("attempts: 2", "attempts: 2, force_n: 3", "faults[2].force_n", "unknown key 'force_n'"),
    ("attempts: 2", "attempts: 2, shift_mm: 0", "faults[2].shift_mm", "out of range"),
    ("task: task.yaml", "task: nope.yaml", "task", "file not found: 'nope.yaml'"),
    ("trials: 5", "trials: 5\nperception: {enabled: true, unbook_after: 0}",
     "perception.unbook_after", "out of range"),
    ("trials: 5", "trials: 5\nperception: {enabled: false, unbook_after: 2}",
     "perception.unbook_after", "needs perception enabled"),
])
def test_each_problem_names_its_yaml_path(tmp_path, old, new, path, fragment):
    assert old in GOOD
    f = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ConfigError) as e:
        load_suite(f, PARTS)
    hits = [i for i in e.value.issues if i.path == path and fragment in i.message]
    assert hits, [str(i) for i in e.value.issues]
    assert hits[0].line is not None and hits[0].file == str(f)


def test_all_problems_are_reported_together(tmp_path):
    text = GOOD.replace("trials: 5", "trials: -1").replace("seed: 100", "seed: x")
    with pytest.raises(ConfigError) as e:
        load_suite(write(tmp_path, text), PARTS)
    assert {i.path for i in e.value.issues} >= {"trials", "seed"}


def test_per_part_runs_the_trials_for_each_part_alone(tmp_path):
    s = load_suite(write(tmp_path, GOOD.replace("parts: [leg_1, foot_1]",
                                                "parts: [leg_1, foot_1]\nper_part: true")), PARTS)
    assert s.total_trials == 10
    assert s.trial_parts(0) == ("leg_1",) and s.trial_parts(9) == ("foot_1",)
    assert s.trial_seed(9) == 109
