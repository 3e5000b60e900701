"""Assembly tasks: which parts, where they go, in which order (schema ``arch-bt/task/1``).

``load_task(path)`` reads a task file strictly and returns a frozen :class:`TaskSpec`, or raises
one :class:`~arch_bt.errors.ConfigError` listing every problem in the file (and in the workcell
file it names). Nothing here needs a simulator.
"""

from arch_bt.tasks.loader import CadRegistry, load_task
from arch_bt.tasks.spec import (
    ORIENTATIONS,
    POSE_ANCHORS,
    PRIMITIVES,
    SCHEMA,
    CadSpec,
    GoalSpec,
    PartSpec,
    TaskQueryError,
    TaskSpec,
    Tolerances,
)

__all__ = [
    "ORIENTATIONS",
    "POSE_ANCHORS",
    "PRIMITIVES",
    "SCHEMA",
    "CadRegistry",
    "CadSpec",
    "GoalSpec",
    "PartSpec",
    "TaskQueryError",
    "TaskSpec",
    "Tolerances",
    "load_task",
]
