"""Plain per-view files for people without HDF5.

    OUT/cameras.json                           K, size, class table, conventions, dataset config
    OUT/poses.csv                              frame,drone,time,x,y,z,qw,qx,qy,qz (swarmgen frames)
    OUT/drone{d:02d}/{frame:06d}_rgb.png       RGB
    OUT/drone{d:02d}/{frame:06d}_depth.npy     float32 metres, 0 = invalid (numpy.load)
    OUT/drone{d:02d}/{frame:06d}_seg.png       uint8 class ids (grey level = id)
    OUT/drone{d:02d}/{frame:06d}_instance.png  uint16 instance ids, 0 = none
    OUT/variants/{name}-{s}/drone{d:02d}/{frame:06d}_rgb.png   stored corrupted RGB
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ...store import load_manifest
from .encode import npy_bytes, png_bytes
from .source import blocks, complete_manifest
from .target import ExportDir, export_identity

CONVENTIONS = ("world: x east, y north, z up, metres; camera: OpenCV (x right, y down, z forward); "
               "p_world = R(q) @ p_cam + (x, y, z); q = (qw, qx, qy, qz) world_from_camera; "
               "pixel (row r, col c) at (u, v) = (c, r); depth = camera z in metres, 0 = invalid")


def view_stem(drone: int, frame: int) -> str:
    return f"drone{drone:02d}/{frame:06d}"


def export_png(directory: str | os.PathLike, out: str | os.PathLike, progress=None) -> ExportDir:
    """Export dataset ``directory`` into ``out`` as plain files (see the module doc);
    resumable like :func:`~.airsim.export_airsim`."""
    directory, out = Path(directory), Path(out)
    m = load_manifest(directory)
    complete_manifest(m, directory)
    target = ExportDir(out, export_identity(m, "png"))
    if target.complete:
        return target
    rows = ["frame,drone,time,x,y,z,qw,qx,qy,qz"]
    meta = None
    for b in blocks(directory, m):
        if meta is None:
            cam = m.config["trajectory"]["camera"]
            meta = {"K": b.data.intrinsics.tolist(), "width": cam["width"], "height": cam["height"],
                    "fov_deg": cam["fov"], "classes": b.classes, "conventions": CONVENTIONS,
                    "n_frames": m.n_frames, "n_drones": m.n_drones, "seed": m.seed,
                    "config_hash": m.config_hash, "config": m.config, "variants": sorted(m.variants)}
        for k, f in enumerate(b.frames):
            for d in range(m.n_drones):
                stem = view_stem(d, int(f))
                for suffix, arrays, encode in (("_rgb.png", b.data.rgb, png_bytes),
                                               ("_depth.npy", b.data.depth, npy_bytes),
                                               ("_seg.png", b.data.segmentation, png_bytes),
                                               ("_instance.png", b.data.instance, png_bytes)):
                    if not target.has(stem + suffix):
                        target.write(stem + suffix, encode(arrays[k, d]))
                for key, rgb in b.variants.items():
                    rel = f"variants/{key.replace('/', '-')}/{stem}_rgb.png"
                    if not target.has(rel):
                        target.write(rel, png_bytes(rgb[k, d]))
                p, q = b.data.position[k, d], b.data.quaternion[k, d]
                rows.append(",".join([str(int(f)), str(d), repr(float(b.data.time[k]))]
                                     + [repr(float(x)) for x in (*p, *q)]))
            if progress is not None:
                progress(m.n_drones)
    target.write("poses.csv", ("\n".join(rows) + "\n").encode(), replace=True)
    target.write("cameras.json", (json.dumps(meta, indent=1) + "\n").encode(), replace=True)
    target.finish()
    return target
