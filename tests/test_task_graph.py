"""Dependency graph helpers: levels keep declaration order, cycles read like the file."""

from __future__ import annotations

import pytest

from arch_bt.tasks.graph import find_cycles, topological_levels


@pytest.mark.parametrize(("nodes", "edges", "levels"), [
    (["a"], [], [["a"]]),
    (["l1", "l2", "f1", "f2"], [("l1", "f1"), ("l2", "f2")], [["l1", "l2"], ["f1", "f2"]]),
    (["f2", "f1", "l1", "l2"], [("l1", "f1"), ("l2", "f2")], [["l1", "l2"], ["f2", "f1"]]),
    (["a", "b", "c"], [("a", "c"), ("b", "c"), ("a", "b")], [["a"], ["b"], ["c"]]),
])
def test_levels(nodes, edges, levels):
    assert topological_levels(nodes, edges) == levels
    assert find_cycles(nodes, edges) == []


def test_levels_refuse_a_cycle():
    with pytest.raises(ValueError, match="cycle"):
        topological_levels(["a", "b"], [("a", "b"), ("b", "a")])


@pytest.mark.parametrize(("nodes", "edges", "cycles"), [
    (["a"], [("a", "a")], [["a", "a"]]),
    # edges are (before, after); a cycle reads in the "needs" direction from the first node
    (["a", "b"], [("b", "a"), ("a", "b")], [["a", "b", "a"]]),
    (["a", "b", "c"], [("b", "a"), ("c", "b"), ("a", "c")], [["a", "b", "c", "a"]]),
    (["x", "a", "b", "c", "d"], [("b", "a"), ("a", "b"), ("d", "c"), ("c", "d"), ("a", "x")],
     [["a", "b", "a"], ["c", "d", "c"]]),
    # a chord inside the component: the shortest way back is reported
    (["a", "b", "c"], [("b", "a"), ("c", "b"), ("a", "c"), ("a", "b")], [["a", "b", "a"]]),
])
def test_cycles(nodes, edges, cycles):
    assert find_cycles(nodes, edges) == cycles
