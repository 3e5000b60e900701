"""Strict loader for task files (schema ``arch-bt/task/1``).

The loader never stops at the first problem. It reads the whole file, then checks references,
the dependency graph, CAD parameters (through the CAD registry, without building), builds the
parts whose parameters are valid, checks goal sites and reach, and finally raises *one*
:class:`~arch_bt.errors.ConfigError` listing every problem with its file, YAML path and line.

Parts whose own entry is broken still count as *defined*: a reference to them is not reported
as undefined, so one mistake does not cascade into many.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from arch_bt.errors import ConfigError, GeometryError, MeshFileError
from arch_bt.geometry import Pose
from arch_bt.tasks.graph import find_cycles, topological_levels
from arch_bt.tasks.spec import (
    ORIENTATIONS,
    POSE_ANCHORS,
    PRIMITIVES,
    SCHEMA,
    CadSpec,
    GoalSpec,
    PartSpec,
    TaskSpec,
    Tolerances,
)
from arch_bt.workcell import WorkcellConfig, load_workcell, read_pose
from arch_bt.yamlio import Issues, PathT, Section, YamlDoc, load_yaml

if TYPE_CHECKING:
    from arch_bt.cad.part import PartGeometry

log = logging.getLogger(__name__)

FIXTURE_KIND = "fmb_fixture"  # the re-orientation fixture that a ``side`` spawn needs


class CadRegistry(Protocol):
    """What the loader needs from a CAD library (:class:`arch_bt.cad.registry.CadLibrary`)."""

    def validate_params(self, kind: str, params: dict) -> list[str]: ...

    def build_part(self, kind: str, params: dict, base_dir: Path) -> PartGeometry: ...

    def extended(self, kinds: Any, source: str) -> CadRegistry: ...


def _default_cad() -> CadRegistry:
    from arch_bt.cad.registry import installed_library

    return installed_library()


#: sites every movable part needs (arch_bt.cad.part documents their conventions)
REQUIRED_SITES = {
    "tip": "the centre of its insertion end face (+z up in the goal pose, the end at -z)",
    "grasp": "the centre of the grasped section, fingers closing along the site's x axis",
}
#: (m) a part smaller than this in every direction is refused: a unit mistake, most likely
MIN_PART_SIZE = 0.002
#: (m) the hole probe keeps this far from the opening and the goal depth (and a quarter of it
#: from the surfaces of both parts: tessellations differ)
PROBE_MARGIN = 0.001
PROBE_GRID = 9  # probe points per piece and horizontal axis


@dataclass
class _Draft:
    """A part as read from the file, before cross-part checks. ``None`` = invalid or absent."""

    name: str
    sec: Section
    fixed: bool
    kind: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    geometry: Any = None  # PartGeometry once built
    pose: Pose | None = None
    pose_anchor: str | None = None
    pose_ok: bool = True
    orientations: tuple[str, ...] = ()
    receptacle: str | None = None
    site: str | None = None
    depth: float | None = None
    yaw_deg: float | None = 0.0
    clearance_mm: float | None = None
    requires: tuple[str, ...] = ()
    density: float | None = None
    friction: float | None = None
    tolerances: Tolerances | None = None


def load_task(path: str | Path, *, cad: CadRegistry | None = None) -> TaskSpec:
    """Load and fully validate a task file. Raises ConfigError listing every problem.

    ``cad`` is the CAD registry to validate and build parts with (default
    :mod:`arch_bt.cad.registry`); tests may pass another object with the same two functions.
    """
    path = Path(path)
    cad = cad if cad is not None else _default_cad()
    issues = Issues()
    doc = load_yaml(path)  # a syntax error cannot be recovered from: it raises here
    loader = _Loader(doc, path.parent, issues, cad)
    task = loader.run()
    # report in reading order: other files' issues (the workcell) first, then this file by line
    issues.items.sort(key=lambda i: (i.file == doc.file, i.line or 0))
    issues.raise_if_any()
    assert task is not None  # no issues means every piece was built
    log.debug("loaded task %r from %s: %d parts", task.name, task.file, len(task.parts))
    return task


class _Loader:
    def __init__(self, doc: YamlDoc, base_dir: Path, issues: Issues, cad: CadRegistry):
        self.doc, self.base_dir, self.issues, self.cad = doc, base_dir, issues, cad
        self.workcell: WorkcellConfig | None = None
        self.drafts: dict[str, _Draft] = {}
        self._hulls: dict[str, list[np.ndarray]] = {}  # receptacle -> its pieces' planes

    # --- top level -------------------------------------------------------------------------
    def run(self) -> TaskSpec | None:
        root = Section.root(self.doc, self.issues)
        root.check_keys(
            required=["schema", "name", "workcell", "defaults", "parts", "shortest_path"],
            optional=["description", "plugins"],
        )
        schema = root.string("schema", default=None)
        if schema is not None and schema != SCHEMA:
            root.error("schema", f"unsupported schema {schema!r}; expected {SCHEMA!r}")
        name = root.string("name", default=None)
        if name == "":
            root.error("name", "name must not be empty")
        description = root.string("description", default="")
        self.workcell = self._workcell(root)
        self._plugins(root)
        defaults = self._defaults(root.section("defaults", required=False))
        self._parts(root.section("parts", required=False), defaults)
        paths = self._shortest_paths(root.section("shortest_path", required=False))
        edges = self._references()
        cyclic = self._cycles(edges)
        poses = self._poses(cyclic)
        self._reach(poses, defaults.get("approach_height"))
        if self.issues or name is None or self.workcell is None or paths is None:
            return None

        parts = {n: self._part_spec(d) for n, d in self.drafts.items()}
        movable = [n for n, p in parts.items() if not p.fixed]
        levels = topological_levels(movable, edges)
        return TaskSpec(
            name=name,
            description=description or "",
            file=self.doc.file,
            workcell=self.workcell,
            parts=MappingProxyType(parts),
            order=tuple(n for level in levels for n in level),
            levels=tuple(tuple(level) for level in levels),
            edges=tuple(edges),
            shortest_paths=MappingProxyType(paths),
            approach_height=defaults["approach_height"],
            _geometries=MappingProxyType({n: d.geometry for n, d in self.drafts.items()}),
            _poses=MappingProxyType(dict(poses)),
        )

    def _workcell(self, root: Section) -> WorkcellConfig | None:
        rel = root.string("workcell", default=None)
        if rel is None:
            return None
        wpath = self.base_dir / rel
        if not wpath.is_file():
            root.error(
                "workcell",
                f"workcell file {rel!r} not found (resolved relative to the task file: "
                f"{wpath.resolve()})",
            )
            return None
        before = len(self.issues.items)
        try:
            wc = load_workcell(wpath, self.issues)
        except ConfigError as e:  # unreadable or malformed YAML: its own issues
            self.issues.extend(e.issues)
            wc = None
        if wc is None:
            n = len(self.issues.items) - before
            root.error("workcell", f"workcell file {rel!r} is invalid ({n} problem"
                                   f"{'s' if n != 1 else ''}, listed with its file)")
        return wc

    def _plugins(self, root: Section) -> None:
        """``plugins: [my_kinds.py, my_package.cad]``: modules whose ``cad_kinds()`` add CAD
        kinds for this task's parts (arch_bt.cad.registry)."""
        from arch_bt.cad.registry import plugin_kinds

        refs = root.string_list("plugins", default=()) or ()
        for i, ref in enumerate(refs):
            try:
                self.cad = self.cad.extended(plugin_kinds(ref, self.base_dir),
                                             f"plug-in {ref!r}")
            except GeometryError as e:
                root.error(("plugins", i), str(e))

    def _defaults(self, sec: Section | None) -> dict[str, Any]:
        if sec is None or not sec.ok:
            return {}
        sec.check_keys(required=["density", "friction", "tolerances", "approach_height"])
        out = {
            "density": sec.number("density", default=None, lo=1.0, hi=50000.0),
            "friction": sec.number("friction", default=None, lo=0.0, hi=10.0),
            "approach_height": sec.number("approach_height", default=None, lo=0.0, hi=1.0),
            "tolerances": _tolerances(sec.section("tolerances", required=False), None),
        }
        return {k: v for k, v in out.items() if v is not None}

    # --- parts -----------------------------------------------------------------------------
    def _parts(self, sec: Section | None, defaults: Mapping[str, Any]) -> None:
        if sec is None or not sec.ok:
            return
        if not sec.value:
            sec.error(None, "a task needs at least one part")
        implicit: list[str] = []
        for raw_key in list(sec.value):
            if not isinstance(raw_key, str) or not raw_key:
                sec.error(str(raw_key), f"part names must be non-empty strings, got {raw_key!r}")
        for key, psec in sec.sections():
            if key in self.drafts or not isinstance(psec.path[-1], str) or not key:
                continue
            fixed = psec.boolean("fixed", default=False) if psec.ok else False
            d = _Draft(key, psec, bool(fixed))
            self.drafts[key] = d
            if not psec.ok:
                continue
            self._part_keys(d)
            self._cad(d)
            self._declared_geometry(d)
            d.density = psec.number("density", default=defaults.get("density"), lo=1.0,
                                    hi=50000.0)
            d.friction = psec.number("friction", default=defaults.get("friction"), lo=0.0,
                                     hi=10.0)
            if d.fixed:
                self._fixed_pose(d, implicit)
            else:
                base_tol = defaults.get("tolerances")
                tsec = psec.section("tolerances", required=False)
                d.tolerances = _tolerances(tsec, base_tol) if tsec is not None else base_tol
                self._spawn(d)
                self._goal(d)
                d.requires = psec.string_list("requires", default=()) or ()

    def _part_keys(self, d: _Draft) -> None:
        common = {"cad", "fixed", "density", "friction", "sites", "symmetry", "grasp_width"}
        if d.fixed:
            required, allowed = ["cad"], common | {"pose"}
            wrong = {k: "a fixed part is placed before the task starts and takes no "
                        f"{k!r} (remove it, or set fixed: false)"
                     for k in ("spawn", "goal", "requires", "tolerances")}
        else:
            required, allowed = ["cad", "spawn", "goal"], common | {"spawn", "goal",
                                                                   "requires", "tolerances"}
            wrong = {"pose": "only fixed parts take a 'pose'; a movable part ends at its goal"}
        for k in d.sec.value:
            if k in wrong:
                d.sec.error(k, wrong[k])
            elif k not in allowed:
                d.sec.error(k, f"unknown key {k!r}; expected one of: {', '.join(sorted(allowed))}")
        for k in required:
            if k not in d.sec.value:
                d.sec.error(None, f"missing required key {k!r}")

    def _cad(self, d: _Draft) -> None:
        sec = d.sec.section("cad", required=False)
        if sec is None or not sec.ok:
            return
        kind = sec.string("kind")
        if kind is None:
            return
        params = {str(k): v for k, v in sec.value.items() if k != "kind"}
        problems = self.cad.validate_params(kind, dict(params))
        for msg in problems:
            where = next((k for k in params if f"'{k}'" in msg or msg.startswith(f"{k}:")
                          or msg.startswith((f"{kind}.{k}:", f"{kind}.{k}["))),
                         "kind" if f"'{kind}'" in msg else None)
            sec.error(where, msg)
        if problems:
            return
        d.kind, d.params = kind, params
        try:
            d.geometry = self.cad.build_part(kind, dict(params), self.base_dir)
        except MeshFileError as e:
            written = params.get("file")
            detail = str(e)
            if detail.startswith(f"{e.path}: "):
                detail = detail[len(e.path) + 2:]
            sec.error("file" if "file" in params else None,
                      f"mesh file {written!r} (resolved: {e.path}): {detail}")
        except GeometryError as e:
            sec.error(None, f"cannot build a {kind!r} part: {e}")

    def _declared_geometry(self, d: _Draft) -> None:
        """The part's ``sites`` (poses in the part frame), ``grasp_width`` (m; measured from
        the mesh at the grasp site when left out) and ``symmetry``, over its CAD kind's own;
        then the checks that need the built part: its size, and a movable part's sites."""
        sites: dict[str, Pose] = {}
        sec = d.sec.section("sites", required=False)
        if sec is not None and sec.ok:
            for name, ssec in sec.sections():
                pose = read_pose(ssec)
                if pose is not None:
                    sites[name] = pose
        width = d.sec.number("grasp_width", default=None, lo=0.0, hi=1.0)
        sym: dict[str, Any] = {}
        ysec = d.sec.section("symmetry", required=False)
        if ysec is not None and ysec.ok:
            ysec.check_keys(optional=["z_order", "flip", "flip_axis_deg"])
            for key, attr, value in (
                    ("z_order", "z_symmetry_order", ysec.number("z_order", None, 0, 64, True)),
                    ("flip", "flip_symmetric", ysec.boolean("flip", None)),
                    ("flip_axis_deg", "flip_axis_deg",
                     ysec.number("flip_axis_deg", None, -360.0, 360.0))):
                if value is not None:
                    sym[attr] = value
        g = d.geometry
        if g is None:
            return
        if sites or width is not None or sym:
            g = replace(g, sites={**g.sites, **sites}, **sym,
                        grasp_width=width if width is not None else g.grasp_width)
        if g.grasp_width is None and "grasp" in g.sites:
            from arch_bt.cad.mesh import section_extent

            g = replace(g, grasp_width=section_extent(g.visual_mesh(), g.sites["grasp"]))
        d.geometry = g
        self._part_size(d)
        if not d.fixed and d.geometry is not None:
            self._movable_sites(d)

    def _part_size(self, d: _Draft) -> None:
        lo, hi = d.geometry.bounds()
        size = float(np.max(hi - lo))
        where = "cad"
        if size < MIN_PART_SIZE:
            d.sec.error(where, f"the part is {size * 1000:.3g} mm across: far too small (is the "
                               "mesh's unit right? units: mm for a millimetre file)")
            d.geometry = None
        elif self.workcell is not None and size > max(self.workcell.table.size[:2]):
            t = self.workcell.table.size
            d.sec.error(where, f"the part is {size:.3g} m across, larger than the table "
                               f"({t[0]:g} x {t[1]:g} m): is the mesh's unit right (units: mm "
                               "for a millimetre file)?")
            d.geometry = None

    def _movable_sites(self, d: _Draft) -> None:
        g = d.geometry
        where = "sites" if d.sec.has("sites") else None
        missing = [s for s in REQUIRED_SITES if s not in g.sites]
        for s in missing:
            d.sec.error(where, f"part {d.name!r} ({d.kind}) has no {s!r} site, which a part "
                               f"that is picked and inserted needs: declare it under sites: "
                               f"(xyz, rpy_deg in the part frame), {REQUIRED_SITES[s]}")
        if not missing and g.grasp_width is None:
            d.sec.error("grasp_width" if d.sec.has("grasp_width") else where,
                        f"part {d.name!r}: the grasp site's plane misses the part, so the "
                        "finger span is unknown: move the site onto the part or give "
                        "grasp_width (m)")
            missing.append("grasp_width")
        elif not missing and self.workcell is not None and \
                g.grasp_width > self.workcell.gripper.max_width:
            d.sec.error("grasp_width" if d.sec.has("grasp_width") else where,
                        f"part {d.name!r}: {g.grasp_width * 1000:.1f} mm across the fingers at "
                        f"its grasp site; the gripper opens {self.workcell.gripper.max_width * 1000:.0f}"
                        " mm")
            missing.append("grasp_width")
        if missing:
            d.geometry = None  # reported: nothing downstream may trip over it

    def _fixed_pose(self, d: _Draft, implicit: list[str]) -> None:
        if not d.sec.has("pose"):
            if implicit:
                d.sec.error(None, "missing required key 'pose': only one fixed part may omit "
                                  f"it (it takes the workcell's receptacle pose) and "
                                  f"{implicit[0]!r} already does")
                d.pose_ok = False
            implicit.append(d.name)
            d.pose_anchor = "receptacle"
            return
        raw = d.sec.raw("pose")
        if isinstance(raw, str):
            if raw not in POSE_ANCHORS:
                d.sec.error("pose", f"unknown workcell anchor {raw!r}; expected one of: "
                                    f"{', '.join(POSE_ANCHORS)}, or {{xyz, rpy_deg}}")
                d.pose_ok = False
            else:
                d.pose_anchor = raw
            return
        d.pose = read_pose(d.sec.section("pose"))
        d.pose_ok = d.pose is not None

    def _spawn(self, d: _Draft) -> None:
        sec = d.sec.section("spawn", required=False)
        if sec is None or not sec.ok:
            return
        sec.check_keys(required=["orientations"])
        names = sec.string_list("orientations", default=None)
        if names is None:
            return
        if not names:
            sec.error("orientations", f"expected at least one of: {', '.join(ORIENTATIONS)}")
        good: list[str] = []
        for i, o in enumerate(names):
            if o not in ORIENTATIONS:
                sec.error(("orientations", i),
                          f"unknown orientation {o!r}; expected one of: {', '.join(ORIENTATIONS)}")
            elif o in good:
                sec.error(("orientations", i), f"orientation {o!r} listed twice")
            else:
                good.append(o)
        d.orientations = tuple(good)

    def _goal(self, d: _Draft) -> None:
        sec = d.sec.section("goal", required=False)
        if sec is None or not sec.ok:
            return
        sec.check_keys(required=["receptacle", "site", "depth"],
                       optional=["yaw_deg", "clearance_mm"])
        d.clearance_mm = sec.number("clearance_mm", default=None, lo=0.0, hi=5.0)
        d.receptacle = sec.string("receptacle", default=None)
        d.site = sec.string("site", default=None)
        d.yaw_deg = sec.number("yaw_deg", default=0.0, lo=-360.0, hi=360.0)
        d.depth = sec.number("depth", default=None, lo=0.0, hi=1.0)
        if d.depth is not None and d.depth <= 0.0:
            sec.error("depth", f"depth {d.depth} must be > 0: how far the part goes into its "
                               "receptacle (m)")
            d.depth = None

    # --- shortest paths --------------------------------------------------------------------
    def _shortest_paths(self, sec: Section | None) -> dict[str, tuple[str, ...]] | None:
        if sec is None or not sec.ok:
            return None
        sec.check_keys(optional=ORIENTATIONS)
        out: dict[str, tuple[str, ...]] = {}
        ok = True
        for o in ORIENTATIONS:
            prims = sec.string_list(o, default=None)
            if prims is None:
                ok = ok and (o not in sec.value)
                continue
            if not prims:
                sec.error(o, "a shortest path needs at least one primitive")
                ok = False
            for i, p in enumerate(prims):
                if p not in PRIMITIVES:
                    sec.error((o, i), f"unknown primitive {p!r}; expected one of: "
                                      f"{', '.join(PRIMITIVES)}")
                    ok = False
            if prims and (prims.count("INSERT") != 1 or prims[-1] != "INSERT"):
                sec.error(o, f"shortest path {list(prims)} cannot assemble a part: it must end "
                             "with its one INSERT")
                ok = False
            out[o] = tuple(prims)
        used: dict[str, list[str]] = {}
        for d in self.drafts.values():
            for o in d.orientations:
                used.setdefault(o, []).append(d.name)
        for o, users in used.items():
            if o not in sec.value:
                sec.error(None, f"missing shortest path for spawn orientation {o!r} "
                                f"(used by {', '.join(users)})")
                ok = False
        if "side" in used and not any(d.fixed and d.kind == FIXTURE_KIND
                                      for d in self.drafts.values()):
            for n in used["side"]:
                d = self.drafts[n]
                i = d.sec.value["spawn"]["orientations"].index("side")
                d.sec.error(("spawn", "orientations", i),
                            f"orientation 'side' needs the re-orientation fixture: add a fixed "
                            f"part with cad kind {FIXTURE_KIND!r} (e.g. pose: fixture)")
        return out if ok else None

    # --- cross-part checks -----------------------------------------------------------------
    def _undefined(self, name: str) -> str:
        return f"undefined part {name!r}; defined parts: {', '.join(self.drafts)}"

    def _references(self) -> list[tuple[str, str]]:
        """Check receptacle/requires references; return (prerequisite, dependent) edges."""
        edges: list[tuple[str, str]] = []

        def add(a: str, b: str) -> None:
            if (a, b) not in edges:
                edges.append((a, b))

        for d in self.drafts.values():
            if d.fixed:
                continue
            r = d.receptacle
            if r is not None:
                if r not in self.drafts:
                    d.sec.error(("goal", "receptacle"), self._undefined(r))
                elif not self.drafts[r].fixed:
                    add(r, d.name)
            seen: set[str] = set()
            for i, q in enumerate(d.requires):
                if q not in self.drafts:
                    d.sec.error(("requires", i), self._undefined(q))
                elif self.drafts[q].fixed:
                    d.sec.error(("requires", i), f"part {q!r} is fixed (in place before the "
                                                 "task starts); it cannot be a prerequisite")
                elif q in seen:
                    d.sec.error(("requires", i), f"part {q!r} listed twice")
                elif q == r:
                    d.sec.error(("requires", i), f"part {q!r} is already implied as the "
                                                 "receptacle; remove it from requires")
                else:
                    add(q, d.name)
                seen.add(q)
        return edges

    def _cycles(self, edges: list[tuple[str, str]]) -> set[str]:
        movable = [n for n, d in self.drafts.items() if not d.fixed]
        members: set[str] = set()
        for cyc in find_cycles(movable, edges):
            members.update(cyc)
            first, nxt = self.drafts[cyc[0]], cyc[1]
            if first.receptacle == nxt:
                where: PathT = ("goal", "receptacle")
            else:
                where = ("requires", first.requires.index(nxt))
            first.sec.error(where, f"dependency cycle: {' -> '.join(cyc)} "
                                   "(each part needs the next one in place first)")
        return members

    def _poses(self, cyclic: set[str]) -> dict[str, Pose]:
        """World pose of every part whose chain resolves: fixed pose or nominal goal pose.
        Also checks every goal site exists on its receptacle."""
        poses: dict[str, Pose] = {}
        failed: set[str] = set(cyclic)

        def resolve(n: str) -> Pose | None:
            if n in poses:
                return poses[n]
            if n in failed:
                return None
            failed.add(n)  # until proven otherwise; also guards against cycles
            d = self.drafts[n]
            pose = self._fixed(d) if d.fixed else self._goal_pose(d, resolve)
            if pose is not None:
                failed.discard(n)
                poses[n] = pose
            return pose

        for d in self.drafts.values():  # site checks for every goal, even unresolved ones
            if not d.fixed:
                self._check_site(d)
                self._check_clearance(d)
                self._probe_hole(d)
        for n in self.drafts:
            resolve(n)
        return poses

    def _fixed(self, d: _Draft) -> Pose | None:
        if not d.pose_ok:
            return None
        if d.pose_anchor is not None:
            if self.workcell is None:
                return None
            return getattr(self.workcell, d.pose_anchor)
        return d.pose

    def _check_site(self, d: _Draft) -> None:
        rec = self.drafts.get(d.receptacle) if d.receptacle is not None else None
        if rec is None or rec.geometry is None or d.site is None:
            return
        sites = rec.geometry.sites
        if d.site not in sites:
            have = ", ".join(sorted(sites)) or ("none: declare the hole under the receptacle's "
                                                 "sites: (xyz, rpy_deg; z out of the opening)")
            d.sec.error(("goal", "site"),
                        f"part {rec.name!r} ({rec.kind}) has no site {d.site!r}; its sites: "
                        f"{have}")
            d.site = None

    def _probe_hole(self, d: _Draft) -> None:
        """A part that goes *into* its receptacle (not one with a ``socket`` sliding onto it)
        must fit the receptacle's collision pieces at its goal: points the part occupies there
        (a grid through each of its pieces), below the goal site and above the goal depth, must
        be free of the receptacle's pieces. A hole filled by a convex hull or a poor
        decomposition is refused here, not found as a jam in the simulator."""
        rec = self.drafts.get(d.receptacle) if d.receptacle is not None else None
        if (rec is None or rec.geometry is None or d.geometry is None or d.site is None
                or d.depth is None or d.yaw_deg is None or "socket" in d.geometry.sites
                or d.site not in rec.geometry.sites or d.depth <= 2 * PROBE_MARGIN):
            return
        from arch_bt.cad.convex import hull_equations, points_inside

        if rec.name not in self._hulls and not rec.geometry.static_trimesh:
            self._hulls[rec.name] = hull_equations(rec.geometry.collision)
        site = rec.geometry.sites[d.site]
        yaw = Pose.from_xyz_rpy((0.0, 0.0, 0.0), (0.0, 0.0, np.radians(d.yaw_deg)))
        rel = yaw @ Pose((0.0, 0.0, -float(d.depth))) @ d.geometry.sites["tip"].inverse()
        for piece in d.geometry.collision:
            local = rel.transform_points(piece)  # the piece at its goal, in the site frame
            lo, hi = local.min(axis=0), local.max(axis=0)
            z0, z1 = max(lo[2], -d.depth) + PROBE_MARGIN, min(hi[2], 0.0) - PROBE_MARGIN
            if z1 <= z0:
                continue  # this piece stays above the opening
            g = [np.linspace(lo[k], hi[k], PROBE_GRID) for k in (0, 1)]
            pts = np.array(np.meshgrid(g[0], g[1], np.linspace(z0, z1, 4))).reshape(3, -1).T
            pts = pts[points_inside([local], pts, margin=PROBE_MARGIN / 4)]  # the part's own
            if not len(pts):
                continue
            at = site.transform_points(pts)
            if rec.geometry.static_trimesh:  # it collides as its mesh
                from arch_bt.cad.mesh import points_in_mesh

                blocked = points_in_mesh(rec.geometry.visual_mesh(), at)
            else:
                blocked = points_inside(rec.geometry.collision, at, margin=PROBE_MARGIN / 4,
                                        equations=self._hulls[rec.name])
            if blocked.any():
                z = -float(pts[int(np.argmax(blocked)), 2])
                d.sec.error(("goal", "site"),
                            f"{d.name!r} at its goal overlaps {rec.name!r}'s collision shape "
                            f"{z * 1000:.1f} mm below site {d.site!r}: the hole is filled or "
                            "narrowed (a convex hull over a hole: give the mesh collision: auto; "
                            "convex pieces that reach into a tight hole: a fixed receptacle can "
                            "collide as its mesh, collision: static_trimesh), or the site or the "
                            "goal's yaw is not where the hole is")
                return

    def _check_clearance(self, d: _Draft) -> None:
        """INSERT needs the joint's clearance: a CAD parameter of one side, or stated."""
        from arch_bt.tasks.joints import cad_clearance_mm

        rec = self.drafts.get(d.receptacle) if d.receptacle is not None else None
        if d.clearance_mm is not None or rec is None or d.kind is None or rec.kind is None:
            return
        if cad_clearance_mm(d.kind, d.params) is None and \
                cad_clearance_mm(rec.kind, rec.params) is None:
            d.sec.error("goal", f"neither {d.name!r} ({d.kind}) nor {rec.name!r} ({rec.kind}) "
                                "has a clearance parameter: state the joint's clearance per "
                                "side as goal: clearance_mm (as modelled in the CAD)")

    def _goal_pose(self, d: _Draft, resolve) -> Pose | None:
        if (d.receptacle is None or d.receptacle not in self.drafts or d.site is None
                or d.geometry is None or d.depth is None or d.yaw_deg is None):
            return None
        rec = self.drafts[d.receptacle]
        if rec.geometry is None:
            return None
        rec_pose = resolve(rec.name)
        if rec_pose is None:
            return None
        yaw = Pose.from_xyz_rpy((0.0, 0.0, 0.0), (0.0, 0.0, np.radians(d.yaw_deg)))
        sink = Pose((0.0, 0.0, -float(d.depth)))
        site = rec.geometry.sites[d.site]
        return rec_pose @ site @ yaw @ sink @ d.geometry.sites["tip"].inverse()

    def _reach(self, poses: Mapping[str, Pose], approach: float | None) -> None:
        if self.workcell is None or approach is None:
            return
        robot = self.workcell.robot
        for n, d in self.drafts.items():
            if d.fixed or n not in poses:
                continue
            grasp = d.geometry.sites.get("grasp")
            if grasp is None:
                d.sec.error("cad", f"{d.kind!r} part has no 'grasp' site; cannot check reach")
                continue
            tcp = (poses[n] @ grasp).p + np.array([0.0, 0.0, approach])
            if not robot.within_reach(tcp):
                dist = float(np.linalg.norm(tcp - robot.shoulder))
                d.sec.error("goal", (
                    f"goal out of reach: the approach TCP ({approach:.3f} m above the grasp at "
                    f"the goal) at ({tcp[0]:.3f}, {tcp[1]:.3f}, {tcp[2]:.3f}) is {dist:.3f} m "
                    f"from the robot's shoulder; its reach is {robot.reach:.3f} m"))

    # --- assembly --------------------------------------------------------------------------
    def _part_spec(self, d: _Draft) -> PartSpec:
        assert d.kind is not None and d.density is not None and d.friction is not None
        cad = CadSpec(d.kind, MappingProxyType(dict(d.params)))
        if d.fixed:
            return PartSpec(d.name, cad, True, d.density, d.friction,
                            tolerances=Tolerances(0.0, 0.0, 0.0), pose=self._fixed(d),
                            pose_anchor=d.pose_anchor)
        assert d.receptacle and d.site and d.tolerances is not None
        assert d.depth is not None
        goal = GoalSpec(d.receptacle, d.site, d.depth, float(d.yaw_deg or 0.0), d.clearance_mm)
        return PartSpec(d.name, cad, False, d.density, d.friction, d.tolerances,
                        orientations=d.orientations, goal=goal, requires=tuple(d.requires))


def _tolerances(sec: Section | None, base: Tolerances | None) -> Tolerances | None:
    """Read ``{depth, lateral, angle_deg}``; with ``base``, missing keys keep base's values."""
    if sec is None or not sec.ok:
        return base
    keys = ["depth", "lateral", "angle_deg"]
    sec.check_keys(required=keys if base is None else (), optional=keys)
    vals = {
        "depth": sec.number("depth", default=getattr(base, "depth", None), lo=0.0, hi=0.1),
        "lateral": sec.number("lateral", default=getattr(base, "lateral", None), lo=0.0, hi=0.1),
        "angle_deg": sec.number("angle_deg", default=getattr(base, "angle_deg", None), lo=0.0,
                                hi=90.0),
    }
    if any(v is None for v in vals.values()):
        return None
    return Tolerances(**vals)

