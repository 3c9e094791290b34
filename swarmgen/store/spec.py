"""What a shard holds, array by array, and the checks of a file or a frame against it.

The tables below give every dataset of a shard its dtype(s) and shape template
(swarmgen/store/shard.py's module docstring lays the file out; docs/format.md specifies
units and conventions).  Templates use symbols: F frames, N drones, H x W pixels are the
shard's own (its frame range and the config's swarm and camera), V vehicles, Y x X BEV
cells, M IMU and G GNSS samples are bound by the first array that uses them.

:func:`check_dataset_spec` and :func:`check_shard_spec` compare datasets with the tables
before anything is read (metadata only), :func:`check_poses` and
:func:`check_class_ids` the cheap per-frame invariants of what was read.  Each raises
one :class:`ShardError` naming the file, the dataset and expected against found, and
``frame <global index>, drone <k>`` for a per-frame finding, so that a reader, the
loader, ``swarmgen verify`` and the exporters say the same thing about the same file.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from swarmgen.config.base import SwarmgenError

from .label_schema import LABEL_SCHEMA

# name -> (dtype, shape template, description); templates use F, N, H, W symbols.
SCHEMA: dict[str, tuple[np.dtype, tuple, str]] = {
    "rgb": (np.dtype(np.uint8), ("F", "N", "H", "W", 3), "colour image, sRGB"),
    "depth": (np.dtype(np.float32), ("F", "N", "H", "W"), "planar z-depth, metres; 0 = invalid"),
    "segmentation": (np.dtype(np.uint8), ("F", "N", "H", "W"), "class id per pixel"),
    "instance": (np.dtype(np.uint16), ("F", "N", "H", "W"), "instance id per pixel; 0 = none"),
    "position": (np.dtype(np.float64), ("F", "N", 3), "camera position, metres, world frame"),
    "quaternion": (np.dtype(np.float64), ("F", "N", 4), "(w,x,y,z) world_from_camera rotation"),
    "world_from_camera": (np.dtype(np.float64), ("F", "N", 4, 4), "camera-to-world transform, metres"),
    "time": (np.dtype(np.float64), ("F",), "seconds"),
    "frame_index": (np.dtype(np.int64), ("F",), "global frame number"),
    "intrinsics": (np.dtype(np.float64), (3, 3), "pinhole K, pixels"),
}


# optional truths: name -> (allowed dtypes, shape template, description).  Templates
# bind F, N, H, W with SCHEMA's arrays; other symbols are bound by the first array using them.
EXTRA_SCHEMA: dict[str, tuple[tuple[np.dtype, ...], tuple, str]] = {
    "normals": ((np.dtype(np.float16),), ("F", "N", "H", "W", 3),
                "unit surface normal of the face hit, camera frame (OpenCV axes); 0 = nothing hit"),
    "flow_forward": ((np.dtype(np.float32),), ("F", "N", "H", "W", 2),
                     "optical flow to the next frame, pixels (du, dv) in image axes"),
    "flow_backward": ((np.dtype(np.float32),), ("F", "N", "H", "W", 2),
                      "optical flow to the previous frame, pixels (du, dv) in image axes"),
    "flow_valid": ((np.dtype(np.uint8),), ("F", "N", "H", "W", 2),
                   "flow bit flags, [...,0] forward [...,1] backward: 1 surface, 2 in the other image, "
                   "4 not occluded there; 7 = valid"),
    "covisibility": (tuple(np.dtype(t) for t in (np.uint8, np.uint16, np.uint32, np.uint64)),
                     ("F", "N", "H", "W"), "bit j set: drone j sees this pixel's surface point"),
    "overlap": ((np.dtype(np.float32),), ("F", "N", "N"), "fraction of drone i's valid pixels that drone j sees"),
}
EXTRA_SCHEMA.update(LABEL_SCHEMA)  # the detection labels (boxes, BEV, fine classes)


# the vehicle table (group "vehicles"): name -> (dtype, shape template, description)
VEHICLE_SCHEMA: dict[str, tuple[np.dtype, tuple, str]] = {
    "instance_id": (np.dtype(np.uint16), ("V",), "instance id per vehicle"),
    "class_id": (np.dtype(np.uint8), ("V",), "semantic class id per vehicle"),
    "kind": (np.dtype(np.uint8), ("V",), "index into the group attribute kinds"),
    "moving": (np.dtype(np.uint8), ("V",), "1 = driven by the traffic simulation"),
    "size": (np.dtype(np.float64), ("V", 3), "box length, width, height, metres"),
    "position": (np.dtype(np.float64), ("F", "V", 3), "box centre, metres, world frame"),
    "heading": (np.dtype(np.float64), ("F", "V"), "yaw of the length axis, rad CCW from +x"),
    "velocity": (np.dtype(np.float64), ("F", "V", 3), "box centre velocity, m/s, world frame"),
}


# the physical flight's per-frame arrays (root datasets, quadrotor dynamics only)
BODY_SCHEMA: dict[str, tuple[np.dtype, tuple, str]] = {
    "world_from_body": (np.dtype(np.float64), ("F", "N", 4, 4),
                        "body-to-world transform, metres; body x forward, y left, z up, origin at the centre of mass"),
    "wind": (np.dtype(np.float64), ("F", "N", 3), "air velocity at the drone, m/s, world frame"),
}

# the sensor streams (group "sensors", quadrotor dynamics only): name -> (dtype, shape, description)
SENSOR_SCHEMA: dict[str, tuple[np.dtype, tuple, str]] = {
    "imu_time": (np.dtype(np.float64), ("M",), "IMU sample times, seconds"),
    "gyro": (np.dtype(np.float64), ("M", "N", 3), "gyroscope: angular velocity + noise + bias, rad/s, body frame"),
    "accel": (np.dtype(np.float64), ("M", "N", 3),
              "accelerometer: specific force R^T (a - g) + noise + bias, m/s^2, body frame"),
    "gnss_time": (np.dtype(np.float64), ("G",), "GNSS fix times, seconds"),
    "gnss_position": (np.dtype(np.float64), ("G", "N", 3), "GNSS position: true + white error, metres, world frame"),
}
# every dataset of a shard by its path in the file: name -> (allowed dtypes, shape template)
SPEC: dict[str, tuple[tuple[np.dtype, ...], tuple]] = {
    **{name: ((dtype,), template) for name, (dtype, template, _) in SCHEMA.items()},
    **{name: (tuple(dtypes), template) for name, (dtypes, template, _) in EXTRA_SCHEMA.items()},
    **{name: ((dtype,), template) for name, (dtype, template, _) in BODY_SCHEMA.items()},
    **{f"vehicles/{name}": ((dtype,), template) for name, (dtype, template, _) in VEHICLE_SCHEMA.items()},
    **{f"sensors/{name}": ((dtype,), template) for name, (dtype, template, _) in SENSOR_SCHEMA.items()},
}

RENDER_FIX = "delete it and rerun `swarmgen render` with the same --out to re-create it"
POSE_TOL = 1e-6  # |R^T R - I| of a stored float64 camera rotation (computed in float64: ~1e-15)


class ShardError(SwarmgenError):
    """A shard file is missing, unreadable, foreign, from a newer swarmgen, or holds
    arrays other than the format's (see :data:`SPEC`)."""


