"""Demonstration files: robomimic's HDF5 layout, written and read with h5py (no robomimic).

```
data                       attrs: schema, task, tree, suite, parts, skills, failure_codes,
                                  param_spaces, triggers, code (JSON), total (decisions)
data/demo_<k>              attrs: num_samples (decisions), seed, trial, policy, success,
                                  truly_assembled, result_reason, faults, failures,
                                  recoveries (JSON where not a scalar)
data/demo_<k>/obs/<key>    one row per arbiter decision (keys and shapes: arch_bt.demo.schema)
data/demo_<k>/actions      (T, 2) int64: skill index, part index (N = no part)
data/demo_<k>/params       (T, P) float64, params_mask (T, P): the primitive's continuous params
data/demo_<k>/outcome      (T,) int8: 1 success, 0 failure, -1 halted / not run
data/demo_<k>/rewards      (T,) 1.0 at the last decision of a successful episode, else 0
data/demo_<k>/dones        (T,) 1 at the last decision
data/demo_<k>/option_key, decision_reason, outcome_reason   (T,) strings
data/demo_<k>/tick         (T,) control tick of the decision
data/demo_<k>/lowdim/<key> one row per control tick (125 Hz): t, joint_pos, ee_pose (xyz +
                           quaternion xyzw), ee_twist (measured, world frame), wrench,
                           gripper_width, joint_cmd (commanded joint targets), gripper_cmd
                           (commanded width, force)
mask/<split>               names of the demos in a split ("successful", "recovery")
```
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arch_bt.demo.recorder import EpisodeDemo, stack_steps
from arch_bt.demo.schema import FAILURE_CODES, OBS_KEYS, PARAM_SPACES, TRIGGERS, Vocabulary
from arch_bt.errors import InputError

DEMO_SCHEMA = "arch-bt/demo/1"


class DemoFileError(InputError):
    """A demonstration file that cannot be used (missing, not HDF5, wrong schema, mismatch)."""


def _h5py():
    import h5py  # only where demonstrations are written or read

    return h5py


def _str_array(values: list[str]) -> np.ndarray:
    """Variable-length UTF-8 strings (an empty list too: h5py cannot infer its type); a str
    subclass (a Reason member) is stored as its plain string."""
    return np.array([str(v) for v in values], dtype=_h5py().string_dtype("utf-8"))


def _attr(v: Any, scalars: tuple[type, ...]) -> Any:
    """An attribute value: a scalar as it is, anything else as JSON. A string is stored as the
    plain string (h5py cannot store a str subclass such as a Reason member)."""
    if isinstance(v, str):
        return str(v)
    return v if isinstance(v, scalars) else json.dumps(v)


def write_demos(path: str | Path, episodes: list[EpisodeDemo], file_attrs: dict[str, Any],
                append: bool = False) -> int:
    """Write (or append) episodes; returns the number of demos in the file afterwards. All
    episodes of a file share one vocabulary (appending another task's episodes is refused)."""
    h5py = _h5py()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not episodes and not (append and path.exists()):
        raise DemoFileError(f"{path}: no episodes to write")
    mode = "a" if append and path.exists() else "w"
    with h5py.File(path, mode) as f:
        data = f.require_group("data")
        vocab = episodes[0].vocab if episodes else None
        if mode == "a":
            have = Vocabulary(tuple(json.loads(data.attrs["parts"])),
                              tuple(json.loads(data.attrs["skills"])))
            for e in episodes:
                if e.vocab != have:
                    raise DemoFileError(f"{path}: appending episodes with parts {e.vocab.parts} "
                                        f"and skills {e.vocab.skills} to a file of {have.parts}"
                                        f" / {have.skills}")
        else:
            assert vocab is not None
            data.attrs["schema"] = DEMO_SCHEMA
            data.attrs["parts"] = json.dumps(list(vocab.parts))
            data.attrs["skills"] = json.dumps(list(vocab.skills))
            data.attrs["failure_codes"] = json.dumps(list(FAILURE_CODES))
            data.attrs["triggers"] = json.dumps(list(TRIGGERS))
            data.attrs["param_spaces"] = json.dumps({k: list(v.names)
                                                     for k, v in PARAM_SPACES.items()})
            for k, v in file_attrs.items():
                data.attrs[k] = _attr(v, (str, int, float))
        k0 = len([k for k in data if k.startswith("demo_")])
        for j, ep in enumerate(episodes):
            g = data.create_group(f"demo_{k0 + j}")
            _write_episode(g, ep)
        return _finish(f)


def _lowdim_dataset(group: Any, key: str, v: np.ndarray) -> None:
    """Low-level rows in float32 (sensor precision; the file stays small), time in float64."""
    v = np.asarray(v)
    if key != "t" and v.dtype == np.float64:
        v = v.astype(np.float32)
    group.create_dataset(key, data=v, compression="gzip", compression_opts=4)


def _finish(f: Any) -> int:
    """Totals and masks after demos were added; returns the number of demos."""
    data = f["data"]
    names = sorted((k for k in data if k.startswith("demo_")), key=lambda s: int(s[5:]))
    data.attrs["total"] = sum(int(data[k].attrs["num_samples"]) for k in names)
    if "mask" in f:
        del f["mask"]
    mask = f.create_group("mask")
    ok = [n for n in names if bool(data[n].attrs["success"])]
    rec = [n for n in names if int(data[n].attrs["recoveries"]) > 0]
    mask.create_dataset("successful", data=_str_array(ok))
    mask.create_dataset("recovery", data=_str_array(rec))
    return len(names)


def merge_demo_files(out: str | Path, files: list[Path], append: bool = False) -> int:
    """Copy the demos of ``files`` (in order) into ``out``; their vocabularies must agree."""
    h5py = _h5py()
    out = Path(out)
    if not files:
        raise DemoFileError(f"{out}: no demonstration files to merge")
    out.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(out, "a" if append and out.exists() else "w") as f:
        for src_path in files:
            with h5py.File(src_path, "r") as src:
                sdata = src["data"]
                if "data" not in f:
                    d = f.create_group("data")
                    for k, v in sdata.attrs.items():
                        d.attrs[k] = v
                data = f["data"]
                for key in ("parts", "skills"):
                    if data.attrs[key] != sdata.attrs[key]:
                        raise DemoFileError(f"{src_path}: {key} {sdata.attrs[key]} differ from "
                                            f"{out}'s {data.attrs[key]}")
                k = len([n for n in data if n.startswith("demo_")])
                for name in sorted((n for n in sdata if n.startswith("demo_")),
                                   key=lambda s: int(s[5:])):
                    dst = f"demo_{k}"
                    src.copy(sdata[name], data, name=dst)
                    low = data[dst]["lowdim"]
                    for key in list(low):
                        if key != "t" and low[key].dtype == np.float64:
                            v = low[key][()]
                            del low[key]
                            _lowdim_dataset(low, key, v)
                    k += 1
        return _finish(f)


def _write_episode(g: Any, ep: EpisodeDemo) -> None:
    steps = ep.steps
    T = len(steps)
    obs = g.create_group("obs")
    for k, v in stack_steps(steps, ep.vocab).items():
        obs.create_dataset(k, data=v)
    g.create_dataset("actions", data=np.array([[s.skill, s.part] for s in steps], np.int64
                                              ).reshape(T, 2))
    g.create_dataset("params", data=np.array([s.params for s in steps]).reshape(T, -1))
    g.create_dataset("params_mask", data=np.array([s.params_mask for s in steps]).reshape(T, -1))
    g.create_dataset("outcome", data=np.array([s.outcome for s in steps], np.int8))
    g.create_dataset("tick", data=np.array([s.tick for s in steps], np.int64))
    success = bool(ep.attrs.get("success", False))
    rewards = np.zeros(T)
    dones = np.zeros(T, np.int64)
    if T:
        dones[-1] = 1
        rewards[-1] = 1.0 if success else 0.0
    g.create_dataset("rewards", data=rewards)
    g.create_dataset("dones", data=dones)
    for name in ("option_key", "decision_reason", "outcome_reason"):
        g.create_dataset(name, data=_str_array([getattr(s, name) for s in steps]))
    low = g.create_group("lowdim")
    for k, v in ep.lowdim.items():
        _lowdim_dataset(low, k, v)
    failures = sum(1 for s in steps if s.outcome == 0)
    recoveries = sum(1 for a, b in zip(steps, steps[1:]) if a.outcome == 0 and b.outcome == 1)
    attrs = {**ep.attrs, "num_samples": T, "failures": failures, "recoveries": recoveries}
    for k, v in attrs.items():
        g.attrs[k] = _attr(v, (str, int, float, bool, np.integer, np.floating))


# --- reading ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DemoEpisode:
    name: str
    attrs: dict[str, Any]
    obs: dict[str, np.ndarray]  # per decision (T first)
    actions: np.ndarray  # (T, 2)
    params: np.ndarray  # (T, P)
    params_mask: np.ndarray  # (T, P)
    outcome: np.ndarray  # (T,)
    option_key: tuple[str, ...]
    decision_reason: tuple[str, ...]
    outcome_reason: tuple[str, ...]
    lowdim: dict[str, np.ndarray]

    def __len__(self) -> int:
        return int(self.actions.shape[0])


@dataclass(frozen=True)
class DemoSet:
    path: str
    attrs: dict[str, Any]
    vocab: Vocabulary
    episodes: tuple[DemoEpisode, ...]

    @property
    def sha256(self) -> str:
        import hashlib

        return hashlib.sha256(Path(self.path).read_bytes()).hexdigest()


def _decode(v: Any) -> Any:
    if isinstance(v, bytes):
        v = v.decode("utf-8")
    if isinstance(v, str) and v[:1] in "[{":
        try:
            return json.loads(v)
        except json.JSONDecodeError:
            return v
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_demos(path: str | Path, lowdim: bool = True) -> DemoSet:
    """Read a demonstration file back; a file that is not one is refused with its name."""
    path = Path(path)
    if path.is_dir():
        raise DemoFileError(f"{path}: is a directory; expected a demonstration file (HDF5)")
    if not path.is_file():
        raise DemoFileError(f"{path}: demonstration file not found")
    h5py = _h5py()
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DemoFileError(f"{path}: not an HDF5 file ({e})") from None
    with f:
        if "data" not in f or f["data"].attrs.get("schema") != DEMO_SCHEMA:
            raise DemoFileError(f"{path}: no 'data' group with schema {DEMO_SCHEMA!r}; not an "
                                "ARCH-BT demonstration file")
        data = f["data"]
        attrs = {k: _decode(v) for k, v in data.attrs.items()}
        vocab = Vocabulary(tuple(attrs["parts"]), tuple(attrs["skills"]))
        names = sorted((k for k in data if k.startswith("demo_")), key=lambda s: int(s[5:]))
        eps = []
        for n in names:
            g = data[n]
            missing = [k for k in OBS_KEYS if k not in g["obs"]]
            if missing:
                raise DemoFileError(f"{path}: {n}/obs lacks {', '.join(missing)}")

            def strings(key: str) -> tuple[str, ...]:
                return tuple(x.decode("utf-8") if isinstance(x, bytes) else str(x)
                             for x in g[key][()])
            eps.append(DemoEpisode(
                n, {k: _decode(v) for k, v in g.attrs.items()},
                {k: g["obs"][k][()] for k in OBS_KEYS}, g["actions"][()], g["params"][()],
                g["params_mask"][()], g["outcome"][()], strings("option_key"),
                strings("decision_reason"), strings("outcome_reason"),
                {k: g["lowdim"][k][()] for k in g["lowdim"]} if lowdim else {}))
    return DemoSet(str(path), attrs, vocab, tuple(eps))


def summary_lines(ds: DemoSet) -> list[str]:
    """``arch demo show``: one block per episode."""
    a = ds.attrs
    ok = sum(1 for e in ds.episodes if e.attrs.get("success"))
    rec = sum(1 for e in ds.episodes if int(e.attrs.get("recoveries", 0)) > 0)
    out = [f"{ds.path}: {len(ds.episodes)} episodes of task {a.get('task')!r} "
           f"(suite {a.get('suite')!r}), {a.get('total')} decisions; {ok} successful, "
           f"{rec} with a failure and its recovery",
           f"parts: {', '.join(ds.vocab.parts)}; skills: {', '.join(ds.vocab.skills)}"]
    for e in ds.episodes:
        ea = e.attrs
        out.append(f"{e.name}: seed {ea.get('seed')}, policy {ea.get('policy')}, "
                   f"{'SUCCESS' if ea.get('success') else 'FAILURE'}"
                   + ("" if ea.get("success") else f" ({ea.get('result_reason')})")
                   + f", {len(e)} decisions, {ea.get('failures')} failed, "
                   f"{ea.get('recoveries')} recoveries, "
                   f"{len(e.lowdim.get('t', []))} low-level steps")
        for i in range(len(e)):
            mark = {1: "ok", 0: "FAILED", -1: "-"}[int(e.outcome[i])]
            why = f" ({e.outcome_reason[i]})" if e.outcome_reason[i] else ""
            feas = e.obs["option_feasible"][i]
            s, p = int(e.actions[i, 0]), int(e.actions[i, 1])
            flag = "" if s < 0 or feas[s, p] else " [infeasible when chosen]"
            out.append(f"  {i:2d} {e.option_key[i] or '(gave up)'}: {mark}{why}{flag}")
    return out
