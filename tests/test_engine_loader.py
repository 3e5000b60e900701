"""The tree loader is strict: every kind of mistake is reported with file, line and YAML path,
and all of them are collected before anything runs."""

from __future__ import annotations

import json
import textwrap

import pytest

from arch_bt.engine import TREE_SCHEMA, default_node_registry
from arch_bt.errors import ConfigError
from tests.conftest import REPO
from tests.test_engine_fakes import fake_engine, write_tree

HEAD = f"schema: {TREE_SCHEMA}\ntask: {REPO}/tasks/beam.yaml\n"


def load(tmp_path, body: str, name: str = "tree.yaml"):
    eng, _ = fake_engine()
    return eng.load(write_tree(tmp_path, HEAD + textwrap.dedent(body), name))


def issues_of(tmp_path, body: str):
    with pytest.raises(ConfigError) as e:
        load(tmp_path, body)
    return e.value.issues


CASES = {
    "node is not a single-key mapping": (
        """
        root:
          sequence: {memory: true, children: [{primitive: {skill: COUNT}}]}
          selector: {memory: true, children: [{primitive: {skill: COUNT}}]}
        """, "root", "exactly one key"),
    "unknown node type": (
        """
        root:
          sequense: {memory: true, children: []}
        """, "root.sequense", "unknown node type 'sequense'"),
    "unknown field": (
        """
        root:
          retry: {attempts: 2, tries: 3, child: {primitive: {skill: COUNT}}}
        """, "root.retry.tries", "unknown key 'tries'"),
    "missing memory on a composite": (
        """
        root:
          sequence:
            children: [{primitive: {skill: COUNT}}]
        """, "root.sequence", "missing required key 'memory'"),
    "wrong type": (
        """
        root:
          retry: {attempts: three, child: {primitive: {skill: COUNT}}}
        """, "root.retry.attempts", "expected an integer"),
    "out of range": (
        """
        root:
          retry: {attempts: 0, child: {primitive: {skill: COUNT}}}
        """, "root.retry.attempts", "out of range"),
    "empty children": (
        """
        root:
          sequence: {memory: true, children: []}
        """, "root.sequence.children", "non-empty list of nodes"),
    "unknown skill": (
        """
        root:
          primitive: {skill: GRSP}
        """, "root.primitive.skill", "unknown skill 'GRSP'; registered: COUNT, GRASP"),
    "unknown skill parameter": (
        """
        root:
          primitive: {skill: COUNT, params: {steps: 3}}
        """, "root.primitive.params.steps", "COUNT has no parameter 'steps'"),
    "missing skill parameter": (
        """
        root:
          primitive: {skill: GRASP}
        """, "root.primitive.params", "GRASP needs parameter 'part'"),
    "literal of the wrong type": (
        """
        root:
          primitive: {skill: COUNT, params: {n: fast}}
        """, "root.primitive.params.n", "COUNT.n expects int"),
    "reference to an unbound variable": (
        """
        root:
          primitive: {skill: GRASP, params: {part: "{part}"}}
        """, "root.primitive.params.part", "unknown reference root 'part'"),
    "reference to an unknown attribute": (
        """
        root:
          for_each:
            child: {primitive: {skill: GRASP, params: {part: "{part.colour}"}}}
        """, "root.for_each.child.primitive.params.part", "unknown attribute 'colour'"),
    "reference of the wrong type": (
        """
        root:
          for_each:
            child: {primitive: {skill: GRASP, params: {part: "{part.goal_pose}"}}}
        """, "root.for_each.child.primitive.params.part", "yields Pose; GRASP.part expects str"),
    "malformed reference": (
        """
        root:
          for_each:
            child: {primitive: {skill: GRASP, params: {part: "part {part}"}}}
        """, "root.for_each.child.primitive.params.part", "is not a reference"),
    "unknown condition": (
        """
        root:
          condition: {check: insrted, params: {part: leg_1}}
        """, "root.condition.check", "unknown condition 'insrted'"),
    "condition argument missing": (
        """
        root:
          condition: {check: inserted}
        """, "root.condition.params", "condition inserted needs argument 'part'"),
    "part not in the task": (
        """
        root:
          condition: {check: inserted, params: {part: leg_9}}
        """, "root.condition.params.part", "'leg_9' is not a movable part of task 'beam'"),
    "for_each over an unknown part": (
        """
        root:
          for_each:
            over: [leg_1, wheel]
            child: {primitive: {skill: GRASP, params: {part: "{part}"}}}
        """, "root.for_each.over[1]", "'wheel' is not a movable part"),
    "arbiter until is not a condition": (
        """
        root:
          arbiter:
            until: {primitive: {skill: COUNT}}
            options: [{primitive: {skill: COUNT}}]
        """, "root.arbiter.until", "until must be a condition node"),
    "arbiter argument domain": (
        """
        root:
          arbiter:
            args: {part: every_part}
            options: [{primitive: {skill: GRASP, params: {part: "{part}"}}}]
        """, "root.arbiter.args.part", "unknown domain 'every_part'"),
    "enum value": (
        """
        root:
          parallel: {policy: most, children: [{primitive: {skill: COUNT}}]}
        """, "root.parallel.policy", "unknown value 'most'"),
    "missing subtree file": (
        """
        root:
          subtree: {file: nowhere.yaml}
        """, "root.subtree.file", "subtree file not found"),
}


