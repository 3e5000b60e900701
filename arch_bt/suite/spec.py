"""Suite files (schema ``arch-bt/suite/1``): what to run, how often, with which randomization and
faults. Loaded strictly like every other file: every problem with file, line and YAML path.

```yaml
schema: arch-bt/suite/1
name: stool
task: ../tasks/stool.yaml            # relative to this file
tree: ../tasks/trees/stool.yaml
policy: oracle                       # or {name: random, options: {...}}
insert: learned                      # INSERT strategy: learned (PPO policy) or scripted baseline
trials: 20
seed: 0                              # trial i runs with seed + i
horizon: 25000                       # control steps (200 s at 125 Hz)
parts: [hexagon]                     # optional: only these movable parts are spawned
per_part: false                      # true: `trials` trials for each part of `parts`, alone
perception: {enabled: false}         # poses from the perception module when enabled;
                                     # optional unbook_after: N (a booked part the camera sees
                                     # off its joint in N checks in a row is withdrawn)
record: false                        # true: each trial also writes its demonstration (HDF5)
randomization:
  orientations: [upright]            # optional subset of each part's spawn orientations
  pose_noise: {translation_mm: 0.0, rotation_deg: 0.0}   # error added to the poses skills see
  friction_scale: [1.0, 1.0]         # per-trial uniform factor on every part's friction
  mass_scale: [1.0, 1.0]
faults:
  - {kind: grasp_slip, probability: 0.2}
  - {kind: push, at_s: 20.0, part: leg_1, force_n: 15.0, duration_s: 0.1}
  - {kind: knock_out_of_fixture, probability: 0.5}
  - {kind: insert_fail, part: leg_2, attempts: 1}   # optional shift_mm (default 4x clearance)
```
"""

from __future__ import annotations

import re

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arch_bt.errors import ConfigError, ConfigIssue
from arch_bt.yamlio import Issues, Section, load_yaml

SCHEMA = "arch-bt/suite/1"
FAULT_KINDS = ("grasp_slip", "push", "knock_out_of_fixture", "insert_fail")


@dataclass(frozen=True)
class PolicySpec:
    name: str
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PoseNoise:
    translation_mm: float = 0.0
    rotation_deg: float = 0.0


@dataclass(frozen=True)
class Randomization:
    orientations: tuple[str, ...] | None = None
    pose_noise: PoseNoise = PoseNoise()
    friction_scale: tuple[float, float] = (1.0, 1.0)
    mass_scale: tuple[float, float] = (1.0, 1.0)


@dataclass(frozen=True)
class Fault:
    """One injected fault. Which fields matter depends on ``kind`` (validated at load)."""

    kind: str
    probability: float = 1.0  # per opportunity (each grasp, each fixture placement)
    part: str | None = None  # None: any part
    at_s: float | None = None  # push: sim time of the push
    after: str | None = None  # push: "<PRIMITIVE>:<part>" success that triggers it
    force_n: float = 10.0
    duration_s: float = 0.1
    attempts: int = 1  # insert_fail: how many attempts are forced to fail
    #: insert_fail: how far (mm, along x) the receptacle's estimate is shifted during a forced
    #: attempt; None: four times the joint's clearance (which INSERT's spiral search, 6 mm in
    #: reach, often still finds)
    shift_mm: float | None = None


