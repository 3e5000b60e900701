"""Parametric CAD for ARCH-BT parts: pure numpy, no simulator imports.

Layers, inner to outer: ``polygon`` (2-D profiles) -> ``decompose`` (exact convex pieces) ->
``mesh`` (closed extrusions) -> ``part`` (PartGeometry) -> builders (``fmb``, ``furniture``,
``importer``) -> ``registry`` (kind name + parameters -> part).
"""

from arch_bt.cad.mesh import TriMesh, box_mesh, convex_prism_vertices, extrude_region
from arch_bt.cad.part import PartGeometry
from arch_bt.cad.registry import CAD_KINDS, build_part, validate_params

__all__ = [
    "CAD_KINDS",
    "PartGeometry",
    "TriMesh",
    "box_mesh",
    "build_part",
    "convex_prism_vertices",
    "extrude_region",
    "validate_params",
]
