"""COCO instances layout: images plus one instances JSON with RLE masks (pycocotools).

    OUT/images/drone{d:02d}/{frame:06d}.png                  RGB (OpenCV PNG, as the png export)
    OUT/variants/{name}-{s}/drone{d:02d}/{frame:06d}.png     stored corrupted RGB, same file names
    OUT/annotations/instances.json                           images, annotations, categories

One image entry per view (``id = frame * n_drones + drone + 1``) with ``file_name`` relative
to ``OUT/images`` (the same name under a variant folder holds that variant's pixels, so the
JSON serves every image root), ``width``/``height``, and swarmgen's fields: ``drone``,
``frame``, ``time`` (s), ``world_from_camera`` (4x4, OpenCV camera axes to the world, x east
y north z up, metres), ``position`` (m), ``quaternion_wxyz`` and ``intrinsics`` (K, pixels).

One annotation per instance id visible in a view (at least one pixel in the stored instance
mask) whose class is a *thing* class (:data:`THING_CLASSES`: buildings and vehicles; see
docs/export.md for why vegetation, road and ground are not annotated):
``segmentation`` = the pycocotools RLE of exactly the instance's pixels (``counts`` as
text), ``area`` = its pixel count, ``bbox`` = [x, y, w, h] of its tight pixel-edge box
(x = leftmost column, w = columns spanned; COCO's convention, what ``mask.toBbox`` gives),
``iscrowd`` 0, ``category_id`` = the class id of its pixels, ``instance_id`` = the stored
instance id; vehicles also carry ``box3d`` from the vehicle table (world frame: ``center``
m, ``size`` = length, width, height m, ``heading`` rad CCW from east, ``velocity`` m/s).

``categories`` is the dataset's class table: ``id`` = class id (the ids of
``segmentation``), ``name``, ``supercategory`` = the coarse class's name (the 5 coarse
classes of today's shards are their own coarse classes; :func:`categories` also takes a fine
table with a ``coarse`` column), ``isthing`` (1 = annotated here), ``color``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ...config import SwarmgenError
from ...store import load_manifest
from .encode import png_bytes
from .png import CONVENTIONS
from .source import blocks, complete_manifest
from .target import ExportDir, export_identity

#: coarse classes whose instances are objects (annotated); the rest are "stuff"
THING_CLASSES = ("building", "vehicle")
ANNOTATIONS = "annotations/instances.json"


def put(target: ExportDir, rel: str, make) -> None:
    """Write ``make()`` (bytes) to ``OUT/rel`` unless a previous run wrote it (then it is
    counted as skipped without encoding it again)."""
    if target.has(rel):
        target.skipped += 1
    else:
        target.write(rel, make())


def image_file(drone: int, frame: int) -> str:
    """``drone{d:02d}/{frame:06d}.png``: an image's name under ``images/`` or a variant folder."""
    return f"drone{drone:02d}/{frame:06d}.png"


def image_id(frame: int, drone: int, n_drones: int) -> int:
    """COCO image id of a view, 1-based: ``frame * n_drones + drone + 1``."""
    return int(frame) * n_drones + drone + 1


def categories(classes: list[dict], coarse_classes: list[dict] | None = None) -> list[dict]:
    """COCO categories of a class table (list of ``{"id", "name", "color"[, "coarse"]}``).
    ``supercategory`` is the name of entry ``coarse`` of ``coarse_classes`` (a fine table such
    as ``Scene.fine_table()`` over the coarse ``classes`` attribute), or the class's own name
    (the coarse table itself, ``coarse_classes=None``)."""
    by_id = {int(c["id"]): c for c in (coarse_classes or classes)}
    out = []
    for c in classes:
        coarse = by_id[int(c["coarse"])]["name"] if coarse_classes else c["name"]
        out.append({"id": int(c["id"]), "name": c["name"], "supercategory": coarse,
                    "isthing": int(coarse in THING_CLASSES), "color": list(c.get("color", []))})
    return out


