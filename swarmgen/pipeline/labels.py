"""The detection labels as render truths: fine classes per pixel, vehicle
boxes per view, BEV maps per frame.  Registered in :mod:`.truth_base`'s registry (:mod:`.truths`
imports this module); the arrays are those of :data:`swarmgen.store.label_schema.LABEL_SCHEMA`, the
computations in :mod:`swarmgen.render.truth` (``fine``, ``boxes``, ``bev``).

Per-scene tables (face lookup, vehicle meshes, the BEV rasteriser and its tile cache)
are built once per process and scene and kept while the scene is (one at a time, as the
render job's own scene cache).
"""

from __future__ import annotations

import numpy as np

from ..config.labels import label_config
from ..render.truth.bev import BevRasteriser
from ..render.truth.boxes import VehicleMeshes
from ..render.truth.boxes import vehicle_boxes as frame_boxes
from ..render.truth.faces import hit_faces
from ..render.truth.fine import FineLookup
from .truth_base import TruthContext, planes_of, register_truth

_SCENE_CACHE: dict = {}


def scene_tables(scene, kind: str, make):
    """A per-scene table ``kind`` built by ``make()`` once while ``scene`` is current."""
    entry = _SCENE_CACHE.get("scene")
    if entry is None or entry[0] is not scene:
        _SCENE_CACHE.clear()
        _SCENE_CACHE["scene"] = (scene, {})
    tables = _SCENE_CACHE["scene"][1]
    if kind not in tables:
        tables[kind] = make()
    return tables[kind]


def fine_segmentation(ctx: TruthContext) -> dict[str, np.ndarray]:
    """segmentation_fine (F, N, H, W) uint8: the fine class of the face each pixel hit
    (:mod:`swarmgen.render.truth.fine`: per-part region tests, the face hit only for
    parts without one)."""
    lookup = scene_tables(ctx.scene, "fine", lambda: FineLookup(ctx.scene))
    out = np.zeros(ctx.instance.shape, np.uint8)
    for f in range(ctx.instance.shape[0]):
        inst = ctx.instance[f]
        out[f], rest = lookup.classify(inst, ctx.depth[f], ctx.world_from_camera[f], ctx.K)
        if rest.any():
            key = ("faces", f)
            if key in ctx.cache:  # found already for another truth (normals)
                face = ctx.cache[key]
            else:  # only the pixels of the parts without a region test
                face, _ = hit_faces(ctx.scene, float(ctx.times[f]), ctx.depth[f], np.where(rest, inst, 0),
                                    ctx.world_from_camera[f], ctx.K, planes_of(ctx.scene))
            out[f][rest] = lookup.fine(inst, face)[rest]
    return {"segmentation_fine": out}


def vehicle_boxes(ctx: TruthContext) -> dict[str, np.ndarray]:
    """box2d, box2d_projected (F, N, V, 4) float32; visible_pixels, silhouette_pixels
    (F, N, V) int32; visible_fraction, truncation (F, N, V) float32 (V = 0 without
    vehicles)."""
    F, N = ctx.instance.shape[:2]
    veh = ctx.vehicles
    V = 0 if veh is None else len(veh["instance_id"])
    out = {"box2d": np.full((F, N, V, 4), np.nan, np.float32),
           "box2d_projected": np.full((F, N, V, 4), np.nan, np.float32),
           "visible_pixels": np.zeros((F, N, V), np.int32), "silhouette_pixels": np.zeros((F, N, V), np.int32),
           "visible_fraction": np.zeros((F, N, V), np.float32), "truncation": np.ones((F, N, V), np.float32)}
    if V == 0:
        return out
    meshes = scene_tables(ctx.scene, "vehicles", lambda: VehicleMeshes(ctx.scene))
    near = ctx.cfg.trajectory.camera.near
    for f in range(F):
        got = frame_boxes(ctx.instance[f], ctx.world_from_camera[f], ctx.K, veh, f, meshes,
                          float(ctx.times[f]), near)
        for k, v in got.items():
            out[k][f] = v
    return out


def bev_maps(ctx: TruthContext) -> dict[str, np.ndarray]:
    """bev_fine (F, Y, X) uint8, bev_vehicle (F, Y, X) uint16, bev_origin (F, 2) float64:
    the window of ``render.labels`` centred on the drones' mean position."""
    lc = label_config(ctx.cfg)
    raster = scene_tables(ctx.scene, ("bev", lc.bev_cell), lambda: BevRasteriser(ctx.scene, lc.bev_cell))
    F = len(ctx.times)
    Y, X = lc.bev_shape
    fine = np.zeros((F, Y, X), np.uint8)
    veh = np.zeros((F, Y, X), np.uint16)
    origin = np.zeros((F, 2))
    for f in range(F):
        centre = ctx.world_from_camera[f, :, :2, 3].mean(0)
        origin[f] = raster.origin(centre, lc.bev_extent)
        fine[f], veh[f], _ = raster.frame(origin[f], (Y, X), float(ctx.times[f]))
    return {"bev_fine": fine, "bev_vehicle": veh, "bev_origin": origin}


register_truth("segmentation_fine", datasets=("segmentation_fine",), cost_bytes=1,
               description="fine class id per pixel (17 classes, coarse column = segmentation)")(fine_segmentation)
register_truth("boxes", datasets=("box2d", "box2d_projected", "visible_pixels", "silhouette_pixels",
                                  "visible_fraction", "truncation"), cost_bytes=1,
               description="per view and vehicle: 2-D boxes, occlusion, truncation, visibility")(vehicle_boxes)
register_truth("bev", datasets=("bev_fine", "bev_vehicle", "bev_origin"), cost_bytes=1,
               description="per frame: top-down fine-class map and vehicle instances under the formation")(bev_maps)
