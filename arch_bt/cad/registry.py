"""Explicit registry of CAD part kinds, so task files can name a part and its parameters.

Why a declared parameter table: a task file is validated as a whole before anything is built
(every unknown key, wrong type and out-of-range value reported at once), and the table doubles
as the schema users read. Registration is explicit (:func:`default_kinds`), duplicates fail.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arch_bt.cad import fmb, furniture
from arch_bt.cad.importer import COLLISION_MODES, load_mesh_file
from arch_bt.cad.part import PartGeometry
from arch_bt.errors import GeometryError

log = logging.getLogger(__name__)


class _Required:
    def __repr__(self) -> str:
        return "<required>"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class ParamSpec:
    """One accepted parameter: type, default (or REQUIRED), optional range or choices."""

    type: type
    default: Any = REQUIRED
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # True: value must be > lo (else >= lo)
    hi_open: bool = False
    choices: tuple[Any, ...] | None = None
    doc: str = ""

    def check(self, where: str, value: Any) -> str | None:
        """A human-readable problem with `value`, or None if it is acceptable."""
        t = self.type
        ok = isinstance(value, t) and not (t is not bool and isinstance(value, bool))
        if t is float and isinstance(value, int) and not isinstance(value, bool):
            ok = True
        if not ok:
            return f"{where}: expected {t.__name__}, got {type(value).__name__} ({value!r})"
        if self.choices is not None and value not in self.choices:
            return f"{where}: {value!r} is not one of {', '.join(map(str, self.choices))}"
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return f"{where}: {value!r} is out of range {self.range_text()}"
        if self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi):
            return f"{where}: {value!r} is out of range {self.range_text()}"
        return None

    def range_text(self) -> str:
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"{left}{lo}, {hi}{right}"


@dataclass(frozen=True)
class CadKind:
    """A buildable part kind: its builder and the parameters it accepts."""

    name: str
    builder: Callable[..., PartGeometry]
    params: Mapping[str, ParamSpec] = field(default_factory=dict)
    doc: str = ""
    uses_files: bool = False  # builder gets `base_dir` to resolve relative paths


def register_kind(registry: dict[str, CadKind], kind: CadKind) -> None:
    """Add a kind; a second kind with the same name is an error, never a silent overwrite."""
    if kind.name in registry:
        raise GeometryError(f"CAD kind {kind.name!r} is already registered")
    registry[kind.name] = kind


def _pos(default: float, doc: str = "", hi: float | None = None) -> ParamSpec:
    return ParamSpec(float, default, lo=0.0, lo_open=True, hi=hi, doc=doc)


def _mesh_builder(file: str, scale: float, collision: str, base_dir: Path | None) -> PartGeometry:
    path = Path(file)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return load_mesh_file(path, scale=scale, collision=collision)


def default_kinds() -> dict[str, CadKind]:
    """The kinds shipped with ARCH-BT (FMB, beam, stool, imported meshes)."""
    reg: dict[str, CadKind] = {}
    clearance = ParamSpec(float, 1.0, lo=0.0, hi=5.0, hi_open=True, doc="mm per side")
    kinds = [
        CadKind(
            "fmb_peg",
            fmb.fmb_peg,
            {
                "shape": ParamSpec(str, choices=fmb.FMB_SHAPES, doc="FMB peg shape"),
                "length_mm": _pos(100.0, "overall length", hi=1000.0),
            },
            "one of the 9 FMB Small pegs",
        ),
        CadKind(
            "fmb_board",
            fmb.fmb_board,
            {
                "clearance_mm": ParamSpec(float, 1.5, lo=0.0, hi=5.0, hi_open=True, doc="per side"),
                "thickness_mm": _pos(50.0, hi=500.0),
                "size_mm": ParamSpec(float, 230.0, lo=200.0, hi=1000.0),
            },
            "FMB Small board with 13 through-holes",
        ),
        CadKind(
            "fmb_fixture",
            fmb.fmb_fixture,
            {
                "plate_mm": _pos(7.0, hi=50.0),
                "slot_offset_mm": ParamSpec(float, 20.0, lo=0.0, hi=70.0),
            },
            "FMB re-orientation fixture",
        ),
        CadKind(
            "beam_base",
            furniture.beam_base,
            {
                "length_mm": _pos(300.0),
                "width_mm": _pos(70.0),
                "height_mm": _pos(40.0),
                "socket_depth_mm": _pos(30.0),
                "socket_spacing_mm": _pos(180.0),
                "leg_side_mm": _pos(30.0, hi=80.0),
                "clearance_mm": clearance,
            },
        ),
        CadKind(
            "beam_leg",
            furniture.beam_leg,
            {"side_mm": _pos(30.0, hi=80.0), "length_mm": _pos(120.0)},
        ),
        CadKind(
            "beam_foot",
            furniture.beam_foot,
            {
                "size_mm": _pos(50.0, hi=80.0),
                "height_mm": _pos(35.0),
                "socket_depth_mm": _pos(25.0),
                "leg_side_mm": _pos(30.0, hi=80.0),
                "clearance_mm": clearance,
            },
        ),
        CadKind(
            "stool_base",
            furniture.stool_base,
            {
                "size_mm": _pos(220.0),
                "height_mm": _pos(40.0),
                "socket_depth_mm": _pos(30.0),
                "socket_inset_mm": _pos(40.0),
                "leg_diameter_mm": _pos(30.0, hi=80.0),
                "clearance_mm": clearance,
            },
        ),
        CadKind(
            "stool_leg",
            furniture.stool_leg,
            {"diameter_mm": _pos(30.0, hi=80.0), "length_mm": _pos(120.0)},
        ),
        CadKind(
            "stool_foot",
            furniture.stool_foot,
            {
                "size_mm": _pos(50.0, hi=80.0),
                "height_mm": _pos(35.0),
                "socket_depth_mm": _pos(25.0),
                "leg_diameter_mm": _pos(30.0, hi=80.0),
                "clearance_mm": clearance,
            },
        ),
        CadKind(
            "mesh",
            _mesh_builder,
            {
                "file": ParamSpec(str, doc="OBJ or STL path, relative to the task file"),
                "scale": _pos(1.0, "file units -> metres (0.001 for mm)"),
                "collision": ParamSpec(str, "convex_hull", choices=COLLISION_MODES),
            },
            "an imported OBJ/STL mesh",
            uses_files=True,
        ),
    ]
    for k in kinds:
        register_kind(reg, k)
    return reg


CAD_KINDS: dict[str, CadKind] = default_kinds()


def validate_params(
    kind: str, params: Mapping[str, Any], registry: Mapping[str, CadKind] = CAD_KINDS
) -> list[str]:
    """Every problem with (kind, params), without building anything; [] when valid."""
    if kind not in registry:
        return [f"unknown CAD kind {kind!r}; known kinds: {', '.join(sorted(registry))}"]
    spec = registry[kind]
    problems = []
    for key in params:
        if key not in spec.params:
            accepted = ", ".join(spec.params) or "(none)"
            problems.append(f"{kind}: unknown parameter {key!r}; accepted: {accepted}")
    for key, ps in spec.params.items():
        if key in params:
            msg = ps.check(f"{kind}.{key}", params[key])
            if msg:
                problems.append(msg)
        elif ps.default is REQUIRED:
            problems.append(f"{kind}: missing required parameter {key!r}")
    return problems


def kinds_schema(registry: Mapping[str, CadKind] = CAD_KINDS) -> dict[str, dict[str, Any]]:
    """Readable schema of every kind (for docs and `arch` CLI listings)."""
    return {
        name: {
            "doc": k.doc,
            "params": {
                p: {
                    "type": s.type.__name__,
                    "default": None if s.default is REQUIRED else s.default,
                    "required": s.default is REQUIRED,
                    "range": s.range_text() if (s.lo is not None or s.hi is not None) else None,
                    "choices": list(s.choices) if s.choices else None,
                    "doc": s.doc,
                }
                for p, s in k.params.items()
            },
        }
        for name, k in registry.items()
    }


class PartFactory:
    """Builds parts from (kind, params), caching by the full frozen parameter set.

    Parts are immutable (read-only arrays), so one cached object can be shared by every body.
    """

    def __init__(self, registry: Mapping[str, CadKind] = CAD_KINDS):
        self.registry = registry
        self._cache: dict[tuple[Any, ...], PartGeometry] = {}

    def build(
        self, kind: str, params: Mapping[str, Any], base_dir: str | Path | None = None
    ) -> PartGeometry:
        problems = validate_params(kind, params, self.registry)
        if problems:
            raise GeometryError("; ".join(problems))
        spec = self.registry[kind]
        full = {
            k: float(params[k]) if k in params and s.type is float else params.get(k, s.default)
            for k, s in spec.params.items()
        }
        key: tuple[Any, ...] = (kind, tuple(sorted(full.items())))
        if spec.uses_files:
            bd = Path(base_dir).resolve() if base_dir is not None else None
            full["base_dir"] = bd
            f = Path(full["file"])
            path = f if f.is_absolute() or bd is None else bd / f
            mtime = path.stat().st_mtime_ns if path.is_file() else None
            key += (str(path.resolve()), mtime)
        if key in self._cache:
            return self._cache[key]
        t0 = time.perf_counter()
        part = spec.builder(**full)
        log.debug("built %s %s in %.3f s", kind, dict(params), time.perf_counter() - t0)
        self._cache[key] = part
        return part

    def clear(self) -> None:
        self._cache.clear()


_DEFAULT_FACTORY = PartFactory()


def build_part(
    kind: str, params: Mapping[str, Any], base_dir: str | Path | None = None
) -> PartGeometry:
    """Build (or fetch from the shared cache) a part of a registered kind."""
    return _DEFAULT_FACTORY.build(kind, params, base_dir)


def clear_cache() -> None:
    """Forget every built part (benchmarks use it to time the cold path)."""
    _DEFAULT_FACTORY.clear()
