"""Strict, line-aware YAML reading shared by every loader (task, workcell, tree, suite).

``load_yaml`` parses a file with ``yaml.safe_load`` semantics and also records the line of every
mapping key and sequence item, so an error can say *file:line [yaml.path]: what was expected*.
``Section`` wraps one mapping and converts its values strictly: unknown keys, missing keys, wrong
types and out-of-range numbers become :class:`~arch_bt.errors.ConfigIssue` entries in a shared
:class:`Issues` collector. Loaders keep going after an issue so that all problems are reported
together, then call :meth:`Issues.raise_if_any`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from arch_bt.errors import ConfigError, ConfigIssue

PathT = tuple[str | int, ...]


def format_path(path: PathT) -> str:
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


@dataclass
class YamlDoc:
    file: str
    data: Any
    lines: dict[PathT, int] = field(default_factory=dict)

    def line(self, path: PathT) -> int | None:
        """Line of ``path``, or of its nearest ancestor that has one."""
        p = tuple(path)
        while True:
            if p in self.lines:
                return self.lines[p]
            if not p:
                return None
            p = p[:-1]


def _record_lines(node: yaml.Node, path: PathT, lines: dict[PathT, int]) -> None:
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
            lines[path + (key,)] = k.start_mark.line + 1
            _record_lines(v, path + (key,), lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            lines[path + (i,)] = v.start_mark.line + 1
            _record_lines(v, path + (i,), lines)


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys instead of silently keeping the last."""

    def construct_mapping(self, node, deep=False):  # type: ignore[override]
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            seen[key] = True
        return super().construct_mapping(node, deep=deep)


def load_yaml(path: str | Path) -> YamlDoc:
    """Parse ``path``. A missing file or a syntax error raises ConfigError naming file and line."""
    path = Path(path)
    fname = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError([ConfigIssue(fname, "", None, "file not found")]) from None
    except OSError as e:
        raise ConfigError([ConfigIssue(fname, "", None, f"cannot read file: {e}")]) from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - SafeLoader subclass
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark is not None else None
        msg = f"invalid YAML: {e.problem or e}" + (f" ({e.context})" if e.context else "")
        raise ConfigError([ConfigIssue(fname, "", line, msg)]) from None
    except yaml.YAMLError as e:
        raise ConfigError([ConfigIssue(fname, "", None, f"invalid YAML: {e}")]) from None
    lines: dict[PathT, int] = {}
    if node is not None:
        _record_lines(node, (), lines)
    return YamlDoc(fname, data, lines)


class Issues:
    """Collects ConfigIssues across one or more documents."""

    def __init__(self) -> None:
        self.items: list[ConfigIssue] = []

    def add(self, doc: YamlDoc, path: PathT, message: str) -> None:
        self._append(ConfigIssue(doc.file, format_path(path), doc.line(path), message))

    def extend(self, issues: Iterable[ConfigIssue]) -> None:
        for i in issues:
            self._append(i)

    def _append(self, issue: ConfigIssue) -> None:
        if issue not in self.items:  # the same problem found by two checks is said once
            self.items.append(issue)

    def __bool__(self) -> bool:
        return bool(self.items)

    def raise_if_any(self) -> None:
        if self.items:
            raise ConfigError(self.items)


_MISSING = object()


def _typename(v: Any) -> str:
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(v), type(v).__name__
    )


