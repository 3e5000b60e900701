"""``arch task show`` / ``arch task validate``: output, and exit code 2 without a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from arch_bt.cli import COMMANDS, main

ROOT = Path(__file__).parents[1]
STOOL = ROOT / "tasks" / "stool.yaml"
BAD = ROOT / "tests" / "data" / "tasks"


def test_show_prints_parts_levels_and_shortest_paths(capsys):
    assert main(["task", "show", str(STOOL)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    lines = out.splitlines()
    assert lines[0].startswith("task stool")
    base = next(line for line in lines if line.split()[:1] == ["base"])
    assert "stool_base" in base and "fixed @ workcell.receptacle" in base
    assert "(+0.5500, +0.1600, +0.0000)" in base
    foot = next(line for line in lines if line.split()[:1] == ["foot_3"])
    assert "stool_foot" in foot and "spawn upright" in foot and "leg_3.top depth" in foot
    assert "  0: leg_1, leg_2, leg_3, leg_4" in lines
    assert "  1: foot_1, foot_2, foot_3, foot_4" in lines
    assert "  leg_2 -> foot_2" in lines
    assert "  upright: GRASP INSERT  (2)" in lines


def test_show_fmb_lists_both_orientations(capsys):
    assert main(["task", "show", str(ROOT / "tasks" / "fmb.yaml")]) == 0
    out = capsys.readouterr().out
    assert "spawn upright/side" in out
    assert "board.hole_3prong depth" in out
    assert "  side: GRASP REORIENT INSERT  (3)" in out.splitlines()


def test_validate_ok(capsys):
    assert main(["task", "validate", str(STOOL)]) == 0
    assert "ok (task 'stool', 9 parts, 2 levels)" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["show", "validate"])
@pytest.mark.parametrize("fixture", ["many_errors.yaml", "malformed.yaml", "missing.yaml"])
def test_config_error_exits_2_with_the_message_on_stderr(capsys, command, fixture):
    assert main(["task", command, str(BAD / fixture)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "problem" in err and str(BAD / fixture) in err
    assert "Traceback" not in err


def test_many_errors_are_all_printed(capsys):
    main(["task", "validate", str(BAD / "many_errors.yaml")])
    err = capsys.readouterr().err
    assert err.startswith("5 problems in configuration:")
    assert "undefined part 'leg_8'" in err and "unknown primitive 'WIGGLE'" in err


def test_bad_command_line_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["task", "frobnicate", str(STOOL)])
    assert exc.value.code == 2


def test_task_commands_are_registered_in_the_table():
    assert {"show", "validate"} <= set(COMMANDS["task"][1])