def dtype_text(dtype: Any) -> str:
    """``float32``, or ``float32 big-endian`` for a byte order other than this machine's."""
    dt = np.dtype(dtype)
    if dt.isnative or dt.byteorder == "|":
        return dt.name
    return f"{dt.name} {'big' if dt.byteorder == '>' else 'little'}-endian"


def shape_text(template: tuple, dims: dict | None = None) -> str:
    """``(2, 4, 32, 32)``: ``template``'s symbols replaced by their values in ``dims``."""
    parts = [str((dims or {}).get(s, s)) for s in template]
    return f"({parts[0]},)" if len(parts) == 1 else f"({', '.join(parts)})"


def spec_problem(name: str, dset: Any, dims: dict) -> str | None:
    """What is wrong with dataset ``name`` (a key of :data:`SPEC`) against the spec, as
    ``dataset 'NAME': expected DTYPE SHAPE, found DTYPE SHAPE``; None if it matches.

    ``dset`` : an h5py.Dataset or anything with ``dtype`` and ``shape``, or None (absent).
    ``dims`` : symbol -> size bound so far; the symbols ``dset`` binds are added when it matches.
    """
    dtypes, template = SPEC[name]
    if dset is None:
        found = "nothing (the dataset is missing)"
    elif not (hasattr(dset, "dtype") and hasattr(dset, "shape")):
        found = f"a {type(dset).__name__}, not a dataset"
    else:
        shape = tuple(dset.shape)
        bound = dict(dims)
        ok = dset.dtype in dtypes and len(shape) == len(template)
        for sym, n in zip(template, shape) if ok else ():
            ok &= (bound.setdefault(sym, n) if isinstance(sym, str) else sym) == n
        if ok:
            dims.update(bound)
            return None
        found = f"{dtype_text(dset.dtype)} {shape_text(shape)}"
    want = f"{'/'.join(dtype_text(d) for d in dtypes)} {shape_text(template, dims)}"
    return f"dataset {name!r}: expected {want}, found {found}"


