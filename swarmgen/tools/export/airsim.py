"""The AirSim recording layout, for the two kinds of reader that want it.

    OUT/Drone{i}/airsim_rec.txt
    OUT/Drone{i}/images/img_Drone{i}_0_{t}.png     RGB (scene)
    OUT/Drone{i}/images/img_Drone{i}_1_{t}.pfm     planar depth, float32 metres
    OUT/Drone{i}/images/img_Drone{i}_5_{t}.png     segmentation in class colours
    OUT/Drone{i}/corrupt_{motion_blur|shot_noise}_{s}/img_Drone{i}_0_{t}.png
    OUT/settings.json                              with ``settings=True``: AirSim settings

``i`` is swarmgen's drone index plus ``first_index`` (0 by default), ``t`` the global frame
number, 0/1/5 AirSim's ImageType numbers (Scene, DepthPlanar, Segmentation).
``airsim_rec.txt`` is tab-separated with the header ``VehicleName TimeStamp POS_X POS_Y POS_Z
Q_W Q_X Q_Y Q_Z ImageFile`` (AirSim's recorder's columns): TimeStamp in integer milliseconds
from the start of the flight, the camera pose in AirSim's NED world frame and FRD body frame
(see :mod:`.ned`), and the row's three image files joined by ``;``: absolute paths
(``image_paths="absolute"``, what the paper's loader opens as written) or bare file names in
the ``images`` folder beside ``airsim_rec.txt`` (``"names"``, what AirSim's recorder writes).
Variant ``mb`` goes to ``corrupt_motion_blur_{s}``, ``mb+sn`` to ``corrupt_shot_noise_{s}``
(as in the original data, ``shot_noise`` holds the motion blur + shot noise set); any other
stored corruption NAME to ``corrupt_{NAME}_{s}``.

Depth pixels where nothing was hit hold ``sky_depth`` (default 0.0, swarmgen's "no hit").
PFM rows run bottom to top as the PFM specification says (``pfm_rows="bottom-up"``, what
OpenCV reads upright), or top to bottom as AirSim's own writers store them and its Python
client's ``read_pfm`` returns them (``"top-down"``).  The defaults give the layout of the
paper's data, byte for byte the same as earlier swarmgen versions.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from ...config import SwarmgenError
from ...store import load_manifest
from ..palette import colorize_segmentation
from .encode import png_bytes
from .ned import airsim_pose
from .pfm import pfm_bytes
from .source import blocks, complete_manifest
from .target import ExportDir, export_identity

HEADER = ("VehicleName", "TimeStamp", "POS_X", "POS_Y", "POS_Z", "Q_W", "Q_X", "Q_Y", "Q_Z", "ImageFile")
VARIANT_DIRS = {"mb": "motion_blur", "mb+sn": "shot_noise"}
IMAGE_TYPES = (0, 1, 5)  # AirSim ImageType Scene, DepthPlanar, Segmentation
IMAGE_PATHS = ("absolute", "names")
FIRST_INDEX = (0, 1)
PFM_ROWS = ("bottom-up", "top-down")
#: The largest finite half-float: AirSim reads float images back from a 16-bit float render
#: target, so no depth it records can exceed this (``--sky-depth 65504`` imitates its sky).
HALF_FLOAT_MAX = 65504.0


@dataclass(frozen=True)
class AirSimOptions:
    """How the AirSim export is written (see the module docstring); the defaults are the
    paper's layout.  ``sky_depth`` is in metres: 0, or at least the camera's far plane (so no
    surface can have that depth), or ``inf``."""

    image_paths: str = "absolute"
    first_index: int = 0
    sky_depth: float = 0.0
    pfm_rows: str = "bottom-up"
    settings: bool = False

    def check(self, far: float) -> None:
        """Refuse bad values (one-line :class:`SwarmgenError`); ``far`` = the camera's far plane, m."""
        if self.image_paths not in IMAGE_PATHS:
            raise SwarmgenError(f"--image-paths {self.image_paths!r}: expected one of {', '.join(IMAGE_PATHS)}")
        if self.first_index not in FIRST_INDEX or isinstance(self.first_index, bool):
            raise SwarmgenError(f"--first-index {self.first_index!r}: expected 0 or 1")
        if self.pfm_rows not in PFM_ROWS:
            raise SwarmgenError(f"--pfm-rows {self.pfm_rows!r}: expected one of {', '.join(PFM_ROWS)}")
        v = self.sky_depth
        if not isinstance(v, (int, float)) or isinstance(v, bool) or math.isnan(v) or v < 0 or 0 < v < far:
            raise SwarmgenError(f"--sky-depth {v!r}: must be 0 (no hit), inf, or at least the camera's far plane "
                                f"({far:g} m) so that no surface has that depth, e.g. {HALF_FLOAT_MAX:g} "
                                "(AirSim's half-float ceiling)")

    def changed(self) -> dict:
        """The options that differ from the defaults (what the export marker records)."""
        default = AirSimOptions()
        return {f.name: getattr(self, f.name) for f in fields(self)
                if getattr(self, f.name) != getattr(default, f.name)}