@dataclass(frozen=True)
class SuiteSpec:
    name: str
    file: str
    task: Path
    tree: Path
    policy: PolicySpec
    trials: int
    seed: int
    horizon: int
    parts: tuple[str, ...] | None
    perception: bool
    randomization: Randomization
    faults: tuple[Fault, ...]
    description: str = ""
    per_part: bool = False
    insert: str = "learned"
    record: bool = False  # write each trial's demonstration (arch_bt.demo) beside its trace
    #: with perception: withdraw a booked part after this many camera checks in a row contradict
    #: it (None: never; the checks are recorded either way: perception.world)
    unbook_after: int | None = None

    @property
    def total_trials(self) -> int:
        return self.trials * (len(self.parts) if self.per_part and self.parts else 1)

    def trial_seed(self, i: int) -> int:
        return self.seed + i

    def trial_parts(self, i: int) -> tuple[str, ...] | None:
        """The movable parts spawned in trial ``i`` (None: all of the task's)."""
        if not 0 <= i < self.total_trials:
            raise IndexError(f"trial {i} out of range 0..{self.total_trials - 1}")
        if self.per_part and self.parts:
            return (self.parts[i // self.trials],)
        return self.parts


def _resolve(base: Path, sec: Section, key: str) -> Path | None:
    rel = sec.string(key)
    if rel is None:
        return None
    short = rel if len(rel) <= 80 else rel[:77] + "..."
    try:
        path = (base / rel).resolve()
        is_dir, is_file = path.is_dir(), path.is_file()
    except (OSError, RuntimeError, ValueError) as e:  # too long, a symlink loop, a NUL
        sec.error(key, f"cannot use {short!r} as a path: {getattr(e, 'strerror', None) or e}")
        return None
    if is_dir:
        sec.error(key, f"{short!r} is a directory (resolved: {path}); expected a {key} file")
        return None
    if not is_file:
        sec.error(key, f"file not found: {short!r} (resolved: {path})")
        return None
    return path


def _range(sec: Section, key: str, default: tuple[float, float]) -> tuple[float, float] | None:
    v = sec.vector(key, 2, default=default, lo=0.0)
    if v is not None and v[0] > v[1]:
        sec.error(key, f"range [{v[0]}, {v[1]}] is empty: the low end must not exceed the high")
        return None
    return v


def _fault(sec: Section, task_parts: set[str] | None) -> Fault | None:
    kind = sec.string("kind", choices=FAULT_KINDS)
    allowed = {"grasp_slip": ["probability", "part"],
               "push": ["at_s", "after", "part", "force_n", "duration_s"],
               "knock_out_of_fixture": ["probability", "part", "force_n", "duration_s"],
               "insert_fail": ["part", "attempts", "probability", "shift_mm"]}.get(kind or "", [])
    sec.check_keys(required=["kind"], optional=allowed)
    if kind is None:
        return None
    vals: dict[str, Any] = {"kind": kind}
    if "probability" in allowed:
        vals["probability"] = sec.number("probability", default=1.0, lo=0.0, hi=1.0)
    if "part" in allowed:
        part = sec.string("part", default=None)
        if part is not None and task_parts is not None and part not in task_parts:
            sec.error("part", f"undefined part {part!r}; parts: {', '.join(sorted(task_parts))}")
        vals["part"] = part
    if "force_n" in allowed:
        vals["force_n"] = sec.number("force_n", default=10.0, lo=0.0, hi=500.0)
        vals["duration_s"] = sec.number("duration_s", default=0.1, lo=0.001, hi=5.0)
    if kind == "push":
        vals["at_s"] = sec.number("at_s", default=None, lo=0.0)
        vals["after"] = sec.string("after", default=None)
        if (vals["at_s"] is None) == (vals["after"] is None):
            sec.error(None, "a push needs exactly one of 'at_s' (sim time) or 'after' "
                            "('<PRIMITIVE>:<part>', e.g. 'INSERT:leg_1')")
        elif vals["after"] is not None and ":" not in vals["after"]:
            sec.error("after", f"expected '<PRIMITIVE>:<part>', got {vals['after']!r}")
    if kind == "insert_fail":
        vals["attempts"] = sec.number("attempts", default=1, lo=1, hi=100, integer=True)
        vals["shift_mm"] = sec.number("shift_mm", default=None, lo=0.5, hi=50.0)
    if any(v is None for k, v in vals.items() if k not in ("part", "at_s", "after", "shift_mm")):
        return None
    return Fault(**vals)


#: a suite name: it becomes the default output folder runs/<name>
SUITE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,79}")
MAX_DESCRIPTION = 2000  # characters


def load_suite(path: str | Path, task_parts: set[str] | None = None) -> SuiteSpec:
    """Load a suite file. ``task_parts`` (the task's movable parts), when given, lets part
    names be checked; :func:`arch_bt.suite.episode.check_suite` does it with the real task."""
    issues = Issues()
    doc = load_yaml(path)
    base = Path(doc.file).resolve().parent
    root = Section.root(doc, issues)
    root.check_keys(required=["schema", "name", "task", "tree", "policy"],
                    optional=["description", "trials", "seed", "horizon", "parts", "per_part",
                              "perception", "randomization", "faults", "insert", "record"])
    schema = root.string("schema", default=None)
    if schema is not None and schema != SCHEMA:
        root.error("schema", f"unsupported schema {schema!r}; expected {SCHEMA!r}")
    name = root.string("name", default="")
    if name and not SUITE_NAME.fullmatch(name):
        # the name is the default output folder runs/<name>: no paths, no dot-files, short
        root.error("name", f"invalid suite name {name[:60]!r}{'...' if len(name) > 60 else ''}: "
                           "expected 1-80 letters, digits, '_', '-' or '.', not starting with '.'")
    description = root.string("description", default="")
    if isinstance(description, str) and len(description) > MAX_DESCRIPTION:
        root.error("description", f"description is {len(description)} characters; at most "
                                  f"{MAX_DESCRIPTION}")
    task, tree = _resolve(base, root, "task"), _resolve(base, root, "tree")

    policy = None
    raw = root.raw("policy", default=None)
    if isinstance(raw, str):
        policy = PolicySpec(raw)
    elif isinstance(raw, dict):
        ps = root.section("policy")
        assert ps is not None
        ps.check_keys(required=["name"], optional=["options"])
        pname, opts = ps.string("name"), ps.raw("options", default={})
        if not isinstance(opts, dict):
            ps.error("options", "expected a mapping of policy options")
        elif pname is not None:
            opts = dict(opts)
            if "checkpoint" in opts:  # a learned policy's file, relative to this suite file
                ck = opts["checkpoint"]
                path = (base / str(ck)).resolve() if isinstance(ck, str) else None
                try:
                    found = path is not None and path.is_file()
                except OSError:  # a name too long for the file system
                    found = False
                if not found:
                    shown = ck if not isinstance(ck, str) or len(ck) <= 80 else ck[:77] + "..."
                    ps.error(("options", "checkpoint"), f"checkpoint not found: {shown!r}")
                else:
                    opts["checkpoint"] = str(path)
            policy = PolicySpec(pname, opts)
    elif root.has("policy"):  # (a missing key is reported by check_keys)
        root.error("policy", "expected a policy name or {name, options}")

    insert = root.string("insert", default="learned", choices=("learned", "scripted"))
    trials = root.number("trials", default=20, lo=1, hi=100000, integer=True)
    seed = root.number("seed", default=0, lo=0, integer=True)
    horizon = root.number("horizon", default=25000, lo=1, integer=True)
    parts = root.string_list("parts", default=None)
    if parts is not None and task_parts is not None:
        for i, p in enumerate(parts):
            if p not in task_parts:
                root.error(("parts", i), f"undefined part {p!r}; movable parts of the task: "
                                         f"{', '.join(sorted(task_parts))}")
    per_part = bool(root.boolean("per_part", default=False))
    if per_part and not parts:
        root.error("per_part", "per_part needs a list of `parts`")
    perception = False
    unbook_after = None
    per = root.section("perception", required=False)
    if per is not None:
        per.check_keys(required=["enabled"], optional=["unbook_after"])
        perception = bool(per.boolean("enabled", default=False))
        unbook_after = per.number("unbook_after", default=None, lo=1, hi=100, integer=True)
        if unbook_after is not None and not perception:
            per.error("unbook_after", "unbook_after needs perception enabled (true poses never "
                                      "contradict a booking)")

    rnd = Randomization()
    rs = root.section("randomization", required=False)
    if rs is not None:
        rs.check_keys(optional=["orientations", "pose_noise", "friction_scale", "mass_scale"])
        orients = rs.string_list("orientations", default=None)
        if orients is not None:
            for i, o in enumerate(orients):
                if o not in ("upright", "side"):
                    rs.error(("orientations", i), f"unknown orientation {o!r}; expected upright, side")
        noise = PoseNoise()
        pn = rs.section("pose_noise", required=False)
        if pn is not None:
            pn.check_keys(optional=["translation_mm", "rotation_deg"])
            noise = PoseNoise(pn.number("translation_mm", default=0.0, lo=0.0, hi=100.0) or 0.0,
                              pn.number("rotation_deg", default=0.0, lo=0.0, hi=90.0) or 0.0)
        fr = _range(rs, "friction_scale", (1.0, 1.0))
        ms = _range(rs, "mass_scale", (1.0, 1.0))
        rnd = Randomization(orients, noise, fr or (1.0, 1.0), ms or (1.0, 1.0))

    faults: list[Fault] = []
    raw_faults = root.raw("faults", default=[])
    if not isinstance(raw_faults, list):
        root.error("faults", "expected a list of faults")
    else:
        for i, f in enumerate(raw_faults):
            fault = _fault(Section(doc, issues, ("faults", i), f), task_parts)
            if fault is not None:
                faults.append(fault)

    issues.raise_if_any()
    if task is None or tree is None or policy is None:  # each has an issue above; never silent
        raise ConfigError([ConfigIssue(doc.file, "", None, "incomplete suite: task, tree and "
                                                          "policy are required")])
    return SuiteSpec(name=name, file=doc.file, task=task, tree=tree, policy=policy,
                     trials=trials, seed=seed, horizon=horizon, parts=parts,
                     perception=perception, randomization=rnd, faults=tuple(faults),
                     description=description or "", per_part=per_part,
                     insert=insert or "learned",
                     record=bool(root.boolean("record", default=False)),
                     unbook_after=unbook_after)
