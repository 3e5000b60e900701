"""What the robot believes about the world: estimated part poses and the assembly state.

Skills and policies read part poses from a :class:`WorldModel`, never from the simulator
directly. :class:`GroundTruthWorld` reads the backend's true poses (oracles, "true poses"
suites); a perception-backed model (see ``perception/``) implements the same interface and the
configuration chooses which one a run uses. Ground truth is then used only to score.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from arch_bt.backend import Backend
from arch_bt.geometry import Pose


@dataclass
class AssemblyState:
    """Which parts are assembled, and what the gripper holds (the robot's own bookkeeping)."""

    done: set[str] = field(default_factory=set)
    held: str | None = None

    def mark_done(self, part: str) -> None:
        self.done.add(part)

    def mark_undone(self, part: str) -> None:
        self.done.discard(part)


@runtime_checkable
class WorldModel(Protocol):
    source: str  # "ground_truth" or "perception"
    state: AssemblyState

    def part_pose(self, name: str) -> Pose:
        """Current best estimate of a body's pose (part frame, world coordinates)."""

    def refresh(self, names: list[str] | None = None) -> None:
        """Re-estimate (perception) or re-read (ground truth) the given parts, or all."""

    def seen(self, name: str) -> bool:
        """Whether the last refresh observed ``name`` (a camera may not see a part in the hand)."""

    def grasped(self, name: str, tcp_from_part: Pose) -> None:
        """Book ``name`` as held with this grasp (its pose follows the hand from now on)."""

    @property
    def held_pose_uncertainty(self) -> tuple[float, float]:
        """(m, rad): how far the pose of a part in the hand may be off (about p95). Zero for
        ground truth; for an estimate booked at the grasp, the estimate's own error."""

    def assembled(self, name: str, pose: Pose) -> None:
        """INSERT booked ``name`` home: its pose is its goal ``pose`` from now on."""

    def disassembled(self, name: str) -> None:
        """An assembly booking is withdrawn: the part must be found again."""

    def needs_look(self, name: str) -> bool:
        """Whether the robot must look at ``name`` again before acting on its pose."""

    def invalidate(self, names: list[str] | None = None) -> None:
        """Something may have moved these parts: their poses need a new look."""

    def contradicted(self, name: str) -> dict | None:
        """The last check of an assembled part when it contradicted the booking, else None."""

    def camera_checks(self) -> dict[str, dict]:
        """The last camera check of each assembled part (for the trace), contradicting or not;
        empty where nothing checks bookings."""

    def withdraw(self, name: str) -> None:
        """Withdraw the booking of an assembled part its last camera check contradicts."""

    def pose_source(self, name: str) -> str:
        """Where the pose of ``name`` comes from ("ground_truth", "camera", "hand", ...)."""


class GroundTruthWorld:
    """Poses read from the simulator: for oracles and for suites that say perception is off."""

    source = "ground_truth"

    def __init__(self, backend: Backend, state: AssemblyState | None = None):
        self._backend = backend
        self.state = state if state is not None else AssemblyState()

    def part_pose(self, name: str) -> Pose:
        return self._backend.body_pose(name)

    def refresh(self, names: list[str] | None = None) -> None:
        return None  # always current

    def seen(self, name: str) -> bool:
        return True

    def grasped(self, name: str, tcp_from_part: Pose) -> None:
        self.state.held = name

    @property
    def held_pose_uncertainty(self) -> tuple[float, float]:
        return 0.0, 0.0

    def assembled(self, name: str, pose: Pose) -> None:
        return None  # the simulator knows

    def disassembled(self, name: str) -> None:
        return None

    def needs_look(self, name: str) -> bool:
        return False

    def invalidate(self, names: list[str] | None = None) -> None:
        return None

    def contradicted(self, name: str) -> dict | None:
        return None

    def camera_checks(self) -> dict[str, dict]:
        return {}

    def withdraw(self, name: str) -> None:
        raise ValueError(f"{name!r}: true poses never contradict a booking")

    def pose_source(self, name: str) -> str:
        return "ground_truth"
