"""PartGeometry: everything the engine needs to know about one part's shape, in metres.

Why one object: the simulator (collision pieces, inertia), the planner (sites, symmetry, grasp
width) and the renderer (visual mesh) must all see the same geometry, built once.

Site conventions (names are used by the rest of the engine):
- ``tip``: centre of the insertion end face (the part frame has +z up in its goal pose, the
  insertion end is at -z); identity rotation.
- ``grasp``: centre of the graspable section, identity rotation, fingers close along part x;
  the finger span is :attr:`PartGeometry.grasp_width`.
- ``hole_<shape>`` / ``socket_<i>`` / ``socket``: centre of a hole's opening, z pointing out of
  the opening; ``top``: centre of a leg's top face.
A goal pose is ``receptacle_pose @ site @ Pose((0, 0, -depth)) @ part.sites["tip"].inverse()``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from arch_bt.cad.mesh import TriMesh, merge_meshes
from arch_bt.errors import GeometryError
from arch_bt.geometry import Pose, matrix_to_quat


@dataclass(frozen=True, eq=False)
class PartGeometry:
    """Shape of one part in its own frame (metres)."""

    name: str
    solids: tuple[TriMesh, ...]  # closed shells; the visual mesh is their union
    collision: tuple[np.ndarray, ...]  # (K,3) vertices of one convex piece each
    static_trimesh: bool = False  # collide as the trimesh of `solids` (fixed bodies only)
    analytic_volume: float | None = None  # m^3, from the construction (profile area x length)
    sites: Mapping[str, Pose] = field(default_factory=dict)
    z_symmetry_order: int = 1  # rotational symmetry about part z; 0 = continuous
    flip_symmetric: bool = False  # symmetric under 180 deg about a horizontal part axis:
    flip_axis_deg: float = 0.0  # ... at this angle from part x (about z), through the origin
    grasp_width: float | None = None  # m across the fingers at `grasp`; None if never picked

    def __post_init__(self) -> None:
        if not self.solids:
            raise GeometryError(f"part {self.name!r}: needs at least one solid")
        if not self.collision and not self.static_trimesh:
            raise GeometryError(f"part {self.name!r}: needs collision pieces or static_trimesh")
        pieces = []
        for i, c in enumerate(self.collision):
            a = np.array(c, dtype=np.float64)
            if a.ndim != 2 or a.shape[1] != 3 or len(a) < 4:
                raise GeometryError(f"part {self.name!r}: collision piece {i} must be (K>=4,3)")
            a.flags.writeable = False
            pieces.append(a)
        object.__setattr__(self, "solids", tuple(self.solids))
        object.__setattr__(self, "collision", tuple(pieces))
        object.__setattr__(self, "sites", MappingProxyType(dict(self.sites)))
        if self.z_symmetry_order < 0:
            raise GeometryError(f"part {self.name!r}: z_symmetry_order must be >= 0")

    @property
    def flip(self) -> Pose | None:
        """The part-frame half turn that maps the shape onto itself (None: none does): the same
        object upside down, whatever its frame says."""
        if not self.flip_symmetric:
            return None
        a = math.radians(self.flip_axis_deg)
        return Pose((0.0, 0.0, 0.0), (math.cos(a), math.sin(a), 0.0, 0.0))

    def rotation_error(self, Ra: np.ndarray, Rb: np.ndarray) -> float:
        """Angle (rad) between two orientations of this part modulo its symmetry."""
        from arch_bt.geometry import symmetric_rotation_angle

        return symmetric_rotation_angle(Ra, Rb, self.z_symmetry_order,
                                        None if self.flip is None else self.flip.rotation)

    def volume(self) -> float:
        """Volume of the closed solids (m^3)."""
        return float(sum(s.volume() for s in self.solids))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        los, his = zip(*(s.bounds() for s in self.solids))
        return np.min(los, axis=0), np.max(his, axis=0)

    def visual_mesh(self) -> TriMesh:
        return merge_meshes(self.solids)

    def mass_properties(
        self, density_kg_m3: float
    ) -> tuple[float, np.ndarray, np.ndarray, tuple[float, float, float, float]]:
        """(mass kg, com (3,), principal inertia (3,) kg m^2, principal axes quat xyzw).

        Computed from the closed solids, so a hole or a notch moves the centre of mass exactly as
        the real part does. The quaternion rotates the principal frame into the part frame.
        """
        if density_kg_m3 <= 0:
            raise GeometryError(f"density must be positive, got {density_kg_m3}")
        vol, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
        for s in self.solids:
            v, f1, f2 = s.covariance()
            vol, first, second = vol + v, first + f1, second + f2
        if vol <= 0:
            raise GeometryError(f"part {self.name!r}: solids have non-positive volume {vol}")
        com = first / vol
        cov = (second - vol * np.outer(com, com)) * density_kg_m3  # about the com
        inertia = np.trace(cov) * np.eye(3) - cov
        evals, evecs = np.linalg.eigh(inertia)
        if np.linalg.det(evecs) < 0:
            evecs[:, 2] *= -1
        q = matrix_to_quat(evecs)
        return vol * density_kg_m3, com, evals, tuple(float(x) for x in q)