class Section:
    """Strict view of one YAML mapping. Every accessor records an issue instead of raising."""

    def __init__(self, doc: YamlDoc, issues: Issues, path: PathT, value: Any):
        self.doc, self.issues, self.path = doc, issues, tuple(path)
        self.ok = isinstance(value, dict)
        if value is None:
            value = {}
            self.ok = True
        if not self.ok:
            issues.add(doc, self.path, f"expected a mapping, got {_typename(value)}")
            value = {}
        self.value: dict[str, Any] = value

    @classmethod
    def root(cls, doc: YamlDoc, issues: Issues) -> "Section":
        return cls(doc, issues, (), doc.data)

    # --- structure -------------------------------------------------------------------------
    def error(self, key: "str | int | tuple | None", message: str) -> None:
        if key is None:
            sub: PathT = ()
        elif isinstance(key, tuple):
            sub = key
        else:
            sub = (key,)
        self.issues.add(self.doc, self.path + sub, message)

    def check_keys(self, required: Iterable[str] = (), optional: Iterable[str] = ()) -> None:
        required, optional = list(required), list(optional)
        allowed = set(required) | set(optional)
        for k in self.value:
            if k not in allowed:
                self.error(k, f"unknown key {k!r}; expected one of: {', '.join(sorted(allowed))}")
        for k in required:
            if k not in self.value:
                self.error(None, f"missing required key {k!r}")

    def has(self, key: str) -> bool:
        return key in self.value

    def section(self, key: str, required: bool = True) -> "Section | None":
        if key not in self.value:
            if required:
                self.error(None, f"missing required key {key!r}")
            return None
        return Section(self.doc, self.issues, self.path + (key,), self.value[key])

    def items(self) -> Iterator[tuple[str, Any]]:
        return iter(self.value.items())

    def sections(self) -> Iterator[tuple[str, "Section"]]:
        """For a mapping of name -> mapping (e.g. ``parts``)."""
        for k, v in self.value.items():
            yield str(k), Section(self.doc, self.issues, self.path + (k,), v)

    # --- scalars ---------------------------------------------------------------------------
    def _get(self, key: str, default: Any) -> Any:
        if key in self.value:
            return self.value[key]
        if default is _MISSING:
            self.error(None, f"missing required key {key!r}")
            return None  # never the internal sentinel: the error is recorded
        return default

    def string(self, key: str, default: Any = _MISSING, choices: Sequence[str] | None = None):
        v = self._get(key, default)
        if key not in self.value:
            return v
        if not isinstance(v, str):
            self.error(key, f"expected a string, got {_typename(v)}")
            return None if default is _MISSING else default
        if choices is not None and v not in choices:
            self.error(key, f"unknown value {v!r}; expected one of: {', '.join(choices)}")
            return None if default is _MISSING else default
        return v

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        lo: float | None = None,
        hi: float | None = None,
        integer: bool = False,
    ):
        v = self._get(key, default)
        if key not in self.value:
            return v
        return self._check_number(key, v, lo, hi, integer, default)

    def _check_number(self, key, v, lo, hi, integer, default: Any = None):
        bad = isinstance(v, bool) or not isinstance(v, (int, float))
        if not bad and integer and not isinstance(v, int):
            bad = True
        if bad or not math.isfinite(float(v)):
            kind = "an integer" if integer else "a number"
            self.error(key, f"expected {kind}, got {v!r}")
            return None if default is _MISSING else default
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
            self.error(key, f"value {v} out of range {rng}")
            return None if default is _MISSING else default
        return int(v) if integer else float(v)

    def boolean(self, key: str, default: Any = _MISSING):
        v = self._get(key, default)
        if key not in self.value:
            return v
        if not isinstance(v, bool):
            self.error(key, f"expected true or false, got {v!r}")
            return None if default is _MISSING else default
        return v

    def vector(self, key: str, n: int, default: Any = _MISSING, lo=None, hi=None):
        """A list of exactly ``n`` numbers, returned as a tuple of floats (None on error)."""
        v = self._get(key, default)
        if key not in self.value:
            return v
        if not isinstance(v, list) or len(v) != n:
            self.error(key, f"expected a list of {n} numbers, got {v!r}")
            return None
        out = []
        for i, x in enumerate(v):
            y = self._check_number((key, i), x, lo, hi, False)  # type: ignore[arg-type]
            if y is None:
                return None
            out.append(y)
        return tuple(out)

    def string_list(self, key: str, default: Any = _MISSING) -> Any:
        v = self._get(key, default)
        if key not in self.value:
            return v
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self.error(key, f"expected a list of strings, got {v!r}")
            return None if default is _MISSING else default
        return tuple(v)

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        return self._get(key, default)

    def sub_path(self, *keys: str | int) -> PathT:
        return self.path + tuple(keys)