def check_dataset_spec(path: Any, name: str, dset: Any, dims: dict, fix: str = RENDER_FIX) -> None:
    """Raise :class:`ShardError` ``PATH: dataset 'NAME': expected DTYPE SHAPE, found DTYPE
    SHAPE; FIX`` unless ``dset`` matches the spec of ``name`` (see :func:`spec_problem`)."""
    problem = spec_problem(name, dset, dims)
    if problem is not None:
        raise ShardError(f"{path}: {problem}; {fix}")


def shard_dims(attrs: dict) -> dict:
    """The symbols a shard's root attributes fix: F (its frame range) and, where its
    config says so, N (trajectory.drones) and H, W (trajectory.camera)."""
    dims = {}
    try:
        dims["F"] = int(attrs["frame_stop"]) - int(attrs["frame_start"])
    except (KeyError, TypeError, ValueError):
        pass
    try:
        traj = json.loads(attrs["config"])["trajectory"]
        dims.update(N=int(traj["drones"]), H=int(traj["camera"]["height"]), W=int(traj["camera"]["width"]))
    except (KeyError, TypeError, ValueError):
        pass
    return dims


# the order in which a shard's datasets are checked: the small per-frame arrays first (they
# bind N with little to go wrong), then the images, then what binds V before what uses it
_ORDER = ("position", "quaternion", "world_from_camera", "time", "frame_index", "intrinsics",
          "rgb", "depth", "segmentation", "instance")


def shard_spec_problems(f: Any, dims: dict) -> list[str]:
    """Every dataset of open shard ``f`` (an h5py.File) against :data:`SPEC`, as lines of
    :func:`spec_problem` (empty when all match).  The datasets of :data:`SCHEMA` are
    required; the vehicle table (all of it, if group ``vehicles`` exists), the optional
    truths, the physical flight's arrays (both, if either exists) and the sensor streams
    (all, if group ``sensors`` exists) are checked where the shard holds them.  ``dims``
    (symbol -> size) is completed with what the datasets bind."""
    names = list(_ORDER)
    if "vehicles" in f:
        names += [f"vehicles/{k}" for k in VEHICLE_SCHEMA]
    names += [k for k in EXTRA_SCHEMA if k in f]
    if any(k in f for k in BODY_SCHEMA):
        names += list(BODY_SCHEMA)
    if "sensors" in f:
        names += [f"sensors/{k}" for k in SENSOR_SCHEMA]
    problems = []
    for name in names:
        obj = f.get(name)
        problem = spec_problem(name, obj, dims)
        if problem is not None:
            problems.append(problem)
    return problems


def check_shard_spec(path: Any, f: Any, dims: dict | None = None, fix: str = RENDER_FIX) -> dict:
    """Raise :class:`ShardError` for the first dataset of open shard ``f`` that does not
    match the spec (:func:`shard_spec_problems`); return the bound symbols.  ``dims``
    defaults to :func:`shard_dims` of the file's attributes."""
    if dims is None:
        dims = shard_dims({k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()})
    problems = shard_spec_problems(f, dims)
    if problems:
        raise ShardError(f"{path}: {problems[0]}; {fix}")
    return dims


