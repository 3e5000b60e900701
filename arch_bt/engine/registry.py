"""The node registry: which node types a tree file may use, their fields, and how each is built.

Every node type declares its fields statically (BehaviorTree.CPP's ports): the loader parses a
node by these declarations, and :meth:`NodeRegistry.json_schema` exports the same declarations as
a JSON Schema, so the schema and the loader can never disagree. Registration is explicit; a
duplicate type or alias fails loudly; an unknown type lists the known ones.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from arch_bt.errors import ArchError

TREE_SCHEMA = "arch-bt/tree/1"

#: field kinds understood by the loader and the schema exporter
FIELD_KINDS = ("string", "bool", "int", "number", "enum", "params", "node", "nodes", "over",
               "args", "limits")


class NodeRegistryError(ArchError):
    """Unknown or duplicate node type."""


@dataclass(frozen=True)
class FieldSpec:
    """One field of a node type, e.g. ``memory`` of ``sequence``."""

    name: str
    kind: str  # one of FIELD_KINDS
    doc: str
    required: bool = False
    default: Any = None
    choices: tuple[str, ...] = ()  # for kind "enum"
    lo: float | None = None  # for "int"/"number"
    hi: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in FIELD_KINDS:
            raise NodeRegistryError(f"field {self.name!r}: unknown kind {self.kind!r}")


@dataclass(frozen=True)
class NodeType:
    """A node type: its YAML key, what it means, its fields and its builder.

    ``build(spec, builder)`` returns the py_trees behaviour; it is given the
    :class:`~arch_bt.engine.build.TreeBuilder` so composites can build their children."""

    name: str
    doc: str
    fields: tuple[FieldSpec, ...]
    build: Callable[[Any, Any], Any] = field(repr=False, compare=False)
    aliases: tuple[str, ...] = ()

    def field(self, name: str) -> FieldSpec:
        for f in self.fields:
            if f.name == name:
                return f
        raise NodeRegistryError(f"node type {self.name!r} has no field {name!r}")

    @property
    def child_fields(self) -> tuple[FieldSpec, ...]:
        return tuple(f for f in self.fields if f.kind in ("node", "nodes"))


class NodeRegistry:
    def __init__(self) -> None:
        self._types: dict[str, NodeType] = {}
        self._aliases: dict[str, str] = {}

    def register(self, node_type: NodeType) -> NodeType:
        for key in (node_type.name, *node_type.aliases):
            if key in self._types or key in self._aliases:
                raise NodeRegistryError(f"node type {key!r} is already registered")
        self._types[node_type.name] = node_type
        for a in node_type.aliases:
            self._aliases[a] = node_type.name
        return node_type

    def canonical(self, key: str) -> str | None:
        if key in self._types:
            return key
        return self._aliases.get(key)

    def get(self, key: str) -> NodeType:
        name = self.canonical(key)
        if name is None:
            raise NodeRegistryError(f"unknown node type {key!r}; expected one of: "
                                    f"{', '.join(self.keys())}")
        return self._types[name]

    def keys(self) -> list[str]:
        """Every accepted YAML key (names and aliases), sorted."""
        return sorted([*self._types, *self._aliases])

    def __iter__(self) -> Iterator[NodeType]:
        return iter(self._types.values())

    # --- JSON Schema ----------------------------------------------------------------------------
    def json_schema(self) -> dict[str, Any]:
        """JSON Schema (draft 2020-12) of a tree file, generated from the registered fields."""
        node_variants = []
        defs: dict[str, Any] = {}
        for nt in self:
            body = {
                "type": "object",
                "description": nt.doc,
                "properties": {f.name: _field_schema(f) for f in nt.fields},
                "required": [f.name for f in nt.fields if f.required],
                "additionalProperties": False,
            }
            defs[f"node_{nt.name}"] = body
            for key in (nt.name, *nt.aliases):
                node_variants.append({
                    "type": "object",
                    "properties": {key: {"$ref": f"#/$defs/node_{nt.name}"}},
                    "required": [key],
                    "additionalProperties": False,
                })
        defs["node"] = {"oneOf": node_variants,
                        "description": "a node: a mapping with exactly one key, its type"}
        defs["param_value"] = {
            "description": "a literal, or a reference '{var}' / '{var.attr}' resolved when the "
                           "primitive starts",
        }
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": "https://arch-bt.invalid/schemas/tree-1.json",
            "title": "ARCH-BT behaviour tree file",
            "type": "object",
            "properties": {
                "schema": {"const": TREE_SCHEMA},
                "name": {"type": "string"},
                "description": {"type": "string"},
                "task": {"type": "string", "description": "task file, relative to this file"},
                "root": {"$ref": "#/$defs/node"},
            },
            "required": ["schema", "root"],
            "additionalProperties": False,
            "$defs": defs,
        }


def _field_schema(f: FieldSpec) -> dict[str, Any]:
    s: dict[str, Any]
    if f.kind == "string":
        s = {"type": "string"}
    elif f.kind == "bool":
        s = {"type": "boolean"}
    elif f.kind in ("int", "number"):
        s = {"type": "integer" if f.kind == "int" else "number"}
        if f.lo is not None:
            s["minimum"] = f.lo
        if f.hi is not None:
            s["maximum"] = f.hi
    elif f.kind == "enum":
        s = {"enum": list(f.choices)}
    elif f.kind == "params":
        s = {"type": "object", "additionalProperties": {"$ref": "#/$defs/param_value"}}
    elif f.kind == "node":
        s = {"$ref": "#/$defs/node"}
    elif f.kind == "nodes":
        s = {"type": "array", "items": {"$ref": "#/$defs/node"}, "minItems": 1}
    elif f.kind == "over":
        s = {"oneOf": [{"enum": ["movable_parts"]},
                       {"type": "array", "items": {"type": "string"}, "minItems": 1}]}
    else:  # args
        s = {"type": "object", "additionalProperties": {"enum": list(ARG_DOMAINS)}}
    s["description"] = f.doc
    if f.default is not None:
        s["default"] = f.default
    return s


#: domains an arbiter argument may range over (all are part names of the task)
ARG_DOMAINS = ("movable_parts", "pending_parts", "ready_parts")
