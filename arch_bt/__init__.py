"""ARCH-BT: behaviour-tree orchestration for long-horizon, contact-rich robotic assembly.

The core package (this one) holds configuration, task files, CAD generation, the backend
*interface* and the tree engine. Simulator bindings live in ``arch_bt.backends`` and are only
imported by code that needs them.
"""

__version__ = "0.1.0"
