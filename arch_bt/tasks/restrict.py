"""A task reduced to some of its movable parts (FMB per-object suites spawn one peg alone)."""

from __future__ import annotations

from dataclasses import replace
from types import MappingProxyType

from arch_bt.tasks.spec import TaskQueryError, TaskSpec


def restrict_task(task: TaskSpec, parts: tuple[str, ...] | list[str]) -> TaskSpec:
    """Keep the fixed parts and only ``parts`` of the movable ones. Every prerequisite of a kept
    part must be kept too (a Stool foot cannot be assembled without its leg)."""
    keep = set(parts)
    unknown = sorted(keep - set(task.movable_parts))
    if unknown:
        raise TaskQueryError(f"not movable parts of {task.name!r}: {', '.join(unknown)}; "
                             f"movable parts: {', '.join(task.movable_parts)}")
    missing = sorted({a for a, b in task.edges if b in keep and a not in keep})
    if missing:
        raise TaskQueryError(f"restricting {task.name!r} to {', '.join(sorted(keep))} drops "
                             f"their prerequisites: {', '.join(missing)}")
    kept = {n: p for n, p in task.parts.items() if p.fixed or n in keep}
    levels = tuple(lv for lv in (tuple(n for n in level if n in keep) for level in task.levels)
                   if lv)
    return replace(
        task,
        parts=MappingProxyType(kept),
        order=tuple(n for n in task.order if n in keep),
        levels=levels,
        edges=tuple((a, b) for a, b in task.edges if b in keep),
        _geometries=MappingProxyType({n: g for n, g in task._geometries.items() if n in kept}),
        _poses=MappingProxyType({n: p for n, p in task._poses.items() if n in kept}),
    )
