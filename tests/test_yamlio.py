"""Line-aware strict YAML reading."""

import pytest

from arch_bt.errors import ConfigError
from arch_bt.yamlio import Issues, Section, load_yaml


def test_lines_are_recorded_for_keys_and_items(tmp_path):
    f = tmp_path / "a.yaml"
    f.write_text("a:\n  b: 1\n  c:\n    - x\n    - y\n")
    doc = load_yaml(f)
    assert doc.line(("a", "b")) == 2
    assert doc.line(("a", "c", 1)) == 5
    assert doc.line(("a", "missing")) == 1  # nearest ancestor


def test_syntax_error_reports_line(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("a: 1\nb: [1, 2\nc: 3\n")
    with pytest.raises(ConfigError) as e:
        load_yaml(f)
    (issue,) = e.value.issues
    assert issue.file == str(f) and issue.line is not None and "invalid YAML" in issue.message


def test_duplicate_keys_are_an_error_not_a_silent_override(tmp_path):
    f = tmp_path / "dup.yaml"
    f.write_text("a: 1\na: 2\n")
    with pytest.raises(ConfigError, match=r"dup.yaml:2.*duplicate key 'a'"):
        load_yaml(f)


def test_section_collects_every_problem(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("n: -1\nv: [1, 2]\nflag: yes-please\nextra: 0\n")
    doc, issues = load_yaml(f), Issues()
    s = Section.root(doc, issues)
    s.check_keys(required=["n", "v", "flag", "name"])
    assert s.number("n", lo=0) is None
    assert s.vector("v", 3) is None
    assert s.boolean("flag") is None
    msgs = [i.message for i in issues.items]
    assert any("unknown key 'extra'" in m for m in msgs)
    assert any("missing required key 'name'" in m for m in msgs)
    assert any("out of range" in m for m in msgs)
    assert any("list of 3 numbers" in m for m in msgs)
    assert any("true or false" in m for m in msgs)
    with pytest.raises(ConfigError):
        issues.raise_if_any()