def view_annotations(instance: np.ndarray, segmentation: np.ndarray, things: set[int],
                     boxes3d: dict[int, dict]) -> list[dict]:
    """Annotations (without ``id`` / ``image_id``) of one view: ``instance`` (H, W) uint16 ids
    (0 = none), ``segmentation`` (H, W) class ids, ``things`` the class ids annotated,
    ``boxes3d`` instance id -> 3-D box fields for vehicles.  In increasing instance id order."""
    from pycocotools import mask as mask_utils

    ids, counts = np.unique(instance, return_counts=True)
    out = []
    for iid, n in zip(ids, counts):
        if iid == 0:
            continue
        m = instance == iid
        cls = int(np.bincount(segmentation[m]).argmax())  # every pixel of a part has its class
        if cls not in things:
            continue
        rows, cols = np.any(m, axis=1), np.any(m, axis=0)
        r0, r1 = np.flatnonzero(rows)[[0, -1]]
        c0, c1 = np.flatnonzero(cols)[[0, -1]]
        rle = mask_utils.encode(np.asfortranarray(m.astype(np.uint8)))
        ann = {"category_id": cls, "instance_id": int(iid), "iscrowd": 0, "area": int(n),
               "bbox": [float(c0), float(r0), float(c1 - c0 + 1), float(r1 - r0 + 1)],
               "segmentation": {"size": [int(x) for x in rle["size"]], "counts": rle["counts"].decode("ascii")}}
        if int(iid) in boxes3d:
            ann["box3d"] = boxes3d[int(iid)]
        out.append(ann)
    return out


def _boxes3d(vehicles: dict | None, k: int) -> dict[int, dict]:
    """Instance id -> 3-D box (world frame) of every vehicle at local frame ``k``."""
    if vehicles is None:
        return {}
    return {int(iid): {"center": [float(x) for x in vehicles["position"][k, v]],
                       "size": [float(x) for x in vehicles["size"][v]],
                       "heading": float(vehicles["heading"][k, v]),
                       "velocity": [float(x) for x in vehicles["velocity"][k, v]],
                       "class_id": int(vehicles["class_id"][v]), "moving": int(vehicles["moving"][v])}
            for v, iid in enumerate(vehicles["instance_id"])}


def export_coco(directory: str | os.PathLike, out: str | os.PathLike, progress=None) -> ExportDir:
    """Export dataset ``directory`` into ``out`` in the COCO instances layout (module doc);
    resumable like :func:`~.airsim.export_airsim`: images already written are kept, the JSON
    is written last, then the completion marker."""
    try:
        import pycocotools.mask  # noqa: F401
    except ModuleNotFoundError:
        raise SwarmgenError("--format coco needs pycocotools; install it with pip install 'swarmgen[tools]'") from None
    directory, out = Path(directory), Path(out)
    m = load_manifest(directory)
    complete_manifest(m, directory)
    target = ExportDir(out, export_identity(m, "coco"))
    if target.complete:
        return target
    cam = m.config["trajectory"]["camera"]
    width, height = int(cam["width"]), int(cam["height"])
    images, annotations, cats, things = [], [], None, set()
    for b in blocks(directory, m):
        if cats is None:
            cats = categories(b.classes)
            things = {c["id"] for c in cats if c["isthing"]}
        K = b.data.intrinsics
        for k, f in enumerate(b.frames):
            boxes = _boxes3d(b.data.vehicles, k)
            for d in range(m.n_drones):
                name = image_file(d, int(f))
                put(target, "images/" + name, lambda: png_bytes(b.data.rgb[k, d]))  # noqa: B023 (put calls it now)
                for key, rgb in b.variants.items():
                    put(target, f"variants/{key.replace('/', '-')}/{name}", lambda: png_bytes(rgb[k, d]))  # noqa: B023
                iid = image_id(f, d, m.n_drones)
                images.append({"id": iid, "file_name": name, "width": width, "height": height,
                               "drone": d, "frame": int(f), "time": float(b.data.time[k]),
                               "world_from_camera": b.data.world_from_camera[k, d].tolist(),
                               "position": b.data.position[k, d].tolist(),
                               "quaternion_wxyz": b.data.quaternion[k, d].tolist(), "intrinsics": K.tolist()})
                for ann in view_annotations(b.data.instance[k, d], b.data.segmentation[k, d], things, boxes):
                    annotations.append({"id": len(annotations) + 1, "image_id": iid, **ann})
            if progress is not None:
                progress(m.n_drones)
    info = {"description": f"swarmgen dataset {directory.resolve().name}", "version": str(m.format_version),
            "seed": m.seed, "config_hash": m.config_hash, "conventions": CONVENTIONS,
            "n_frames": m.n_frames, "n_drones": m.n_drones, "variants": sorted(m.variants)}
    doc = {"info": info, "licenses": [], "images": images, "annotations": annotations, "categories": cats}
    target.write(ANNOTATIONS, (json.dumps(doc, separators=(",", ":")) + "\n").encode(), replace=True)
    target.finish()
    return target
