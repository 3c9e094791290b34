"""BEV maps (swarmgen.render.truth.bev) against an independent top-down ray cast
(tools.raycast.TriangleCaster, rays straight down through every cell centre) of the
scene posed at the frame's time, moving vehicles included; the window's placement and
the label config's checks."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import ConfigError, NeighborhoodConfig, SceneConfig, rng_for
from swarmgen.config.labels import LabelConfig, label_config
from swarmgen.render.truth.bev import TILE, BevRasteriser
from swarmgen.tools.raycast import TriangleCaster

CELL = 0.25


@pytest.fixture(scope="module")
def scene():
    from swarmgen.scene import build_scene

    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)), traffic="moving")
    s = build_scene(cfg, rng_for(6, "scene"))
    assert s.traffic is not None and s.traffic.moving.sum() >= 3
    return s


def _ray_cast(scene, t, origin, shape, cell):
    """(fine, vehicle instance, height) of the first hit of rays straight down from
    500 m through the cell centres of the window (cell (i, j) at origin + (j, i) + 0.5)."""
    verts = scene.part_vertices(t)
    counts = np.array([len(p.faces) for p in scene.parts])
    tri = np.concatenate([v[p.faces] for v, p in zip(verts, scene.parts)])
    caster = TriangleCaster(tri, np.cumsum(counts) - counts, counts, np.array([v.min(0) for v in verts]) - 1e-3,
                            np.array([v.max(0) for v in verts]) + 1e-3, chunk=512)
    Y, X = shape
    ii, jj = np.mgrid[0:Y, 0:X]
    o = np.stack([origin[0] + (jj.ravel() + 0.5) * cell, origin[1] + (ii.ravel() + 0.5) * cell,
                  np.full(ii.size, 500.0)], 1)
    dist, face = caster.cast(o, np.tile([0.0, 0.0, -1.0], (len(o), 1)))
    hit = face >= 0
    f = np.where(hit, face, 0)
    fine = np.concatenate([p.fine for p in scene.parts])[f]
    part = np.repeat(np.arange(len(scene.parts)), counts)[f]
    vehicle_class = scene.classes[[c.name for c in scene.classes].index("vehicle")].id
    inst = np.array([p.instance_id if p.class_id == vehicle_class else 0 for p in scene.parts])[part]
    return (np.where(hit, fine, 0).reshape(Y, X), np.where(hit, inst, 0).reshape(Y, X),
            np.where(hit, 500.0 - dist, -np.inf).reshape(Y, X))


@pytest.mark.parametrize("t", [0.0, 7.5])
def test_cells_equal_a_top_down_ray_cast(scene, t):
    tr = scene.traffic
    raster = BevRasteriser(scene, CELL)
    # a window on a moving vehicle, crossing tile boundaries (40 m = 160 cells > TILE)
    centre = tr.states([t])["position"][0][tr.moving][0, :2]
    origin = raster.origin(centre + 7.0, (40.0, 40.0))
    shape = (160, 160)
    assert shape[0] > TILE
    fine, veh, top = raster.frame(origin, shape, t)
    assert fine.dtype == np.uint8 and veh.dtype == np.uint16 and fine.shape == shape
    want_fine, want_veh, want_top = _ray_cast(scene, t, origin, shape, CELL)
    np.testing.assert_array_equal(fine, want_fine)
    np.testing.assert_array_equal(veh, want_veh)
    ok = np.isfinite(want_top)
    np.testing.assert_array_equal(np.isfinite(top), ok)
    np.testing.assert_allclose(top[ok], want_top[ok], atol=1e-6)
    # the moving vehicles are where the simulation puts them at t
    moving_ids = set(tr.instance_id[tr.moving].tolist())
    assert len(moving_ids & set(np.unique(veh).tolist())) >= 1
    assert len(np.unique(fine)) >= 6  # a varied window: roads, sidewalks, lawns, trees, cars...


def test_moving_vehicles_move_and_static_tiles_are_reused(scene):
    tr = scene.traffic
    raster = BevRasteriser(scene, CELL)
    v = np.flatnonzero(tr.moving)[0]
    iid = tr.instance_id[v]
    centre = tr.states([0.0, 4.0])["position"][:, v, :2].mean(0)
    origin = raster.origin(centre, (64.0, 64.0))
    shape = LabelConfig().bev_shape
    a, b = raster.frame(origin, shape, 0.0), raster.frame(origin, shape, 4.0)
    n_tiles = len(raster._tiles)
    c = raster.frame(origin, shape, 4.0)
    assert len(raster._tiles) == n_tiles  # the static map comes from the tile cache
    for x, y in zip(b, c):
        np.testing.assert_array_equal(x, y)
    for t, maps in ((0.0, a), (4.0, b)):  # its footprint is centred on its box at each time
        i, j = np.nonzero(maps[1] == iid)
        assert len(i) > 40
        foot = origin + (np.c_[j, i].mean(0) + 0.5) * CELL
        assert np.linalg.norm(foot - tr.states([t])["position"][0][v, :2]) < 0.3
    moved = np.linalg.norm(tr.states([4.0])["position"][0][v, :2] - tr.states([0.0])["position"][0][v, :2])
    assert moved > 2.0
    # off the moving vehicles the two times agree
    still = ~np.isin(a[1], tr.instance_id[tr.moving]) & ~np.isin(b[1], tr.instance_id[tr.moving])
    np.testing.assert_array_equal(a[0][still], b[0][still])


def test_window_placement(scene):
    raster = BevRasteriser(scene, CELL)
    for centre in ([3.1, -7.77], [-0.124, 0.126], [55.5, 12.3]):
        o = raster.origin(centre, (64.0, 48.0))
        np.testing.assert_allclose(o / CELL, np.round(o / CELL), atol=1e-9)  # on the lattice
        mid = o + np.array([64.0, 48.0]) / 2
        assert np.all(np.abs(mid - centre) <= CELL / 2 + 1e-9)  # centred to half a cell
    assert LabelConfig().bev_shape == (256, 256) and LabelConfig(bev_extent=(50.0, 20.0)).bev_shape == (80, 200)


def test_label_config_checks():
    with pytest.raises(ConfigError, match="bev_cell"):
        LabelConfig(bev_cell=0.0)
    with pytest.raises(ConfigError, match="whole number"):
        LabelConfig(bev_extent=(10.1, 10.0))
    with pytest.raises(ConfigError, match="bev_extent"):
        LabelConfig(bev_extent=(-4.0, 10.0))
    assert label_config(object()) == LabelConfig()
