"""The AirSim recording layout that AirSim-based multi-drone loaders read.

    OUT/Drone{i}/airsim_rec.txt
    OUT/Drone{i}/images/img_Drone{i}_0_{t}.png     RGB (scene)
    OUT/Drone{i}/images/img_Drone{i}_1_{t}.pfm     planar depth, float32 metres (0 = no hit)
    OUT/Drone{i}/images/img_Drone{i}_5_{t}.png     segmentation in class colours
    OUT/Drone{i}/corrupt_{motion_blur|shot_noise}_{s}/img_Drone{i}_0_{t}.png

``i`` is swarmgen's drone index (0-based), ``t`` the global frame number, 0/1/5 AirSim's
ImageType numbers (Scene, DepthPlanar, Segmentation).  ``airsim_rec.txt`` is
tab-separated with the header ``VehicleName TimeStamp POS_X POS_Y POS_Z Q_W Q_X Q_Y
Q_Z ImageFile``: TimeStamp in integer milliseconds from the start of the flight, the
camera pose in AirSim's NED world frame and FRD body frame (see :mod:`.ned`), and the
row's three image files as absolute paths joined by ``;``.  Variant ``mb`` goes to
``corrupt_motion_blur_{s}``, ``mb+sn`` to ``corrupt_shot_noise_{s}`` (as in the original
data, ``shot_noise`` holds the motion blur + shot noise set); any other stored
corruption NAME to ``corrupt_{NAME}_{s}``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...store import load_manifest
from ..palette import colorize_segmentation
from .encode import png_bytes
from .ned import airsim_pose
from .pfm import pfm_bytes
from .source import blocks, complete_manifest
from .target import ExportDir, export_identity

HEADER = ("VehicleName", "TimeStamp", "POS_X", "POS_Y", "POS_Z", "Q_W", "Q_X", "Q_Y", "Q_Z", "ImageFile")
VARIANT_DIRS = {"mb": "motion_blur", "mb+sn": "shot_noise"}


def vehicle(drone: int) -> str:
    return f"Drone{drone}"


def image_name(drone: int, image_type: int, frame: int) -> str:
    """``img_Drone{i}_{type}_{t}.{png|pfm}``: type 0 RGB, 1 depth (PFM), 5 segmentation."""
    return f"img_{vehicle(drone)}_{image_type}_{frame}.{'pfm' if image_type == 1 else 'png'}"


def variant_dir(key: str) -> str:
    """``"mb/3"`` -> ``corrupt_motion_blur_3``, ``"mb+sn/5"`` -> ``corrupt_shot_noise_5``."""
    name, _, level = key.rpartition("/")
    return f"corrupt_{VARIANT_DIRS.get(name, name)}_{level}"


def timestamp_ms(t: float) -> int:
    return int(round(t * 1000.0))


def export_airsim(directory: str | os.PathLike, out: str | os.PathLike, progress=None) -> ExportDir:
    """Export dataset ``directory`` into ``out`` in the AirSim layout; returns the
    :class:`~.target.ExportDir` (``written`` / ``skipped`` counts).  Resumes a previous
    partial export of the same dataset; refuses any other non-empty ``out``."""
    directory, out = Path(directory), Path(out)
    m = load_manifest(directory)
    complete_manifest(m, directory)
    target = ExportDir(out, export_identity(m, "airsim", out=str(out.resolve())))
    if target.complete:
        return target
    rows: dict[int, list[str]] = {d: [] for d in range(m.n_drones)}
    for b in blocks(directory, m):
        pos, q = airsim_pose(b.data.world_from_camera)
        seg_rgb = None
        for k, f in enumerate(b.frames):
            for d in range(m.n_drones):
                rel = [f"{vehicle(d)}/images/{image_name(d, t, f)}" for t in (0, 1, 5)]
                if not target.has(rel[0]):
                    target.write(rel[0], png_bytes(b.data.rgb[k, d]))
                if not target.has(rel[1]):
                    target.write(rel[1], pfm_bytes(b.data.depth[k, d]))
                if not target.has(rel[2]):
                    if seg_rgb is None:
                        seg_rgb = colorize_segmentation(b.data.segmentation, b.classes)
                    target.write(rel[2], png_bytes(seg_rgb[k, d]))
                for key, rgb in b.variants.items():
                    vrel = f"{vehicle(d)}/{variant_dir(key)}/{image_name(d, 0, f)}"
                    if not target.has(vrel):
                        target.write(vrel, png_bytes(rgb[k, d]))
                cells = [vehicle(d), str(timestamp_ms(b.data.time[k]))]
                cells += [repr(float(x)) for x in pos[k, d]] + [repr(float(x)) for x in q[k, d]]
                cells.append(";".join(str(target.path(r)) for r in rel))
                rows[d].append("\t".join(cells))
            if progress is not None:
                progress(m.n_drones)
    for d, lines in rows.items():
        target.write(f"{vehicle(d)}/airsim_rec.txt", ("\t".join(HEADER) + "\n" + "\n".join(lines) + "\n").encode(),
                     replace=True)
    target.finish()
    return target


def read_airsim_rec(path: str | os.PathLike) -> tuple[list[str], list[dict]]:
    """(header, rows) of an ``airsim_rec.txt``; numbers parsed, ImageFile split on ``;``."""
    lines = Path(path).read_text().splitlines()
    header = lines[0].split("\t")
    rows = []
    for line in lines[1:]:
        cells = dict(zip(header, line.split("\t")))
        row = {"VehicleName": cells["VehicleName"], "TimeStamp": int(cells["TimeStamp"]),
               "ImageFile": cells["ImageFile"].split(";")}
        row.update({k: float(cells[k]) for k in HEADER[2:9]})
        rows.append(row)
    return header, rows


def airsim_project(points_ned: np.ndarray, pos_ned: np.ndarray, q_wxyz: np.ndarray, K: np.ndarray):
    """Project NED world points with an AirSim camera pose (FRD body, image right = body y,
    image down = body z).  Returns uv (..., 2) and the forward distance x_body (...)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(np.asarray(q_wxyz)[..., [1, 2, 3, 0]]).as_matrix()
    b = (np.asarray(points_ned, np.float64) - pos_ned) @ R  # R^T (p - pos), row vectors
    x, y, z = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([K[0, 2] + K[0, 0] * y / x, K[1, 2] + K[1, 1] * z / x], axis=-1), x
