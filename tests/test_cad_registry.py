"""Registry of CAD kinds: documented messages without building, round trips, strict registration."""

from __future__ import annotations

from pathlib import Path

import pytest

from arch_bt.cad.fmb import FMB_SHAPES
from arch_bt.cad.registry import (
    CAD_KINDS,
    CadKind,
    PartFactory,
    build_part,
    default_kinds,
    kinds_schema,
    register_kind,
    validate_params,
)
from arch_bt.cad.part import PartGeometry
from arch_bt.errors import GeometryError

FMB_DIR = Path("/work/shared/fmb_cad")


def test_unknown_kind_lists_the_known_ones():
    (msg,) = validate_params("tabel", {})
    assert "unknown CAD kind 'tabel'" in msg
    for k in ("fmb_peg", "fmb_board", "beam_leg", "mesh"):
        assert k in msg


def test_unknown_param_lists_the_accepted_ones():
    (msg,) = validate_params("fmb_peg", {"shape": "star", "lenght_mm": 90})
    assert msg == "fmb_peg: unknown parameter 'lenght_mm'; accepted: shape, length_mm"


def test_wrong_type_missing_and_out_of_range():
    assert validate_params("fmb_peg", {"shape": "star", "length_mm": "long"}) == [
        "fmb_peg.length_mm: expected float, got str ('long')"
    ]
    assert validate_params("fmb_peg", {}) == ["fmb_peg: missing required parameter 'shape'"]
    assert validate_params("fmb_board", {"clearance_mm": 7.5}) == [
        "fmb_board.clearance_mm: 7.5 is out of range [0, 5)"
    ]
    assert validate_params("beam_leg", {"side_mm": True}) == [
        "beam_leg.side_mm: expected float, got bool (True)"
    ]
    assert "is not one of" in validate_params("fmb_peg", {"shape": "hex"})[0]


def test_all_problems_are_reported_together():
    problems = validate_params("beam_foot", {"size_mm": -1.0, "colour": "red", "height_mm": "x"})
    assert len(problems) == 3


def test_ints_are_accepted_for_floats():
    assert validate_params("fmb_board", {"thickness_mm": 40}) == []


def test_invalid_params_do_not_build():
    with pytest.raises(GeometryError, match="unknown parameter"):
        build_part("beam_leg", {"radius_mm": 3.0})


def _example_params(kind: str) -> dict:
    if kind == "fmb_peg":
        return {"shape": "star"}
    if kind == "mesh":
        return {"file": "box.obj", "scale": 0.001}
    if kind == "extrusion":
        return {"profile_mm": SQUARE_MM, "length_mm": 60}
    if kind == "extrusion_block":
        return {"profile_mm": SQUARE_MM}
    return {}


SQUARE_MM = [[0, 0], [30, 0], [30, 30], [0, 30]]


@pytest.mark.parametrize("kind", sorted(CAD_KINDS))
def test_build_part_round_trips_every_kind(kind, tmp_path):
    from arch_bt.cad.mesh import box_mesh

    box_mesh((10.0, 10.0, 10.0)).to_obj(tmp_path / "box.obj")
    params = _example_params(kind)
    assert validate_params(kind, params) == []
    factory = PartFactory()
    part = factory.build(kind, params, base_dir=tmp_path)
    assert isinstance(part, PartGeometry) and part.volume() > 0
    assert factory.build(kind, dict(params), base_dir=tmp_path) is part  # cached


def test_every_fmb_shape_builds_through_the_registry():
    for shape in FMB_SHAPES:
        assert build_part("fmb_peg", {"shape": shape}).name == f"fmb_{shape}"


def test_cache_distinguishes_parameters():
    factory = PartFactory()
    a = factory.build("beam_leg", {"length_mm": 100})
    assert factory.build("beam_leg", {"length_mm": 100.0}) is a
    assert factory.build("beam_leg", {"length_mm": 110.0}) is not a


def test_duplicate_registration_raises():
    reg = default_kinds()
    with pytest.raises(GeometryError, match="already registered"):
        register_kind(reg, CadKind("beam_leg", lambda: None))


def test_schema_is_exported():
    schema = kinds_schema()
    assert schema["fmb_peg"]["params"]["shape"]["required"] is True
    assert schema["fmb_board"]["params"]["clearance_mm"]["default"] == 1.5


def test_missing_mesh_file_is_a_mesh_error(tmp_path):
    from arch_bt.errors import MeshFileError

    with pytest.raises(MeshFileError, match="gone.obj"):
        PartFactory().build("mesh", {"file": "gone.obj", "units": "mm"}, base_dir=tmp_path)