def vehicle(drone: int, first_index: int = 0) -> str:
    """AirSim vehicle name (and folder) of swarmgen drone ``drone``: ``Drone{drone + first_index}``."""
    return f"Drone{drone + first_index}"


def image_name(drone: int, image_type: int, frame: int, first_index: int = 0) -> str:
    """``img_Drone{i}_{type}_{t}.{png|pfm}``: type 0 RGB, 1 depth (PFM), 5 segmentation."""
    return f"img_{vehicle(drone, first_index)}_{image_type}_{frame}.{'pfm' if image_type == 1 else 'png'}"


def variant_dir(key: str) -> str:
    """``"mb/3"`` -> ``corrupt_motion_blur_3``, ``"mb+sn/5"`` -> ``corrupt_shot_noise_5``."""
    name, _, level = key.rpartition("/")
    return f"corrupt_{VARIANT_DIRS.get(name, name)}_{level}"


def timestamp_ms(t: float) -> int:
    return int(round(t * 1000.0))


def airsim_settings(m, opts: AirSimOptions) -> dict:
    """AirSim ``settings.json`` (SettingsVersion 1.2) describing the export: every camera's
    capture settings (image types 0, 1, 5 at the dataset's resolution and horizontal field of
    view), the recording (interval = frame period), and one vehicle per drone, named as in the
    recording, spawned at the NED origin with camera "0" at the vehicle origin, unrotated (the
    recorded pose is the camera's)."""
    traj = m.config["trajectory"]
    cam = traj["camera"]
    capture = [{"ImageType": t, "Width": int(cam["width"]), "Height": int(cam["height"]),
                "FOV_Degrees": float(cam["fov"])} for t in IMAGE_TYPES]
    zero = {"X": 0.0, "Y": 0.0, "Z": 0.0, "Pitch": 0.0, "Roll": 0.0, "Yaw": 0.0}
    vehicles = {vehicle(d, opts.first_index): {"VehicleType": "SimpleFlight", **zero,
                                                "Cameras": {"0": {"CaptureSettings": capture, **zero}}}
                for d in range(m.n_drones)}
    record = [{"CameraName": "0", "ImageType": t, "PixelsAsFloat": t == 1, "Compress": t != 1}
              for t in IMAGE_TYPES]
    return {"SettingsVersion": 1.2, "SimMode": "Multirotor", "ClockSpeed": 1.0,
            "CameraDefaults": {"CaptureSettings": capture},
            "Recording": {"RecordOnMove": False, "RecordInterval": float(traj["duration"]) / int(traj["frames"]),
                          "Cameras": record},
            "Vehicles": vehicles}


