"""Frozen, validated description of a tree file: what the loader returns, what the builder reads.

A :class:`NodeSpec` knows where it came from (file, YAML path, line), so a run-time message can
point back at the line of the tree file that a node was written on.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True, eq=False)
class NodeSpec:
    type: str  # canonical node type (aliases resolved)
    name: str  # as written, or a default derived from the type; may contain {var} templates
    values: Mapping[str, Any]  # non-node fields, parsed and defaulted
    nodes: Mapping[str, "NodeSpec | tuple[NodeSpec, ...]"]  # node fields by field name
    file: str
    path: str
    line: int | None

    def child(self, field_name: str) -> "NodeSpec":
        n = self.nodes[field_name]
        assert isinstance(n, NodeSpec)
        return n

    def children(self, field_name: str) -> tuple["NodeSpec", ...]:
        n = self.nodes[field_name]
        assert isinstance(n, tuple)
        return n

    def maybe_child(self, field_name: str) -> "NodeSpec | None":
        n = self.nodes.get(field_name)
        return n if isinstance(n, NodeSpec) else None

    def walk(self) -> Iterator["NodeSpec"]:
        yield self
        for n in self.nodes.values():
            for c in (n,) if isinstance(n, NodeSpec) else n:
                yield from c.walk()

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}" if self.line else self.file


@dataclass(frozen=True)
class TreeDef:
    """A validated tree file (includes resolved and inlined)."""

    name: str
    description: str
    file: str
    root: NodeSpec
    task_file: str | None = None  # resolved path of the task the file names, if any
    includes: tuple[str, ...] = ()  # every subtree file that was inlined
    task: Any = field(default=None, compare=False, repr=False)  # the TaskSpec it was checked against

    def count(self) -> int:
        return sum(1 for _ in self.root.walk())
