"""Explicit registry of CAD part kinds, so task files can name a part and its parameters.

Why a declared parameter table: a task file is validated as a whole before anything is built
(every unknown key, wrong type and out-of-range value reported at once), and the table doubles
as the schema users read (``arch cad kinds``). Registration is explicit (:func:`default_kinds`),
duplicates fail.

Plug-ins (a project's own kinds, without editing ARCH-BT): a module that defines
``cad_kinds()`` returning :class:`CadKind` objects, named by a task file's ``plugins:`` list (a
``.py`` file relative to the task file, or an importable module), or installed under the entry
point group :data:`ENTRY_POINT_GROUP`. :meth:`CadLibrary.extended` adds them to a library;
a name already taken is an error.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arch_bt.cad import extrusion, fmb, furniture
from arch_bt.cad.importer import COLLISION_MODES, UNITS, load_mesh_file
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
    """A buildable part kind: its builder and the parameters it accepts.

    ``check``: the rules between parameters (or inside a list parameter) that the type table
    cannot state; it gets the given parameters and returns problems, each ``"key: what"``.
    """

    name: str
    builder: Callable[..., PartGeometry]
    params: Mapping[str, ParamSpec] = field(default_factory=dict)
    doc: str = ""
    uses_files: bool = False  # builder gets `base_dir` to resolve relative paths
    check: Callable[[Mapping[str, Any]], list[str]] | None = None


def register_kind(registry: dict[str, CadKind], kind: CadKind) -> None:
    """Add a kind; a second kind with the same name is an error, never a silent overwrite."""
    if kind.name in registry:
        raise GeometryError(f"CAD kind {kind.name!r} is already registered")
    registry[kind.name] = kind


def _pos(default: float, doc: str = "", hi: float | None = None) -> ParamSpec:
    return ParamSpec(float, default, lo=0.0, lo_open=True, hi=hi, doc=doc)


def _mesh_builder(file: str, scale: float | None, units: str | None, collision: str,
                  origin: list | None, rpy_deg: list | None, base_dir: Path | None
                  ) -> PartGeometry:
    path = Path(expand_path(file))
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    factor = UNITS[units] if units is not None else scale
    assert factor is not None  # _mesh_problems: exactly one of scale and units
    frame = None
    if origin is not None or rpy_deg is not None:
        import numpy as np

        from arch_bt.geometry import Pose

        o = np.asarray(origin if origin is not None else (0.0, 0.0, 0.0), float) * factor
        frame = Pose.from_xyz_rpy(tuple(o), tuple(np.radians(rpy_deg or (0.0, 0.0, 0.0))))
    return load_mesh_file(path, scale=factor, collision=collision, frame=frame)


def expand_path(file: str) -> str:
    """``$VAR`` / ``${VAR}`` in a file parameter, from the environment (a folder given on the
    command line: ``FMB_CAD=../shared/fmb_cad arch run ...``); an unset one is an error."""
    import os
    import re

    missing = [m for m in re.findall(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)\}?", file)
               if m not in os.environ]
    if missing:
        raise GeometryError(f"file {file!r}: environment variable {missing[0]} is not set (set "
                            f"it to the folder, e.g. {missing[0]}=path/to/meshes arch ...)")
    return os.path.expandvars(file)


def _vector_problem(key: str, value: Any) -> list[str]:
    if value is None:
        return []
    if (not isinstance(value, (list, tuple)) or len(value) != 3 or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) for c in value)):
        return [f"{key}: expected [x, y, z] (three numbers), got {value!r}"]
    return []


def _mesh_problems(params: Mapping[str, Any]) -> list[str]:
    vec = _vector_problem("origin", params.get("origin")) + _vector_problem(
        "rpy_deg", params.get("rpy_deg"))
    given = [k for k in ("scale", "units") if k in params]
    if len(given) == 1:
        return vec
    if not given:
        return ["units: missing: a mesh file has no units; give units (one of "
                f"{', '.join(UNITS)}) or scale (metres per file unit, 0.001 for mm)"]
    return ["scale: give units or scale, not both"]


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
                "units": ParamSpec(str, None, choices=tuple(UNITS),
                                   doc="the file's length unit (or give scale)"),
                "scale": ParamSpec(float, None, lo=0.0, lo_open=True,
                                   doc="metres per file unit (or give units)"),
                "collision": ParamSpec(str, "auto", choices=COLLISION_MODES,
                                       doc="auto: one hull if convex, else CoACD pieces"),
                "origin": ParamSpec(list, None, doc="[x, y, z] in file units: the file's "
                                                    "point that is the part frame's origin"),
                "rpy_deg": ParamSpec(list, None, doc="[r, p, y]: the part frame's axes in the "
                                                     "file's (e.g. [0, 180, 0]: file +z down)"),
            },
            "an imported OBJ/STL mesh; declare its sites (tip, grasp, hole_*) in the task "
            "file",
            uses_files=True,
            check=_mesh_problems,
        ),
        CadKind(
            "extrusion",
            extrusion.extruded_part,
            {
                "profile_mm": ParamSpec(list, doc="[[x, y], ...] the cross-section (mm)"),
                "length_mm": _pos(REQUIRED, "along part z", hi=1000.0),
                "holes_mm": ParamSpec(list, [], doc="through-holes: [[[x, y], ...], ...]"),
                "z_symmetry_order": ParamSpec(int, 1, lo=0, hi=64,
                                              doc="rotational symmetry about z (0: round)"),
                "flip_symmetric": ParamSpec(bool, False, doc="same shape upside down"),
                "grasp_closing": ParamSpec(str, "x", choices=("x", "y"),
                                           doc="the fingers' closing axis"),
            },
            "a straight prism of a 2-D profile (the FMB pegs' code path); sites tip, grasp",
            check=extrusion.extrusion_problems,
        ),
        CadKind(
            "extrusion_block",
            extrusion.extrusion_block,
            {
                "profile_mm": ParamSpec(list, doc="the peg's cross-section (mm)"),
                "clearance_mm": ParamSpec(float, 1.0, lo=0.0, hi=5.0, hi_open=True,
                                          doc="per side"),
                "size_mm": ParamSpec(list, None, doc="[x, y] of the block (default: hole + "
                                                    "60 mm)"),
                "thickness_mm": _pos(50.0, hi=500.0),
            },
            "a block with a through-hole of a profile at a clearance; site hole",
            check=extrusion.extrusion_problems,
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
    if spec.check is not None and not problems:
        problems += [f"{kind}.{msg}" for msg in spec.check(params)]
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


def _frozen(v: Any) -> Any:
    """A hashable copy of a parameter value (lists of vertices become tuples)."""
    if isinstance(v, (list, tuple)):
        return tuple(_frozen(x) for x in v)
    if isinstance(v, Mapping):
        return tuple(sorted((k, _frozen(x)) for k, x in v.items()))
    return v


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
        key: tuple[Any, ...] = (kind, _frozen(sorted(full.items())))
        if spec.uses_files:
            bd = Path(base_dir).resolve() if base_dir is not None else None
            full["base_dir"] = bd
            f = Path(expand_path(full["file"]))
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
    if _INSTALLED is not None:
        _INSTALLED._factory.clear()


# --- libraries and plug-ins ---------------------------------------------------------------------
ENTRY_POINT_GROUP = "arch_bt.cad_kinds"
PLUGIN_FUNCTION = "cad_kinds"


class CadLibrary:
    """A set of kinds and the factory that builds them: what a task file's parts are made of.

    It satisfies the task loader's ``CadRegistry`` protocol; the module-level
    :func:`validate_params` and :func:`build_part` are the default library's."""

    def __init__(self, kinds: Mapping[str, CadKind]):
        self.kinds: Mapping[str, CadKind] = dict(kinds)
        self._factory = PartFactory(self.kinds)

    def validate_params(self, kind: str, params: Mapping[str, Any]) -> list[str]:
        return validate_params(kind, params, self.kinds)

    def build_part(self, kind: str, params: Mapping[str, Any],
                   base_dir: str | Path | None = None) -> PartGeometry:
        return self._factory.build(kind, params, base_dir)

    def extended(self, kinds: Iterable[Any], source: str) -> CadLibrary:
        """This library plus ``kinds`` (from ``source``, for the messages); a kind that is not a
        :class:`CadKind` or whose name is taken is a GeometryError."""
        reg = dict(self.kinds)
        for k in kinds:
            if not isinstance(k, CadKind):
                raise GeometryError(f"{source}: {PLUGIN_FUNCTION}() must return CadKind "
                                    f"objects, got {type(k).__name__} ({k!r})")
            if k.name in reg:
                raise GeometryError(f"{source}: CAD kind {k.name!r} is already registered")
            reg[k.name] = k
        return CadLibrary(reg)