def export_airsim(directory: str | os.PathLike, out: str | os.PathLike, progress=None,
                  **options) -> ExportDir:
    """Export dataset ``directory`` into ``out`` in the AirSim layout; returns the
    :class:`~.target.ExportDir` (``written`` / ``skipped`` counts).  ``options`` are the fields
    of :class:`AirSimOptions`.  Resumes a previous partial export of the same dataset with
    the same options; refuses any other non-empty ``out``, and bad options before writing."""
    directory, out = Path(directory), Path(out)
    try:
        opts = AirSimOptions(**options)
    except TypeError:
        raise SwarmgenError(f"airsim export: unknown option(s) {sorted(set(options) - set(asdict(AirSimOptions())))}; "
                            f"valid: {', '.join(f.name for f in fields(AirSimOptions))}") from None
    m = load_manifest(directory)
    opts.check(float(m.config["trajectory"]["camera"]["far"]))
    complete_manifest(m, directory)
    extra = {"out": str(out.resolve())} if opts.image_paths == "absolute" else {}
    if opts.changed():
        extra["airsim_options"] = opts.changed()
    target = ExportDir(out, export_identity(m, "airsim", **extra))
    if target.complete:
        return target
    first, top_down = opts.first_index, opts.pfm_rows == "top-down"
    sky = np.float32(opts.sky_depth)
    rows: dict[int, list[str]] = {d: [] for d in range(m.n_drones)}
    for b in blocks(directory, m):
        pos, q = airsim_pose(b.data.world_from_camera)
        seg_rgb = None
        for k, f in enumerate(b.frames):
            for d in range(m.n_drones):
                names = [image_name(d, t, f, first) for t in IMAGE_TYPES]
                rel = [f"{vehicle(d, first)}/images/{n}" for n in names]
                if not target.has(rel[0]):
                    target.write(rel[0], png_bytes(b.data.rgb[k, d]))
                if not target.has(rel[1]):
                    depth = b.data.depth[k, d]
                    if sky != 0:
                        depth = np.where(depth == 0, sky, depth)
                    target.write(rel[1], pfm_bytes(depth, top_down=top_down))
                if not target.has(rel[2]):
                    if seg_rgb is None:
                        seg_rgb = colorize_segmentation(b.data.segmentation, b.classes)
                    target.write(rel[2], png_bytes(seg_rgb[k, d]))
                for key, rgb in b.variants.items():
                    vrel = f"{vehicle(d, first)}/{variant_dir(key)}/{image_name(d, 0, f, first)}"
                    if not target.has(vrel):
                        target.write(vrel, png_bytes(rgb[k, d]))
                cells = [vehicle(d, first), str(timestamp_ms(b.data.time[k]))]
                cells += [repr(float(x)) for x in pos[k, d]] + [repr(float(x)) for x in q[k, d]]
                files = [str(target.path(r)) for r in rel] if opts.image_paths == "absolute" else names
                cells.append(";".join(files))
                rows[d].append("\t".join(cells))
            if progress is not None:
                progress(m.n_drones)
    for d, lines in rows.items():
        target.write(f"{vehicle(d, first)}/airsim_rec.txt",
                     ("\t".join(HEADER) + "\n" + "\n".join(lines) + "\n").encode(), replace=True)
    if opts.settings:
        target.write("settings.json", (json.dumps(airsim_settings(m, opts), indent=2) + "\n").encode(), replace=True)
    target.finish()
    return target


def read_airsim_rec(path: str | os.PathLike) -> tuple[list[str], list[dict]]:
    """(header, rows) of an ``airsim_rec.txt``; numbers parsed, ImageFile split on ``;``
    (as written: see :func:`image_path` for where each file is)."""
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


def image_path(rec_path: str | os.PathLike, name: str) -> Path:
    """Where an ImageFile entry of ``rec_path`` is: an absolute path as written, a bare name in
    the ``images`` folder beside ``airsim_rec.txt`` (where AirSim's recorder puts its images)."""
    p = Path(name)
    return p if p.is_absolute() else Path(rec_path).parent / "images" / p


def airsim_project(points_ned: np.ndarray, pos_ned: np.ndarray, q_wxyz: np.ndarray, K: np.ndarray):
    """Project NED world points with an AirSim camera pose (FRD body, image right = body y,
    image down = body z).  Returns uv (..., 2) and the forward distance x_body (...)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(np.asarray(q_wxyz)[..., [1, 2, 3, 0]]).as_matrix()
    b = (np.asarray(points_ned, np.float64) - pos_ned) @ R  # R^T (p - pos), row vectors
    x, y, z = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([K[0, 2] + K[0, 0] * y / x, K[1, 2] + K[1, 1] * z / x], axis=-1), x