@pytest.mark.parametrize("body,path,message", list(CASES.values()), ids=list(CASES))
def test_each_error_kind_names_file_line_and_path(tmp_path, body, path, message):
    issues = issues_of(tmp_path, body)
    hit = [i for i in issues if i.path == path and message in i.message]
    assert hit, "\n".join(str(i) for i in issues)
    assert hit[0].file.endswith("tree.yaml") and hit[0].line is not None and hit[0].line > 2


def test_every_problem_is_collected_before_anything_runs(tmp_path):
    issues = issues_of(tmp_path, """
        root:
          sequence:
            memory: yes please
            children:
              - primitive: {skill: GRSP}
              - retry: {attempts: 0, child: {primitive: {skill: COUNT, params: {m: 1}}}}
              - condition: {check: inserted, params: {part: leg_9}}
              - bogus: {}
        """)
    paths = {i.path for i in issues}
    assert {"root.sequence.memory", "root.sequence.children[0].primitive.skill",
            "root.sequence.children[1].retry.attempts",
            "root.sequence.children[1].retry.child.primitive.params.m",
            "root.sequence.children[2].condition.params.part",
            "root.sequence.children[3].bogus"} <= paths
    lines = [i.line for i in sorted(issues, key=lambda i: i.line)]
    assert lines == sorted(lines) and len(set(lines)) >= 5


def test_schema_and_yaml_errors(tmp_path):
    eng, _ = fake_engine()
    p = write_tree(tmp_path, "schema: arch-bt/tree/0\nroot: {primitive: {skill: COUNT}}\n")
    with pytest.raises(ConfigError, match="unknown schema 'arch-bt/tree/0'"):
        eng.load(p)
    p = write_tree(tmp_path, f"schema: {TREE_SCHEMA}\nroot: {{primitive: {{skill: COUNT}}\n")
    with pytest.raises(ConfigError, match=r"tree.yaml:\d+.*invalid YAML"):
        eng.load(p)
    p = write_tree(tmp_path, f"schema: {TREE_SCHEMA}\nroot: {{}}\nroot: {{}}\n")
    with pytest.raises(ConfigError, match="duplicate key 'root'"):
        eng.load(p)


def test_subtree_errors_carry_the_subtree_file_and_cycles_are_caught(tmp_path):
    write_tree(tmp_path, f"schema: {TREE_SCHEMA}\nroot:\n  primitive: {{skill: NOPE}}\n",
               "sub.yaml")
    issues = issues_of(tmp_path, "root:\n  subtree: {file: sub.yaml}\n")
    assert issues[0].file.endswith("sub.yaml") and issues[0].line == 3
    write_tree(tmp_path, f"schema: {TREE_SCHEMA}\nroot:\n  subtree: {{file: b.yaml}}\n", "a.yaml")
    write_tree(tmp_path, f"schema: {TREE_SCHEMA}\nroot:\n  subtree: {{file: a.yaml}}\n", "b.yaml")
    issues = issues_of(tmp_path, "root:\n  subtree: {file: a.yaml}\n")
    assert any("include cycle: tree.yaml -> a.yaml -> b.yaml -> a.yaml" in i.message
               for i in issues)


def test_a_good_tree_loads_with_includes_inlined_and_literals_typed(tmp_path):
    write_tree(tmp_path, f"schema: {TREE_SCHEMA}\nroot:\n  primitive: {{skill: COUNT, "
                         f"params: {{n: 2}}}}\n", "sub.yaml")
    tree = load(tmp_path, """
        name: ok
        root:
          sequence:
            memory: true
            children:
              - subtree: {file: sub.yaml, name: counted}
              - for_each:
                  child:
                    fallback:
                      name: "place {part}"
                      memory: false
                      children:
                        - condition: {check: inserted, params: {part: "{part}"}}
                        - primitive: {skill: GRASP, params: {part: "{part}"}}
        """)
    assert tree.name == "ok" and tree.task.name == "beam" and len(tree.includes) == 1
    kinds = [n.type for n in tree.root.walk()]
    assert kinds == ["sequence", "primitive", "for_each", "selector", "condition", "primitive"]
    assert tree.root.children("children")[0].name == "counted"


def test_json_schema_is_generated_from_the_registry():
    schema = default_node_registry().json_schema()
    json.dumps(schema)  # serialisable
    variants = {next(iter(v["properties"])) for v in schema["$defs"]["node"]["oneOf"]}
    assert {"sequence", "selector", "fallback", "parallel", "retry", "timeout", "repeat",
            "inverter", "primitive", "condition", "subtree", "for_each", "arbiter"} <= variants
    seq = schema["$defs"]["node_sequence"]
    assert "memory" in seq["required"] and seq["additionalProperties"] is False
    assert schema["$defs"]["node_retry"]["properties"]["attempts"]["minimum"] == 1


def test_the_engine_core_imports_no_simulator_learning_or_planning_library():
    import subprocess
    import sys

    code = ("import sys, arch_bt.engine, arch_bt.engine.report, arch_bt.cli, arch_bt.suite.report, "
            "arch_bt.demo.schema, arch_bt.demo.recorder, arch_bt.demo.hdf5; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('pybullet', 'torch', 'ompl', 'fcl', 'skills', 'arch_dit', 'h5py', 'diffusers')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=REPO)
    assert out.stdout.strip() == "[]"
