"""The ``arch`` command line: ``arch <group> <command> [args]`` or ``arch <command> [args]``.

Commands are registered explicitly in :data:`COMMANDS` (group -> command -> :class:`Command`);
adding one (e.g. ``task render``) is one function that adds its arguments, one that runs it, and
one entry in the table. A :class:`~arch_bt.errors.ConfigError` is printed to stderr and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from arch_bt.errors import ArchError, ConfigError, InputError

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_CONFIG = 2  # also argparse's code for a bad command line


@dataclass(frozen=True)
class Command:
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]  # returns the exit code


# --- task ------------------------------------------------------------------------------------
def _task_file_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="task file (schema arch-bt/task/1)")


def _fmt_xyz(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:+.4f}" for x in v) + ")"


def _task_show(args: argparse.Namespace) -> int:
    from arch_bt.tasks import load_task

    task = load_task(args.file)
    print(f"task {task.name}  ({task.file})")
    if task.description:
        print(f"  {task.description}")
    print(f"workcell {task.workcell.name}  ({task.workcell.file})")
    print()
    rows = [("part", "kind", "placement", "goal", "part frame in world, xyz (m)")]
    for name, p in task.parts.items():
        if p.fixed:
            anchor = f" @ workcell.{p.pose_anchor}" if p.pose_anchor else ""
            rows.append((name, p.cad.kind, "fixed" + anchor, "-",
                         _fmt_xyz(task.fixed_pose(name).position)))
        else:
            assert p.goal is not None
            goal = f"{p.goal.receptacle}.{p.goal.site} depth {p.goal.depth:.4f}"
            if p.goal.yaw_deg:
                goal += f" yaw {p.goal.yaw_deg:g}"
            rows.append((name, p.cad.kind, "spawn " + "/".join(p.orientations), goal,
                         _fmt_xyz(task.goal_pose(name).position)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    print()
    fixed = task.fixed_parts
    print("dependency levels" + (f" (fixed, in place from the start: {', '.join(fixed)})"
                                 if fixed else "") + ":")
    for i, level in enumerate(task.levels):
        print(f"  {i}: {', '.join(level)}")
    if task.edges:
        print("edges (prerequisite -> dependent):")
        for a, b in task.edges:
            print(f"  {a} -> {b}")
    print()
    print("shortest paths (primitives per part, by spawn orientation):")
    for o, prims in task.shortest_paths.items():
        print(f"  {o}: {' '.join(prims)}  ({len(prims)})")
    return EXIT_OK


def _task_validate(args: argparse.Namespace) -> int:
    from arch_bt.tasks import load_task

    task = load_task(args.file)
    print(f"{args.file}: ok (task {task.name!r}, {len(task.parts)} parts, "
          f"{len(task.levels)} levels)")
    return EXIT_OK


def _task_render_args(p: argparse.ArgumentParser) -> None:
    _task_file_arg(p)
    p.add_argument("--out", type=Path, required=True, help="PNG file to write")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial part poses")
    p.add_argument("--height", type=int, default=480, help="panel height in pixels")


def _task_render(args: argparse.Namespace) -> int:
    from arch_bt.backends.render import render_task  # imports the simulator
    from arch_bt.tasks import load_task

    task = load_task(args.file)
    rep = render_task(task, args.out, seed=args.seed, height=args.height)
    print(f"wrote {rep.path} ({rep.size[0]}x{rep.size[1]}): initial poses | goal poses | "
          f"RGB-D camera view; workcell built in {rep.build_seconds:.2f} s, "
          f"rendered in {rep.render_seconds:.2f} s")
    return EXIT_OK


TASK_COMMANDS: dict[str, Command] = {
    "show": Command("print parts, goals, dependency levels and shortest paths",
                    _task_file_arg, _task_show),
    "validate": Command("check a task file; exit 0 if valid, 2 with every problem if not",
                        _task_file_arg, _task_validate),
    "render": Command("render the workcell headless: parts at initial and at goal poses",
                      _task_render_args, _task_render),
}


# --- cad ---------------------------------------------------------------------------------------
def _cad_kinds_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plugin", action="append", default=[], metavar="REF",
                   help="also a plug-in's kinds: a .py file or a module defining cad_kinds() "
                        "(repeatable)")
    p.add_argument("--json", action="store_true", help="the schema as JSON")


def _cad_kinds(args: argparse.Namespace) -> int:
    import json

    from arch_bt.cad.registry import installed_library, kinds_schema, plugin_kinds

    lib = installed_library()
    for ref in args.plugin:
        lib = lib.extended(plugin_kinds(ref, Path.cwd()), f"plug-in {ref!r}")
    schema = kinds_schema(lib.kinds)
    if args.json:
        print(json.dumps(schema, indent=1))
        return EXIT_OK
    for name, k in schema.items():
        print(f"{name}: {k['doc']}" if k["doc"] else name)
        for pname, ps in k["params"].items():
            req = "required" if ps["required"] else f"default {ps['default']!r}"
            extra = [x for x in (ps["range"] and f"range {ps['range']}",
                                 ps["choices"] and f"one of {', '.join(map(str, ps['choices']))}",
                                 ps["doc"]) if x]
            print(f"  {pname} ({ps['type']}, {req})" + (": " + "; ".join(extra) if extra else ""))
    return EXIT_OK


CAD_COMMANDS: dict[str, Command] = {
    "kinds": Command("list every CAD kind a task file can name, with its parameters",
                     _cad_kinds_args, _cad_kinds),
}


# --- tree / trace (the tree engine) ------------------------------------------------------------
def default_skill_registry():
    """Every shipped primitive: MOVE, GRASP, PLACE, REORIENT and INSERT (skills.library)."""
    from skills.library import default_skills

    return default_skills()


def _engine(task_path: Path | None):
    from arch_bt.engine import Engine
    from arch_bt.tasks import load_task

    engine = Engine(default_skill_registry())
    task = load_task(task_path) if task_path is not None else None
    return engine, task


def _tree_file_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="tree file (schema arch-bt/tree/1)")
    p.add_argument("--task", type=Path, default=None,
                   help="task file to check against (default: the tree file's `task:`)")


def _tree_validate(args: argparse.Namespace) -> int:
    engine, task = _engine(args.task)
    tree = engine.load(args.file, task=task)
    t = tree.task
    print(f"{args.file}: ok (tree {tree.name!r}, {tree.count()} nodes as written"
          f"{', task ' + repr(t.name) if t is not None else ''}"
          f"{', includes ' + ', '.join(Path(i).name for i in tree.includes) if tree.includes else ''})")
    return EXIT_OK


def _tree_show_args(p: argparse.ArgumentParser) -> None:
    _tree_file_args(p)
    p.add_argument("--graph", type=Path, default=None,
                   help="also write the tree as Graphviz: .dot, or .svg/.png (needs graphviz)")


def _tree_show(args: argparse.Namespace) -> int:
    from arch_bt.engine.report import dot_from_nodes, tree_nodes, tree_text, write_graph

    engine, task = _engine(args.task)
    tree = engine.load(args.file, task=task)
    built = engine.build(tree)
    print(f"tree {tree.name}  ({tree.file}){'  task ' + tree.task.name if tree.task else ''}")
    if tree.description:
        print(f"  {tree.description}")
    print(f"{len(built)} nodes once for_each is expanded:")
    print(tree_text(built))
    if args.graph is not None:
        out = write_graph(dot_from_nodes(tree_nodes(built), title=tree.name), args.graph)
        print(f"wrote {out}")
    built.shutdown()
    return EXIT_OK


def _tree_schema_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=None, help="write to this file instead of stdout")


def _tree_schema(args: argparse.Namespace) -> int:
    import json

    from arch_bt.engine import default_node_registry

    text = json.dumps(default_node_registry().json_schema(), indent=2)
    if args.out is None:
        print(text)
    else:
        args.out.write_text(text + "\n")
        print(f"wrote {args.out}")
    return EXIT_OK


def _trace_file_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="episode trace (JSONL, schema arch-bt/trace/1)")


def _trace_show_args(p: argparse.ArgumentParser) -> None:
    _trace_file_arg(p)
    p.add_argument("--graph", type=Path, default=None,
                   help="also write the tree coloured by final status: .dot or .svg/.png")


def _trace_show(args: argparse.Namespace) -> int:
    from arch_bt.engine import read_trace
    from arch_bt.errors import ArchError
    from arch_bt.engine.report import dot_from_nodes, node_stats, show, write_graph

    try:
        trace = read_trace(args.file)
    except ArchError as e:  # missing file, not a trace
        print(str(e), file=sys.stderr)
        return EXIT_CONFIG
    print(show(trace))
    if args.graph is not None:
        out = write_graph(dot_from_nodes(trace.header.get("nodes", []), node_stats(trace),
                                         title=str(trace.header.get("tree_name"))), args.graph)
        print(f"wrote {out}")
    return EXIT_OK


def _trace_summary_args(p: argparse.ArgumentParser) -> None:
    _trace_file_arg(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def _trace_summary(args: argparse.Namespace) -> int:
    import json

    from arch_bt.engine import read_trace
    from arch_bt.errors import ArchError
    from arch_bt.engine.report import format_summary, summary

    try:
        s = summary(read_trace(args.file))
    except ArchError as e:
        print(str(e), file=sys.stderr)
        return EXIT_CONFIG
    print(json.dumps(s, indent=2) if args.json else format_summary(s))
    return EXIT_OK


def _trace_view_args(p: argparse.ArgumentParser) -> None:
    _trace_file_arg(p)
    p.add_argument("--out", type=Path, default=None,
                   help="HTML file to write (default: beside the trace, TRACE.html)")
    p.add_argument("--image", type=Path, default=None,
                   help="camera PNG to show (default: one named like the trace beside it)")


def _trace_view(args: argparse.Namespace) -> int:
    from arch_bt.viewer import write_viewer

    out = args.out or args.file.with_suffix(".html")
    if args.image is not None and not args.image.is_file():
        raise InputError(f"{args.image}: camera image not found; expected a PNG file")
    path = write_viewer(args.file, out, image=args.image)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB); open it in a browser")
    return EXIT_OK


def _trace_follow_args(p: argparse.ArgumentParser) -> None:
    _trace_file_arg(p)
    p.add_argument("--once", action="store_true", help="draw the current state once and exit")
    p.add_argument("--interval", type=float, default=0.5, help="seconds between re-reads")
    p.add_argument("--timeout", type=float, default=None,
                   help="stop after this many seconds even if the trial has not ended")


def _trace_follow(args: argparse.Namespace) -> int:
    from arch_bt.viewer.follow import follow

    if args.interval <= 0:
        print("--interval must be positive", file=sys.stderr)
        return EXIT_CONFIG
    try:
        follow(args.file, once=args.once, interval=args.interval, timeout=args.timeout)
    except KeyboardInterrupt:
        return EXIT_OK
    return EXIT_OK


TREE_COMMANDS: dict[str, Command] = {
    "validate": Command("check a tree file (and its subtrees) against the node, skill and "
                        "condition registries and its task; exit 2 listing every problem",
                        _tree_file_args, _tree_validate),
    "show": Command("print the tree as built (for_each expanded); optionally write Graphviz",
                    _tree_show_args, _tree_show),
    "schema": Command("print the JSON Schema of tree files, generated from the node registry",
                      _tree_schema_args, _tree_schema),
}

TRACE_COMMANDS: dict[str, Command] = {
    "show": Command("the tree with final statuses and counts, the primitive timeline, the "
                    "arbiter decisions and the failures with reasons", _trace_show_args,
                    _trace_show),
    "summary": Command("one episode in a few lines (or --json)", _trace_summary_args,
                       _trace_summary),
    "view": Command("write one self-contained HTML page of the trace: the tree coloured at a "
                    "scrubbed time, the primitive timeline, the decisions, plots, failures",
                    _trace_view_args, _trace_view),
    "follow": Command("watch a running trial: the tree with statuses, the primitive running "
                      "now and the last decisions, redrawn as the trace grows",
                      _trace_follow_args, _trace_follow),
}

#: group -> (help, commands)
# --- run ---------------------------------------------------------------------------------------
def _run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("suite", type=Path, help="suite file (schema arch-bt/suite/1)")
    p.add_argument("--workers", type=int, default=1, help="parallel trial processes")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run on a Ray cluster ('auto', an address, or 'local' to start one)")
    p.add_argument("--ray-tmp", type=Path, default=None,
                   help="session folder of a Ray cluster started with --ray local "
                        "(default OUT/ray)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/<suite>)")
    p.add_argument("--resume", action="store_true",
                   help="skip trials already finished in --out by the same suite, files and "
                        "code (others are re-run)")
    p.add_argument("--trials", type=int, default=None, help="override the suite's trial count")
    p.add_argument("--seed", type=int, default=None,
                   help="override the suite's first seed (e.g. to extend a run on new seeds)")
    p.add_argument("--only", default=None, metavar="I,J-K,...",
                   help="run only these trial indices (0-based, as in trials/trial_NNNN.json; "
                        "J-K: J to K inclusive), e.g. to replay a failed trial or one part's "
                        "trials")
    p.add_argument("--isolate", action="store_true",
                   help="run every trial in a fresh process, so that each record is independent "
                        "of the trials run before it and a later --only replay reproduces it "
                        "(costs the imports, a few seconds a trial)")
    p.add_argument("--check", action="store_true",
                   help="only load and validate the suite, its task, tree, policy options and "
                        "checkpoints (exit 0, or 2 with every problem); run nothing")


def _parse_only(text: str | None, total: int) -> list[int] | str | None:
    """The --only trial indices, or an error message."""
    if text is None:
        return None
    idx: list[int] = []
    try:
        for t in (t.strip() for t in text.split(",")):
            if not t:
                continue
            lo, sep, hi = t.partition("-")
            if sep and lo.strip() and hi.strip():
                a, b = int(lo), int(hi)
                if b < a:
                    return f"--only: a range goes up (J-K with J <= K), got {t!r}"
                idx.extend(range(a, b + 1))
            else:
                idx.append(int(t))
    except ValueError:
        return f"--only: expected comma-separated trial indices or ranges J-K, got {text!r}"
    bad = [i for i in idx if not 0 <= i < total]
    if not idx or bad:
        return f"--only: trial indices must be in 0..{total - 1}, got {text!r}"
    return idx


def _run_suite(args: argparse.Namespace) -> int:
    import dataclasses
    import logging

    from arch_bt.suite.episode import run_trial, suite_parts, check_suite
    from arch_bt.suite.report import build_report, write_report
    from arch_bt.suite.runner import machine_info, run_suite
    from arch_bt.suite.spec import load_suite

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("arch_bt.suite").setLevel(logging.INFO)  # not every library's chatter
    suite = load_suite(args.suite)
    check_suite(suite)
    if args.check:
        print(f"{args.suite}: suite {suite.name!r} is valid ({suite.total_trials} trials, task "
              f"{suite.task.name}, tree {suite.tree.name}, policy {suite.policy.name})")
        return EXIT_OK
    if args.trials is not None:
        if args.trials < 1:
            print("--trials must be at least 1", file=sys.stderr)
            return EXIT_CONFIG
        suite = dataclasses.replace(suite, trials=args.trials)
    if args.seed is not None:
        suite = dataclasses.replace(suite, seed=args.seed)
    if args.workers < 1:
        print("--workers must be at least 1", file=sys.stderr)
        return EXIT_CONFIG
    only = _parse_only(args.only, suite.total_trials)
    if isinstance(only, str):
        print(only, file=sys.stderr)
        return EXIT_CONFIG
    if args.isolate and args.ray is not None:
        print("--isolate runs trials in fresh local processes; it cannot be used with --ray",
              file=sys.stderr)
        return EXIT_CONFIG
    out = args.out or Path("runs") / suite.name
    import signal

    # a terminated run stops its worker processes too (finished trials stay: --resume)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    records = run_suite(suite, out, run_trial, workers=args.workers, resume=args.resume,
                        ray_address=args.ray, ray_temp_dir=args.ray_tmp, isolate=args.isolate,
                        only=only)
    report = build_report(suite, records, suite_parts(suite), machine_info(), out=out)
    paths = write_report(out, report)
    s = report["summary"]
    print(f"suite {suite.name}: {s['trials']} trials, SR {100 * s['sr']:.1f} %, SPL "
          f"{s['spl']:.3f}, errors {s['errors']}, sim/wall {s['real_time_factor']:.1f}x")
    print(f"wrote {paths['json']}, {paths['md']}, {paths['html']}")
    return EXIT_OK


# --- demo ---------------------------------------------------------------------------------------
def _demo_record_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("suite", type=Path, help="suite file: task, tree, seeds, faults, perception")
    p.add_argument("--policy", default=None,
                   help="demonstrator: oracle (privileged) or keyboard (a numeric menu on stdin); "
                        "default: the suite's policy")
    p.add_argument("--out", type=Path, required=True, help="demonstration file (.hdf5)")
    p.add_argument("--trials", type=int, default=None, help="override the suite's trial count")
    p.add_argument("--check", action="store_true",
                   help="only load and validate the suite, its task, tree, policy options and "
                        "checkpoints (exit 0, or 2 with every problem); run nothing")
    p.add_argument("--workers", type=int, default=1, help="parallel trial processes")
    p.add_argument("--append", action="store_true", help="add the episodes to an existing file")
    p.add_argument("--resume", action="store_true",
                   help="keep the trials already finished in the work folder")
    p.add_argument("--work", type=Path, default=None,
                   help="folder for the trials' traces and records (default runs/demo_<suite>)")


def _demo_record(args: argparse.Namespace) -> int:
    import dataclasses
    import logging

    from arch_bt.demo.hdf5 import merge_demo_files, read_demos, summary_lines
    from arch_bt.suite.episode import check_suite, run_trial
    from arch_bt.suite.runner import run_suite
    from arch_bt.suite.spec import PolicySpec, load_suite

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    suite = load_suite(args.suite)
    if args.policy is not None:
        suite = dataclasses.replace(suite, policy=PolicySpec(args.policy))
    if args.trials is not None:
        if args.trials < 1:
            print("--trials must be at least 1", file=sys.stderr)
            return EXIT_CONFIG
        suite = dataclasses.replace(suite, trials=args.trials)
    if suite.policy.name == "keyboard" and args.workers != 1:
        print("--policy keyboard needs --workers 1 (one person, one terminal)", file=sys.stderr)
        return EXIT_CONFIG
    check_suite(suite)
    if args.check:
        print(f"{args.suite}: suite {suite.name!r} is valid ({suite.total_trials} trials, "
              f"demonstrator {suite.policy.name}); nothing recorded")
        return EXIT_OK
    suite = dataclasses.replace(suite, record=True)
    work = args.work or Path("runs") / f"demo_{suite.name}"
    import signal

    # a terminated recording stops its worker processes too (finished trials stay: --resume)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    records = run_suite(suite, work, run_trial, workers=args.workers, resume=args.resume)
    crashed = [r for r in records if r.error]
    for r in crashed:
        print(f"trial {r.trial} (seed {r.seed}) crashed; not recorded:\n{r.error}",
              file=sys.stderr)
    files = [Path(r.extra["demo"]) for r in sorted(records, key=lambda r: r.trial)
             if not r.error and "demo" in r.extra]
    n = merge_demo_files(args.out, files, append=args.append)
    print("\n".join(summary_lines(read_demos(args.out, lowdim=False))[:2]))
    print(f"wrote {args.out}: {n} episodes")
    return EXIT_OK if not crashed else EXIT_ERROR


def _demo_show_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="demonstration file (.hdf5)")


def _demo_show(args: argparse.Namespace) -> int:
    from arch_bt.demo.hdf5 import read_demos, summary_lines

    print("\n".join(summary_lines(read_demos(args.file))))
    return EXIT_OK


DEMO_COMMANDS = {
    "record": Command("record demonstrations (every arbiter decision, and the low-level stream) "
                      "from a suite's trials into a robomimic-layout HDF5 file",
                      _demo_record_args, _demo_record),
    "show": Command("summarise each episode of a demonstration file: decisions, success, "
                    "failures, recoveries", _demo_show_args, _demo_show),
}


# --- train (the learned arbiter: arch_dit, torch) -----------------------------------------------
def _train_arbiter_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", type=Path, nargs="+", help="demonstration file(s) (.hdf5)")
    p.add_argument("--out", type=Path, required=True, help="checkpoint (.pt); sidecar beside it")
    p.add_argument("--config", type=Path, default=None, help="training config (YAML)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config value (e.g. --set epochs=200)")
    p.add_argument("--logdir", type=Path, default=None, help="TensorBoard log folder")


def _train_arbiter(args: argparse.Namespace) -> int:
    from arch_dit.train import train_from_cli

    return train_from_cli(args)


TRAIN_COMMANDS = {
    "arbiter": Command("train the DiT arbiter from demonstrations (fixed seed, deterministic)",
                       _train_arbiter_args, _train_arbiter),
}


# --- perceive (perception/, imported lazily) -------------------------------------------------
def _perceive_args(p: argparse.ArgumentParser) -> None:
    _task_file_arg(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the initial part poses")
    p.add_argument("--out", type=Path, required=True, help="PNG with the estimated poses")
    p.add_argument("--ideal", action="store_true", help="exact depth and masks (no noise)")


def _perceive(args: argparse.Namespace) -> int:
    from perception.cli import perceive  # imports the simulator, open3d and torch

    return perceive(args.file, args.seed, args.out, ideal=args.ideal)


#: top-level command -> Command; group -> (help, command -> Command)
COMMANDS: dict[str, Command | tuple[str, dict[str, Command]]] = {
    "task": ("task files", TASK_COMMANDS),
    "cad": ("CAD part kinds", CAD_COMMANDS),
    "tree": ("behaviour-tree files", TREE_COMMANDS),
    "trace": ("episode traces", TRACE_COMMANDS),
    "demo": ("demonstrations for the learned arbiter", DEMO_COMMANDS),
    "train": ("train learned components", TRAIN_COMMANDS),
    "run": Command("run a scenario suite: trials in parallel, traces, JSON/Markdown/HTML report",
                   _run_args, _run_suite),
    "perceive": Command("render a task's scene, estimate every part's pose, draw them over the "
                        "camera image", _perceive_args, _perceive),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="arch", description="ARCH-BT command line")
    groups = parser.add_subparsers(dest="group", metavar="GROUP", required=True)
    for gname, entry in COMMANDS.items():
        if isinstance(entry, Command):
            cp = groups.add_parser(gname, help=entry.help, description=entry.help)
            entry.add_arguments(cp)
            cp.set_defaults(_run=entry.run)
            continue
        ghelp, commands = entry
        gp = groups.add_parser(gname, help=ghelp, description=ghelp)
        sub = gp.add_subparsers(dest="command", metavar="COMMAND", required=True)
        for cname, cmd in commands.items():
            cp = sub.add_parser(cname, help=cmd.help, description=cmd.help)
            cmd.add_arguments(cp)
            cp.set_defaults(_run=cmd.run)
    return parser


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output(path: Path, folder: bool = False) -> None:
    """Refuse, before any work is done, an output that cannot be written: a file where a folder
    is wanted or the reverse, a missing folder for a file, no write permission."""
    import tempfile

    def probe(folder_: Path) -> bool:  # permissions alone say yes to root, and to /proc
        try:
            with tempfile.TemporaryFile(dir=folder_):
                return True
        except OSError:
            return False

    if folder:
        if path.exists() and not path.is_dir():
            raise InputError(f"{path}: exists and is not a folder; expected an output folder")
        base = _nearest_existing(path)
        if not base.is_dir() or not probe(base):
            raise InputError(f"{path}: cannot create it ({base} is not a writable folder)")
        return
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected an output file")
    parent = path.absolute().parent
    if not parent.is_dir():
        raise InputError(f"{path}: its folder {parent} does not exist")
    if not probe(parent):
        raise InputError(f"{path}: cannot write into {parent}")


#: commands whose --out is a folder (every other --out is a file)
_FOLDER_OUTPUTS = {"run"}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        out = getattr(args, "out", None)
        if isinstance(out, Path):
            check_output(out, folder=args.group in _FOLDER_OUTPUTS)
        logdir = getattr(args, "logdir", None)
        if isinstance(logdir, Path):
            check_output(logdir, folder=True)
        return args._run(args)
    except ConfigError as e:
        print(str(e), file=sys.stderr)
        return EXIT_CONFIG
    except InputError as e:  # a file it was given cannot be used
        print(f"error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    except ArchError as e:  # an expected error: its message, no traceback
        print(f"error: {e}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as e:  # a path the user gave that cannot be read or written
        where = e.filename if e.filename is not None else ""
        print(f"error: {where}{': ' if where else ''}{e.strerror or e}", file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
