import numpy as np
import pytest

from swarmgen.config import FormationConfig, PathConfig
from swarmgen.flight import centre_path, formation_positions, grid_angle, grid_index, grid_offsets, grid_shape


@pytest.mark.parametrize("n, shape", [(1, (1, 1)), (2, (1, 2)), (4, (2, 2)), (5, (2, 3)),
                                      (7, (3, 3)), (9, (3, 3)), (12, (3, 4)), (16, (4, 4)),
                                      (17, (4, 5)), (25, (5, 5))])
def test_grid_shape_near_square(n, shape):
    rows, cols = grid_shape(n)
    assert (rows, cols) == shape
    assert rows * cols >= n and rows <= cols


def test_grid_shape_partial_and_errors():
    assert grid_shape(16, rows=2) == (2, 8)
    assert grid_shape(10, cols=4) == (3, 4)
    assert grid_shape(6, 2, 3) == (2, 3)
    with pytest.raises(ValueError):
        grid_shape(16, 3, 3)


def test_offsets_4x4():
    off = grid_offsets(16, 4, 4, (8.0, 16.0))
    assert off.shape == (16, 2)
    assert sorted(set(off[:, 0])) == [-12.0, -4.0, 4.0, 12.0]
    assert sorted(set(off[:, 1])) == [-24.0, -8.0, 8.0, 24.0]
    np.testing.assert_array_equal(off.mean(axis=0), [0.0, 0.0])
    # drone i at row i // cols (gy), col i % cols (gx)
    np.testing.assert_array_equal(off[0], [-12.0, -24.0])
    np.testing.assert_array_equal(off[1], [-4.0, -24.0])
    np.testing.assert_array_equal(off[4], [-12.0, -8.0])
    np.testing.assert_array_equal(grid_index(16, 4, 4)[6], [1, 2])


def test_offsets_partial_grid_centred_on_full_grid():
    off = grid_offsets(7, 3, 3, (10.0, 10.0))
    np.testing.assert_array_equal(off[0], [-10.0, -10.0])
    np.testing.assert_array_equal(off[6], [-10.0, 10.0])


def test_grid_really_rotates_about_centre():
    fc = FormationConfig(rotation_rate=12.0, rotation_offset=5.0)
    t = np.array([0.0, 1.0, 2.5, 10.0])
    ang = grid_angle(t, fc)
    np.testing.assert_allclose(np.rad2deg(ang), 5.0 + 12.0 * t)
    centre = centre_path(t, PathConfig())
    off = grid_offsets(16, 4, 4, (8.0, 16.0))
    pos = formation_positions(centre, ang, off)
    assert pos.shape == (4, 16, 3)
    rel = pos - centre[:, None, :]
    np.testing.assert_allclose(rel[..., 2], 0.0)
    # distances to the centre are preserved (rigid rotation)
    np.testing.assert_allclose(np.linalg.norm(rel[..., :2], axis=-1),
                               np.broadcast_to(np.linalg.norm(off, axis=-1), (4, 16)))
    a0 = np.arctan2(rel[:, 0, 1], rel[:, 0, 0])
    np.testing.assert_allclose(np.rad2deg(np.unwrap(a0) - a0[0]), 12.0 * t, atol=1e-9)
    np.testing.assert_allclose(a0[0], np.arctan2(-24.0, -12.0) + np.deg2rad(5.0), atol=1e-12)
