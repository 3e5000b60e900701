"""Initial part poses: inside the grasp region, non-overlapping, resting on the table, seeded."""

import numpy as np
import pytest

from arch_bt.spawn import SpawnError, SpawnItem, footprint, resting_pose, sample_placements
from arch_bt.workcell import Region

PEG = np.array([[x, y, z] for x in (-0.0175, 0.0175) for y in (-0.0165, 0.0165) for z in (-0.05, 0.05)])
REGION = Region((0.48, -0.28), (0.30, 0.24))


@pytest.mark.parametrize("orientation,height", [("upright", 0.05), ("side", 0.0165)])
def test_resting_pose_puts_lowest_point_on_the_table(orientation, height):
    pose = resting_pose(PEG, orientation, (0.4, -0.2), yaw=0.3, drop_height=0.0)
    z = pose.transform_points(PEG)[:, 2]
    assert z.min() == pytest.approx(0.0, abs=1e-12)
    assert pose.position[2] == pytest.approx(height, abs=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_nine_pegs_fit_without_overlap_inside_the_region(seed):
    items = [SpawnItem(f"p{i}", PEG, ("upright", "side")) for i in range(9)]
    placements = sample_placements(items, REGION, np.random.default_rng(seed))
    fps = [footprint(PEG, pl.pose) for pl in placements]
    for fp in fps:
        assert np.all(fp >= REGION.lo - 1e-9) and np.all(fp <= REGION.hi + 1e-9)
    from arch_bt.cad.polygon import convex_overlap

    for i in range(len(fps)):
        for j in range(i):
            assert not convex_overlap(fps[i], fps[j], tol=-0.012 + 1e-9)


def test_same_seed_same_placements():
    items = [SpawnItem(f"p{i}", PEG, ("upright", "side")) for i in range(4)]
    a = sample_placements(items, REGION, np.random.default_rng(7))
    b = sample_placements(items, REGION, np.random.default_rng(7))
    assert a == b


def test_too_many_parts_is_a_clear_error():
    items = [SpawnItem(f"p{i}", PEG, ("side",)) for i in range(40)]
    with pytest.raises(SpawnError, match="could not place 40 parts"):
        sample_placements(items, REGION, np.random.default_rng(0), restarts=3)
