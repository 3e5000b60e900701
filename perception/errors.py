"""Errors raised on purpose by the perception package (all are :class:`ArchError`)."""

from __future__ import annotations

from arch_bt.errors import ArchError


class PerceptionConfigError(ArchError, ValueError):
    """A perception configuration value is out of range or of the wrong kind."""


class PartNotPerceived(ArchError, LookupError):
    """A pose was asked for a part that perception has no estimate of (never seen, or unknown)."""


__all__ = ["PerceptionConfigError", "PartNotPerceived"]
