"""Exception hierarchy. One root, a few meaningful subclasses.

Configuration errors are *collected*: loaders gather every problem in a file (with its YAML path
and line) and raise one :class:`ConfigError` that lists them all, so a user fixes a file in one go.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


class ArchError(Exception):
    """Root of every error raised on purpose by ARCH-BT."""


@dataclass(frozen=True)
class ConfigIssue:
    """One problem found in a configuration file."""

    file: str
    path: str  # dotted YAML path, e.g. "parts.leg_1.goal.relative_to"; "" for the document
    line: int | None  # 1-based line, when known
    message: str  # what is wrong and what was expected

    def __str__(self) -> str:
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
        key = f" [{self.path}]" if self.path else ""
        return f"{where}{key}: {self.message}"


class InputError(ArchError):
    """A file the user named cannot be used (missing, a directory, empty, truncated, not of its
    kind). The command line answers it like a configuration error: exit 2, one clear line."""


class ConfigError(ArchError):
    """A configuration file (task, workcell, tree, suite) is invalid. Lists every issue."""

    def __init__(self, issues: list[ConfigIssue]):
        if not issues:
            raise ValueError("ConfigError needs at least one issue")
        self.issues = list(issues)
        n = len(self.issues)
        head = f"{n} problem{'s' if n != 1 else ''} in configuration:"
        super().__init__("\n".join([head, *("  " + str(i) for i in self.issues)]))


class GeometryError(ArchError):
    """A CAD part cannot be built from its parameters (or a mesh file cannot be read)."""


class MeshFileError(GeometryError):
    """A mesh file is missing or malformed."""

    def __init__(self, path: Path | str, message: str):
        self.path = str(path)
        super().__init__(f"{path}: {message}")


class BackendError(ArchError):
    """The simulator backend was used incorrectly (unknown body, wrong shape of a command)."""
