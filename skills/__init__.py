"""The primitive library: skills that run against an :class:`arch_bt.backend.Backend`."""
