"""Simulator bindings of :class:`arch_bt.backend.Backend`. Import them explicitly."""