def plugin_kinds(ref: str, base_dir: Path | None = None) -> list[CadKind]:
    """The kinds a plug-in defines: ``ref`` is a ``.py`` file (relative to ``base_dir``) or an
    importable module; either must define ``cad_kinds()``. Errors are GeometryErrors that
    name the plug-in."""
    import importlib
    import importlib.util

    if ref.endswith(".py"):
        path = Path(ref) if Path(ref).is_absolute() or base_dir is None else base_dir / ref
        if not path.is_file():
            raise GeometryError(f"plug-in file not found: {ref!r} (resolved: {path.resolve()})")
        name = "arch_bt_plugin_" + "".join(c if c.isalnum() else "_" for c in str(path.resolve()))
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except Exception as e:  # the user's code: say where it failed, not a traceback
            raise GeometryError(f"plug-in {ref!r} failed to load: {type(e).__name__}: {e}"
                                ) from None
    else:
        try:
            module = importlib.import_module(ref)
        except Exception as e:
            raise GeometryError(f"plug-in module {ref!r} cannot be imported: "
                                f"{type(e).__name__}: {e}") from None
    fn = getattr(module, PLUGIN_FUNCTION, None)
    if not callable(fn):
        raise GeometryError(f"plug-in {ref!r} defines no {PLUGIN_FUNCTION}() function")
    try:
        return list(fn())
    except Exception as e:
        raise GeometryError(f"plug-in {ref!r}: {PLUGIN_FUNCTION}() failed: "
                            f"{type(e).__name__}: {e}") from None


_INSTALLED: CadLibrary | None = None


def installed_library() -> CadLibrary:
    """The shipped kinds plus those of installed packages (entry point group
    :data:`ENTRY_POINT_GROUP`, each naming a module with ``cad_kinds()``); built once, so
    its parts are cached across task loads."""
    global _INSTALLED
    if _INSTALLED is None:
        from importlib.metadata import entry_points

        lib = CadLibrary(CAD_KINDS)
        for ep in entry_points(group=ENTRY_POINT_GROUP):
            lib = lib.extended(plugin_kinds(ep.value.split(":")[0]),
                               f"entry point {ep.name!r}")
        _INSTALLED = lib
    return _INSTALLED
