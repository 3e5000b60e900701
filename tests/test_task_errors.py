"""Every kind of task-file mistake yields a clear issue with its file, YAML path and line.

The bad-input fixtures live in ``tests/data/tasks/``; each test finds the expected line by
searching the fixture for the offending text, so editing a fixture's comments cannot break it.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from arch_bt.errors import ConfigError, ConfigIssue
from arch_bt.tasks import load_task

DATA = Path(__file__).parent / "data" / "tasks"
WORKCELL = Path(__file__).parents[1] / "tasks" / "workcells" / "panda_table.yaml"


def line_of(file: Path, needle: str) -> int:
    """1-based line of the first line of ``file`` that contains ``needle``."""
    for i, text in enumerate(file.read_text().splitlines(), start=1):
        if needle in text:
            return i
    raise AssertionError(f"{needle!r} not in {file}")


def issues_of(file: Path) -> list[ConfigIssue]:
    with pytest.raises(ConfigError) as exc:
        load_task(file)
    # the message lists every issue, one per line
    for issue in exc.value.issues:
        assert str(issue) in str(exc.value)
    return exc.value.issues


def the_issue(issues: list[ConfigIssue], yaml_path: str) -> ConfigIssue:
    found = [i for i in issues if i.path == yaml_path]
    assert len(found) == 1, f"expected one issue at {yaml_path!r}, got: {[str(i) for i in issues]}"
    return found[0]


# fixture, YAML path, text on the expected line, fragments the message must contain
CASES = [
    ("unknown_keys.yaml", "colour", "colour: red",
     ["unknown key 'colour'", "expected one of:", "shortest_path", "workcell"]),
    ("unknown_keys.yaml", "parts.leg_1.weight", "weight: 0.2",
     ["unknown key 'weight'", "expected one of:", "requires", "tolerances"]),
    ("unknown_keys.yaml", "parts.leg_1.goal.offset", "offset: 0.01",
     ["unknown key 'offset'", "depth, receptacle, site, yaw_deg"]),
    ("unknown_keys.yaml", "parts.leg_1.tolerances.twist", "twist: 1.0",
     ["unknown key 'twist'", "angle_deg, depth, lateral"]),
    ("missing_keys.yaml", "", "schema: arch-bt/task/1", ["missing required key 'name'"]),
    ("missing_keys.yaml", "parts.leg_1.goal", "goal: {receptacle: base, depth: 0.02}",
     ["missing required key 'site'"]),
    ("missing_keys.yaml", "parts.leg_2", "  leg_2:", ["missing required key 'spawn'"]),
    ("bad_cad.yaml", "parts.seat.cad.kind", "kind: stool_seat", ["stool_seat", "stool_leg"]),
    ("bad_cad.yaml", "parts.leg_2.cad.colour", "colour: red", ["colour"]),
    ("undefined_parts.yaml", "parts.foot_1.goal.receptacle", "receptacle: leg_9",
     ["undefined part 'leg_9'; defined parts: base, leg_1, foot_1"]),
    ("undefined_parts.yaml", "parts.foot_1.requires[1]", "requires: [leg_1, leg_7]",
     ["undefined part 'leg_7'; defined parts: base, leg_1, foot_1"]),
    ("cycles.yaml", "parts.leg_1.requires[0]", "requires: [foot_1]",
     ["dependency cycle: leg_1 -> foot_1 -> leg_1"]),
    ("cycles.yaml", "parts.leg_2.requires[0]", "requires: [leg_3]",
     ["dependency cycle: leg_2 -> leg_3 -> leg_4 -> leg_2"]),
    ("bad_site.yaml", "parts.leg_1.goal.site", "site: socket_7",
     ["'base' (stool_base) has no site 'socket_7'; its sites:", "socket_1", "socket_4"]),
    ("out_of_reach.yaml", "parts.leg_1.goal", "goal: {receptacle: base",
     ["goal out of reach", "from the robot's shoulder; its reach is 0.855 m"]),
    ("missing_mesh.yaml", "parts.bracket.cad.file", "file: meshes/no_such_bracket.obj",
     ["mesh file 'meshes/no_such_bracket.obj'",
      f"resolved: {(DATA / 'meshes' / 'no_such_bracket.obj').resolve()}"]),
    ("broken_workcell.yaml", "workcell", "workcell: broken_workcell/workcell.yaml",
     ["workcell file 'broken_workcell/workcell.yaml' is invalid (2 problems"]),
    ("many_errors.yaml", "parts.leg_1.cad.kind", "kind: stool_pole", ["stool_pole"]),
    ("many_errors.yaml", "parts.foot_1.spawn.orientations[1]", "[upright, flipped]",
     ["unknown orientation 'flipped'; expected one of: upright, side"]),
    ("many_errors.yaml", "parts.leg_2.goal.site", "site: socket_9", ["no site 'socket_9'"]),
    ("many_errors.yaml", "parts.leg_2.requires[0]", "requires: [leg_8]",
     ["undefined part 'leg_8'"]),
    ("many_errors.yaml", "shortest_path.upright[1]", "[GRASP, WIGGLE, INSERT]",
     ["unknown primitive 'WIGGLE'; expected one of: GRASP, PLACE, MOVE, INSERT, REORIENT"]),
]


@pytest.mark.parametrize(("fixture", "yaml_path", "on_line", "fragments"), CASES,
                         ids=[f"{c[0][:-5]}:{c[1] or '<doc>'}" for c in CASES])
def test_issue_names_file_path_line_and_reason(fixture, yaml_path, on_line, fragments):
    file = DATA / fixture
    issue = the_issue(issues_of(file), yaml_path)
    assert issue.file == str(file)
    assert issue.line == line_of(file, on_line)
    for fragment in fragments:
        assert fragment in issue.message


def test_malformed_yaml_reports_the_line():
    file = DATA / "malformed.yaml"
    (issue,) = issues_of(file)
    assert issue.file == str(file) and issue.path == ""
    assert issue.line == line_of(file, "spawn: {orientations")  # where the parser notices it
    assert issue.message.startswith("invalid YAML:")


def test_out_of_reach_gives_the_distance():
    issue = the_issue(issues_of(DATA / "out_of_reach.yaml"), "parts.leg_1.goal")
    m = re.search(r"is (\d+\.\d+) m from the robot's shoulder", issue.message)
    assert m, issue.message
    assert 1.3 < float(m.group(1)) < 1.9  # the base is 1.6 m out, the shoulder 0.333 m up


@pytest.mark.parametrize(("fixture", "count"), [
    ("undefined_parts.yaml", 2), ("cycles.yaml", 2), ("bad_site.yaml", 1),
    ("out_of_reach.yaml", 1), ("missing_mesh.yaml", 1),
])
def test_no_cascading_issues(fixture, count):
    assert len(issues_of(DATA / fixture)) == count


def test_workcell_issues_propagate_with_their_own_file_and_line():
    wfile = DATA / "broken_workcell" / "workcell.yaml"
    issues = [i for i in issues_of(DATA / "broken_workcell.yaml") if i.file == str(wfile)]
    assert len(issues) == 2
    lighting = the_issue(issues, "lighting")
    assert lighting.line == line_of(wfile, "lighting: dim")
    assert "unknown key 'lighting'" in lighting.message
    reach = the_issue(issues, "robot.reach")
    assert reach.line == line_of(wfile, "reach: -1.0")
    assert "out of range" in reach.message


def test_all_problems_of_one_file_are_reported_together():
    issues = issues_of(DATA / "many_errors.yaml")
    assert len(issues) == 5
    assert len({i.path for i in issues}) == 5
    # leg_1 is broken (unknown CAD kind) but defined: foot_1 may sit on it
    assert not any("undefined part 'leg_1'" in i.message for i in issues)


# --- smaller rules, written inline ---------------------------------------------------------
HEAD = f"""schema: arch-bt/task/1
name: inline
workcell: {WORKCELL}
defaults:
  density: 1200
  friction: 0.8
  tolerances: {{depth: 0.003, lateral: 0.002, angle_deg: 3.0}}
  approach_height: 0.10