def _first(mask: np.ndarray) -> tuple[int, int]:
    i, j = np.argwhere(mask)[0][:2]
    return int(i), int(j)


def pose_problems(T: np.ndarray, tol: float = POSE_TOL) -> list[tuple[str, np.ndarray]]:
    """(what, mask (n, k)) for each way the poses ``T`` (n, k, 4, 4) are not rigid
    transforms: values not finite, rotation not orthonormal (max |R^T R - I| > ``tol``),
    a reflection (det R <= 0), a last row other than 0 0 0 1; masks all-False if fine."""
    finite = np.isfinite(T).all(axis=(-1, -2))
    R = np.where(finite[..., None, None], T, 0.0)[..., :3, :3]
    err = np.abs(np.einsum("...ji,...jk->...ik", R, R) - np.eye(3)).max(axis=(-1, -2))
    return [("is not finite (NaN or infinite values)", ~finite),
            (f"is not rigid (rotation not orthonormal: |R^T R - I| > {tol:g})", finite & (err > tol)),
            ("is a reflection (det R <= 0)", finite & (err <= tol) & (np.linalg.det(R) <= 0)),
            ("has a last row other than 0 0 0 1", finite & np.any(T[..., 3, :] != (0.0, 0.0, 0.0, 1.0), axis=-1))]


def check_poses(path: Any, name: str, T: np.ndarray, frames: np.ndarray, drones: np.ndarray | None = None,
                tol: float = POSE_TOL, fix: str = RENDER_FIX) -> None:
    """Raise :class:`ShardError` ``PATH: dataset 'NAME': frame G, drone K: pose ...`` for the
    first pose of ``T`` (n, k, 4, 4) that is not a rigid transform (:func:`pose_problems`).

    frames : (n,) the global frame numbers of T's rows ; drones : (k,) the drone of each
    column (default 0..k-1).
    """
    for what, mask in pose_problems(np.asarray(T, np.float64), tol):
        if mask.any():
            i, j = _first(mask)
            d = j if drones is None else int(np.asarray(drones)[j])
            raise ShardError(f"{path}: dataset {name!r}: frame {int(np.asarray(frames)[i])}, drone {d}: pose {what} "
                             f"({int(mask.sum())} pose(s) in all); {fix}")


def class_id_mask(seg: np.ndarray, class_ids: Any) -> np.ndarray:
    """True where ``seg`` (integer ids, any shape) holds an id not in ``class_ids``."""
    ids = np.asarray(list(class_ids), np.int64)
    if seg.dtype.kind in "ui" and seg.dtype.itemsize <= 2:  # a lookup table: one gather per pixel
        table = np.zeros(1 << (8 * seg.dtype.itemsize), bool)
        table[ids[(ids >= 0) & (ids < table.size)]] = True
        return ~table[seg]
    return ~np.isin(seg, ids)


def check_class_ids(path: Any, name: str, seg: np.ndarray, class_ids: Any, frames: np.ndarray,
                    drones: np.ndarray | None = None, fix: str = RENDER_FIX) -> None:
    """Raise :class:`ShardError` ``PATH: dataset 'NAME': frame G, drone K: class id C not in
    the class table`` for the first pixel of ``seg`` (n, k, H, W) whose id is not one of
    ``class_ids``; ``frames`` (n,) global frame numbers, ``drones`` (k,) as in :func:`check_poses`."""
    bad = class_id_mask(seg, class_ids)
    if bad.any():
        idx = tuple(np.argwhere(bad)[0])
        d = int(idx[1]) if drones is None else int(np.asarray(drones)[idx[1]])
        raise ShardError(f"{path}: dataset {name!r}: frame {int(np.asarray(frames)[idx[0]])}, drone {d}: class id "
                         f"{int(seg[idx])} not in the class table (ids {', '.join(map(str, sorted(class_ids)))}; "
                         f"{int(bad.sum())} pixel(s) in all); {fix}")
