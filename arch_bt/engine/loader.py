"""Strict tree-file loader (schema ``arch-bt/tree/1``): YAML -> :class:`TreeDef`, or one
:class:`~arch_bt.errors.ConfigError` listing *every* problem (file, line, YAML path).

A node is a mapping with exactly one key, its type; the value holds the type's fields::

    sequence:
      memory: true
      children:
        - primitive: {skill: GRASP, params: {part: "{part}"}}

Checked before anything runs: node types and their fields (from the node registry), skill names
and their parameter names and literal types (from the skill registry), condition names and
arguments, part names against the task, references against the variables in scope, subtree
includes (missing files, include cycles; their own errors carry their own file name).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from types import MappingProxyType
from typing import Any

from arch_bt.engine.conditions import ConditionRegistry
from arch_bt.engine.refs import FIXED_ROOTS, Ref, looks_like_ref, parse_ref, ref_type
from arch_bt.engine.registry import TREE_SCHEMA, FieldSpec, NodeRegistry
from arch_bt.engine.spec import NodeSpec, TreeDef
from arch_bt.errors import ConfigError
from arch_bt.geometry import Pose
from arch_bt.skill import SkillRegistry
from arch_bt.yamlio import Issues, PathT, Section, YamlDoc, format_path, load_yaml

_MISSING = object()


@dataclasses.dataclass
class _Scope:
    variables: frozenset[str] = frozenset()
    in_arbiter: bool = False


class _Loader:
    def __init__(self, nodes: NodeRegistry, skills: SkillRegistry,
                 conditions: ConditionRegistry, task: Any | None):
        self.nodes, self.skills, self.conditions, self.task = nodes, skills, conditions, task
        self.issues = Issues()
        self.includes: list[str] = []
        self._stack: list[Path] = []

    # --- documents ------------------------------------------------------------------------------
    def load_file(self, path: Path, scope: _Scope, top: bool) -> tuple[Section, NodeSpec | None]:
        doc = load_yaml(path)  # missing file / bad YAML raise ConfigError immediately
        root = Section.root(doc, self.issues)
        root.check_keys(required=["schema", "root"], optional=["name", "description", "task"])
        schema = root.string("schema", None)
        if root.has("schema") and schema is not None and schema != TREE_SCHEMA:
            root.error("schema", f"unknown schema {schema!r}; expected {TREE_SCHEMA!r}")
        if "root" not in root.value:
            return root, None
        self._stack.append(path.resolve())
        try:
            spec = self.node(doc, ("root",), root.value["root"], scope, path.parent)
        finally:
            self._stack.pop()
        return root, spec

    # --- nodes ----------------------------------------------------------------------------------
    def node(self, doc: YamlDoc, path: PathT, value: Any, scope: _Scope,
             base: Path) -> NodeSpec | None:
        if not isinstance(value, dict) or len(value) != 1:
            got = (f"a mapping with {len(value)} keys ({', '.join(map(str, value))})"
                   if isinstance(value, dict) else type(value).__name__)
            self.issues.add(doc, path, f"expected a node: a mapping with exactly one key, the "
                                       f"node type ({', '.join(self.nodes.keys())}); got {got}")
            return None
        key, body = next(iter(value.items()))
        canonical = self.nodes.canonical(str(key))
        if canonical is None:
            self.issues.add(doc, path + (key,), f"unknown node type {key!r}; expected one of: "
                                                f"{', '.join(self.nodes.keys())}")
            return None
        nt = self.nodes.get(canonical)
        sec = Section(doc, self.issues, path + (key,), body)
        if not sec.ok:
            return None
        sec.check_keys(required=[f.name for f in nt.fields if f.required],
                       optional=[f.name for f in nt.fields if not f.required])
        values: dict[str, Any] = {}
        for f in nt.fields:
            if f.kind in ("node", "nodes"):
                continue
            values[f.name] = self.scalar_field(sec, f)
        if canonical == "subtree":
            return self.subtree(sec, values, scope, base)
        child_scope = self.child_scope(canonical, sec, values, scope)
        nodes: dict[str, NodeSpec | tuple[NodeSpec, ...]] = {}
        ok = True
        for f in nt.child_fields:
            if f.name not in sec.value:
                continue
            fscope = scope if f.name == "until" else child_scope
            raw = sec.value[f.name]
            if f.kind == "node":
                c = self.node(doc, sec.sub_path(f.name), raw, fscope, base)
                ok &= c is not None
                if c is not None:
                    nodes[f.name] = c
            else:
                if not isinstance(raw, list) or not raw:
                    sec.error(f.name, f"expected a non-empty list of nodes, got {raw!r}")
                    ok = False
                    continue
                kids = [self.node(doc, sec.sub_path(f.name, i), v, fscope, base)
                        for i, v in enumerate(raw)]
                ok &= all(k is not None for k in kids)
                nodes[f.name] = tuple(k for k in kids if k is not None)
        spec = NodeSpec(canonical, values.get("name") or "", MappingProxyType(values),
                        MappingProxyType(nodes), doc.file, format_path(sec.path),
                        doc.line(sec.path))
        self.check(spec, sec, scope, child_scope)
        if not spec.name:
            spec = dataclasses.replace(spec, name=default_name(spec))
        return spec if ok else None

    def scalar_field(self, sec: Section, f: FieldSpec) -> Any:
        default = f.default
        if f.name not in sec.value:
            return default
        if f.kind == "string":
            return sec.string(f.name, default)
        if f.kind == "bool":
            return sec.boolean(f.name, default)
        if f.kind in ("int", "number"):
            return sec.number(f.name, default, lo=f.lo, hi=f.hi, integer=f.kind == "int")
        if f.kind == "enum":
            return sec.string(f.name, default, choices=f.choices)
        if f.kind == "params":
            v = sec.value[f.name]
            if not isinstance(v, dict) or not all(isinstance(k, str) for k in v):
                sec.error(f.name, f"expected a mapping of parameter name -> value, got {v!r}")
                return MappingProxyType({})
            return MappingProxyType(dict(v))
        if f.kind == "over":
            v = sec.value[f.name]
            if v == "movable_parts":
                return v
            if isinstance(v, list) and v and all(isinstance(x, str) for x in v):
                return tuple(v)
            sec.error(f.name, f"expected 'movable_parts' or a list of part names, got {v!r}")
            return None
        if f.kind == "args":
            from arch_bt.engine.registry import ARG_DOMAINS

            v = sec.value[f.name]
            if not isinstance(v, dict):
                sec.error(f.name, f"expected a mapping of variable -> domain, got {v!r}")
                return MappingProxyType({})
            out = {}
            for k, d in v.items():
                if not isinstance(k, str) or not k.isidentifier():
                    sec.error((f.name, k), f"argument name {k!r} is not an identifier")
                elif k in FIXED_ROOTS:
                    sec.error((f.name, k), f"argument name {k!r} is reserved")
                elif d not in ARG_DOMAINS:
                    sec.error((f.name, k), f"unknown domain {d!r}; expected one of: "
                                           f"{', '.join(ARG_DOMAINS)}")
                else:
                    out[k] = d
            return MappingProxyType(out)
        if f.kind == "limits":
            v = sec.value[f.name]
            if not isinstance(v, dict) or not v:
                sec.error(f.name, f"expected a mapping of skill name -> count (an integer >= 1), "
                                  f"e.g. {{INSERT: 2}}, got {v!r}")
                return MappingProxyType({})
            out = {}
            for k, n in v.items():
                if not isinstance(k, str) or k not in self.skills:
                    sec.error((f.name, k), f"unknown skill {k!r}; registered: "
                                           f"{', '.join(self.skills.names()) or '(none)'}")
                elif isinstance(n, bool) or not isinstance(n, int) or n < 1:
                    sec.error((f.name, k), f"expected an integer >= 1, got {n!r}")
                else:
                    out[k] = n
            return MappingProxyType(out)
        raise AssertionError(f.kind)

    def child_scope(self, kind: str, sec: Section, values: dict, scope: _Scope) -> _Scope:
        if kind == "for_each":
            var = values.get("var") or "part"
            if not var.isidentifier() or var in FIXED_ROOTS:
                sec.error("var", f"variable name {var!r} must be an identifier and not "
                                 f"{', '.join(FIXED_ROOTS)}")
            return _Scope(scope.variables | {var}, scope.in_arbiter)
        if kind == "arbiter":
            return _Scope(scope.variables | frozenset(values.get("args") or {}), True)
        return scope

    def subtree(self, sec: Section, values: dict, scope: _Scope, base: Path) -> NodeSpec | None:
        rel = values.get("file")
        if not rel:
            return None
        path = (base / rel).resolve()
        if path in self._stack:
            chain = " -> ".join(p.name for p in [*self._stack, path])
            sec.error("file", f"include cycle: {chain}")
            return None
        if not path.is_file():
            sec.error("file", f"subtree file not found: {path}")
            return None
        self.includes.append(str(path))
        try:
            _, spec = self.load_file(path, scope, top=False)
        except ConfigError as e:  # unreadable / invalid YAML in the included file
            self.issues.extend(e.issues)
            return None
        if spec is None:
            return None
        if values.get("name"):
            spec = dataclasses.replace(spec, name=values["name"])
        return spec

    # --- semantic checks ------------------------------------------------------------------------
    def check(self, spec: NodeSpec, sec: Section, scope: _Scope, child_scope: _Scope) -> None:
        v = spec.values
        if spec.type == "primitive" and v.get("skill"):
            self.check_primitive(spec, sec, scope)
        elif spec.type == "condition" and v.get("check"):
            self.check_condition(sec, v["check"], v.get("params") or {}, scope)
        elif spec.type == "for_each":
            over = v.get("over")
            if self.task is None:
                sec.error(None, "for_each needs the task: name it in the tree file "
                                "(task: ../beam.yaml) or pass one")
            elif isinstance(over, tuple):
                for i, p in enumerate(over):
                    if p not in self.task.movable_parts:
                        sec.error(("over", i), f"{p!r} is not a movable part of task "
                                               f"{self.task.name!r}; expected one of: "
                                               f"{', '.join(self.task.movable_parts)}")
        elif spec.type == "arbiter":
            until = spec.maybe_child("until")
            if until is not None and until.type != "condition":
                sec.error("until", f"until must be a condition node, got {until.type!r}")
            if v.get("args") and self.task is None:
                sec.error("args", "arbiter arguments range over parts: the tree needs its task")

    def check_params_refs(self, sec: Section, params: dict, scope: _Scope) -> dict[str, Any]:
        """Reference check; returns name -> type the value has (None when unknown)."""
        out: dict[str, Any] = {}
        for k, val in params.items():
            where = ("params", k)
            ref = parse_ref(val)
            if ref is not None:
                t, err = ref_type(ref, set(scope.variables))
                if err:
                    sec.error(where, err)
                out[k] = t
            elif looks_like_ref(val):
                sec.error(where, f"{val!r} is not a reference: write '{{var}}' or '{{var.attr}}' "
                                 f"as the whole value")
                out[k] = None
            else:
                out[k] = type(val)
        return out

    def check_primitive(self, spec: NodeSpec, sec: Section, scope: _Scope) -> None:
        name = spec.values["skill"]
        params = dict(spec.values.get("params") or {})
        types_ = self.check_params_refs(sec, params, scope)
        if name not in self.skills:
            sec.error("skill", f"unknown skill {name!r}; registered: "
                               f"{', '.join(self.skills.names()) or '(none)'}")
            return
        cls = self.skills.get(name).Params
        fields = {f.name: f for f in dataclasses.fields(cls)}
        try:
            hints = typing.get_type_hints(cls)
        except Exception:  # unresolvable annotations: names are still checked
            hints = {}
        for k in params:
            if k not in fields:
                sec.error(("params", k), f"{name} has no parameter {k!r}; expected: "
                                         f"{', '.join(fields) or '(none)'}")
        for fname, f in fields.items():
            required = (f.default is dataclasses.MISSING
                        and f.default_factory is dataclasses.MISSING)  # type: ignore[misc]
            if required and fname not in params:
                sec.error("params", f"{name} needs parameter {fname!r}")
        for k, val in params.items():
            if k not in fields or k not in hints:
                continue
            hint = hints[k]
            if parse_ref(val) is not None:
                t = types_.get(k)
                if t is not None and _accepts_type(hint, t) is False:
                    sec.error(("params", k), f"{val} yields {t.__name__}; {name}.{k} expects "
                                             f"{_hint_name(hint)}")
                continue
            conv, ok = convert_literal(hint, val)
            if ok is False:
                sec.error(("params", k), f"{name}.{k} expects {_hint_name(hint)}, got {val!r}")

    def check_condition(self, sec: Section, name: str, params: dict, scope: _Scope) -> None:
        self.check_params_refs(sec, params, scope)
        if name not in self.conditions:
            sec.error("check", f"unknown condition {name!r}; expected one of: "
                               f"{', '.join(self.conditions.names())}")
            return
        ct = self.conditions.get(name)
        declared = {a.name: a for a in ct.args}
        for k in params:
            if k not in declared:
                sec.error(("params", k), f"condition {name} has no argument {k!r}; expected: "
                                         f"{', '.join(declared) or '(none)'}")
        for a in ct.args:
            if a.required and a.name not in params:
                sec.error("params", f"condition {name} needs argument {a.name!r}")
            val = params.get(a.name)
            if val is None or parse_ref(val) is not None:
                continue
            if a.kind == "part" and self.task is not None and val not in self.task.movable_parts:
                sec.error(("params", a.name), f"{val!r} is not a movable part of task "
                                              f"{self.task.name!r}")
            if a.kind == "number" and (isinstance(val, bool) or not isinstance(val, (int, float))):
                sec.error(("params", a.name), f"expected a number, got {val!r}")
            if a.kind in ("part", "body") and not isinstance(val, str):
                sec.error(("params", a.name), f"expected a name, got {val!r}")


def default_name(spec: NodeSpec) -> str:
    v = spec.values
    if spec.type == "primitive":
        args = ", ".join(str(val) if parse_ref(val) is not None else f"{k}={val}"
                         for k, val in (v.get("params") or {}).items())
        return f"{v.get('skill')}({args})"
    if spec.type == "condition":
        args = ", ".join(str(val) for val in (v.get("params") or {}).values())
        return f"{v.get('check')}?({args})" if args else f"{v.get('check')}?"
    return spec.type


# --- literal conversion (shared with the primitive leaf) ---------------------------------------
def _hint_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def _union_args(hint: Any) -> tuple[Any, ...] | None:
    origin = typing.get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        return typing.get_args(hint)
    return None


def _accepts_type(hint: Any, t: type) -> bool | None:
    args = _union_args(hint)
    if args is not None:
        res = [_accepts_type(a, t) for a in args]
        return True if any(r is True for r in res) else (None if None in res else False)
    if hint is Any:
        return True
    if isinstance(hint, type):
        if hint is float and t is int:
            return True
        return issubclass(t, hint)
    return None


def convert_literal(hint: Any, value: Any) -> tuple[Any, bool | None]:
    """(converted value, accepted?) for a YAML literal against a Params annotation; accepted is
    None when the annotation is too complex to judge (the skill's own check then decides)."""
    args = _union_args(hint)
    if args is not None:
        unknown = False
        for a in args:
            conv, ok = convert_literal(a, value)
            if ok:
                return conv, True
            unknown |= ok is None
        return value, None if unknown else False
    if hint is Any:
        return value, True
    if hint is type(None):
        return None, value is None
    if hint is Pose:
        if isinstance(value, Pose):
            return value, True
        if isinstance(value, dict) and set(value) <= {"xyz", "rpy_deg"} and "xyz" in value:
            try:
                import math

                rpy = [math.radians(float(x)) for x in value.get("rpy_deg", (0, 0, 0))]
                xyz = [float(x) for x in value["xyz"]]
                if len(xyz) != 3 or len(rpy) != 3:
                    return value, False
                return Pose.from_xyz_rpy(xyz, rpy), True
            except (TypeError, ValueError):
                return value, False
        return value, False
    if hint is bool:
        return value, isinstance(value, bool)
    if hint is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        return (float(value) if ok else value), ok
    if hint is int:
        return value, isinstance(value, int) and not isinstance(value, bool)
    if hint is str:
        return value, isinstance(value, str)
    origin = typing.get_origin(hint)
    if origin is tuple and isinstance(value, list):
        return tuple(value), None
    if isinstance(hint, type):
        return value, isinstance(value, hint)
    return value, None


def load_tree(path: str | Path, *, nodes: NodeRegistry, skills: SkillRegistry,
              conditions: ConditionRegistry, task: Any | None = None) -> TreeDef:
    """Read and check a tree file. ``task`` (a TaskSpec) overrides the file's ``task:``."""
    path = Path(path)
    loader = _Loader(nodes, skills, conditions, task)
    doc_probe = load_yaml(path)
    task_file = None
    if task is None and isinstance(doc_probe.data, dict) and isinstance(
            doc_probe.data.get("task"), str):
        from arch_bt.tasks import load_task

        task_file = str((path.parent / doc_probe.data["task"]).resolve())
        try:
            loader.task = load_task(task_file)
        except ConfigError as e:
            loader.issues.add(doc_probe, ("task",), f"task file {task_file} is invalid "
                                                     f"({len(e.issues)} problems)")
            loader.issues.extend(e.issues)
    root_sec, spec = loader.load_file(path, _Scope(), top=True)
    loader.issues.raise_if_any()
    assert spec is not None
    return TreeDef(
        name=root_sec.value.get("name") or path.stem,
        description=root_sec.value.get("description") or "",
        file=str(path), root=spec, task_file=task_file, includes=tuple(loader.includes),
        task=loader.task,
    )


__all__ = ["load_tree", "convert_literal", "default_name", "Ref"]