shortest_path:
  upright: [GRASP, INSERT]
parts:
  base:
    cad: {{kind: stool_base}}
    fixed: true
"""
LEG = """  leg_1:
    cad: {kind: stool_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_1, depth: 0.02}
"""


def inline_issues(tmp_path: Path, parts: str, head: str = HEAD) -> list[ConfigIssue]:
    file = tmp_path / "task.yaml"
    file.write_text(head + parts)
    return issues_of(file)


@pytest.mark.parametrize(("parts", "yaml_path", "fragment"), [
    ("  plate:\n    cad: {kind: stool_base}\n    fixed: true\n", "parts.plate",
     "only one fixed part may omit it (it takes the workcell's receptacle pose) and 'base'"),
    ("  plate:\n    cad: {kind: stool_base}\n    fixed: true\n    pose: shelf\n",
     "parts.plate.pose",
     "unknown workcell anchor 'shelf'; expected one of: receptacle, fixture"),
    ("  plate:\n    cad: {kind: stool_base}\n    fixed: true\n    pose: {xyz: [0.4, 0]}\n",
     "parts.plate.pose.xyz", "expected a list of 3 numbers"),
    ("  plate:\n    cad: {kind: stool_base}\n    fixed: true\n    goal: {}\n", "parts.plate.goal",
     "a fixed part is placed before the task starts and takes no 'goal'"),
    (LEG + "    pose: {xyz: [0.4, 0, 0]}\n", "parts.leg_1.pose", "only fixed parts take a 'pose'"),
    (LEG.replace("0.02", "deep"), "parts.leg_1.goal.depth",
     "expected a number, got 'deep'"),
    (LEG.replace("0.02", "-0.01"), "parts.leg_1.goal.depth", "out of range"),
    (LEG + "    requires: [base]\n", "parts.leg_1.requires[0]",
     "part 'base' is fixed (in place before the task starts); it cannot be a prerequisite"),
    (LEG + "  leg_2:\n    cad: {kind: stool_leg}\n    spawn: {orientations: [upright]}\n"
           "    goal: {receptacle: base, site: socket_2, depth: 0.02}\n"
           "    requires: [leg_1, leg_1]\n",
     "parts.leg_2.requires[1]", "part 'leg_1' listed twice"),
    (LEG.replace("[upright]", "[upright, side]"), "shortest_path",
     "missing shortest path for spawn orientation 'side' (used by leg_1)"),
    (LEG.replace("[upright]", "[side]"), "parts.leg_1.spawn.orientations[0]",
     "orientation 'side' needs the re-orientation fixture"),
    (LEG.replace("[upright]", "[]"), "parts.leg_1.spawn.orientations",
     "expected at least one of: upright, side"),
    (LEG.replace("receptacle: base", "receptacle: leg_1"), "parts.leg_1.goal.receptacle",
     "dependency cycle: leg_1 -> leg_1"),
    (LEG + "    density: 0\n", "parts.leg_1.density", "out of range"),
    (LEG + "  7:\n    cad: {kind: stool_leg}\n", "parts.7", "part names must be non-empty strings"),
])
def test_inline_rule(tmp_path, parts, yaml_path, fragment):
    issues = inline_issues(tmp_path, parts)
    issue = the_issue(issues, yaml_path)
    assert fragment in issue.message
    assert issue.line is not None


def test_side_needs_shortest_path_and_fixture_both_reported(tmp_path):
    issues = inline_issues(tmp_path, LEG.replace("[upright]", "[upright, side]"))
    paths = {i.path for i in issues}
    assert paths == {"shortest_path", "parts.leg_1.spawn.orientations[1]"}


def test_missing_workcell_file(tmp_path):
    head = HEAD.replace(str(WORKCELL), "cells/nowhere.yaml")
    issue = the_issue(inline_issues(tmp_path, LEG, head), "workcell")
    assert "workcell file 'cells/nowhere.yaml' not found" in issue.message
    assert str((tmp_path / "cells" / "nowhere.yaml").resolve()) in issue.message
    assert issue.line == 3


def test_missing_task_file(tmp_path):
    (issue,) = issues_of(tmp_path / "nope.yaml")
    assert issue.message == "file not found"


def test_wrong_schema(tmp_path):
    issue = the_issue(inline_issues(tmp_path, LEG, HEAD.replace("task/1", "task/2")), "schema")
    assert "unsupported schema 'arch-bt/task/2'; expected 'arch-bt/task/1'" in issue.message
