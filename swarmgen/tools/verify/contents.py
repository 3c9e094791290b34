"""The checks of a shard's identity, layout and camera records (one function each;
the order and names are in swarmgen/tools/verify/run.py)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from ... import FORMAT_VERSION
from ...config.dataset import identity_dict
from ...config.render import TRUTH_DATASETS
from ...store import (
    BODY_SCHEMA,
    EXTRA_SCHEMA,
    REQUIRED_ATTRS,
    SENSOR_SCHEMA,
    identity_difference,
    pose_problems,
    spec_problem,
)
from ...store.shard import SCHEMA, VEHICLE_SCHEMA
from .context import ShardContext

QUAT_TOL = 1e-6
CAMERA_RIGID_TOL = 1e-9  # |R^T R - I| of a float64 camera rotation (computed in float64: ~1e-15)


def truth_datasets(config: dict, n_drones: int) -> tuple[str, ...]:
    """The optional truth datasets every shard of a dataset with ``config`` holds."""
    names = []
    for m in config.get("render", {}).get("modalities", ()):
        names += [d for d in TRUTH_DATASETS.get(m, ()) if not (d == "covisibility" and n_drones > 64)]
    return tuple(names)


def is_physical(config: dict) -> bool:
    return config.get("trajectory", {}).get("dynamics", "kinematic") == "quadrotor"


def check_format_version(ctx: ShardContext) -> Iterator[str]:
    """A swarmgen shard (a format_version attribute) of the dataset's format version."""
    version = ctx.attrs.get("format_version")
    if version is None:
        yield "foreign (not a swarmgen shard: no format_version attribute)"
    elif version != ctx.m.format_version or version > FORMAT_VERSION:
        yield (f"format_version {version} != the dataset's {ctx.m.format_version} "
               f"(this swarmgen reads {FORMAT_VERSION})")


INT_ATTRS = ("format_version", "seed", "shard_index", "frame_start", "frame_stop")


def check_attributes(ctx: ShardContext) -> Iterator[str]:
    """The required root attributes are there with their types: integers, JSON text
    (config, classes: a list of {id, name, color}; instance_classes a list of ids)."""
    a = ctx.attrs
    for name in REQUIRED_ATTRS:
        if name not in a:
            yield f"attribute {name!r} missing (every shard has {', '.join(REQUIRED_ATTRS)})"
        elif name in INT_ATTRS and (isinstance(a[name], bool) or not isinstance(a[name], int)):
            yield f"attribute {name!r} is {a[name]!r:.40}, expected an integer"
    if "config" in a and not isinstance(ctx.json_attr("config"), dict):
        yield "attribute 'config' is not JSON text of a config (an object)"
    if "classes" in a:
        classes = ctx.json_attr("classes")
        if not (isinstance(classes, list) and classes and all(isinstance(c, dict) and isinstance(c.get("id"), int)
                                                              and "name" in c for c in classes)):
            yield "attribute 'classes' is not JSON text of a class table (a list of {\"id\", \"name\", \"color\"})"
    if "instance_classes" in a:
        table = ctx.json_attr("instance_classes")
        if not (isinstance(table, list) and all(isinstance(c, int) for c in table)):
            yield "attribute 'instance_classes' is not JSON text of a list of class ids"


def check_identity(ctx: ShardContext) -> Iterator[str]:
    """Made by this dataset: the same seed and config as the manifest."""
    config = ctx.json_attr("config", {})
    if identity_dict(config) != ctx.m.config or identity_difference(ctx.attrs, {"seed": ctx.m.seed}) is not None:
        yield (f"foreign (made by another dataset: seed {ctx.attrs.get('seed')} / config differ from the "
               f"manifest's seed {ctx.m.seed})")


def check_shard_range(ctx: ShardContext) -> Iterator[str]:
    """The shard index and global frame range the manifest records for this file."""
    a, rec = ctx.attrs, ctx.rec
    want = {k: v for k, v in ctx.m.shard_identity(ctx.index).items() if k != "seed"}  # (seed: check_identity)
    if identity_difference(a, want) is not None:
        yield (f"foreign (it is shard {a.get('shard_index')} with frames [{a.get('frame_start')}, "
               f"{a.get('frame_stop')}), the manifest expects shard {ctx.index} with "
               f"[{rec['frame_start']}, {rec['frame_stop']}))")


def expected_datasets(ctx: ShardContext) -> list[str]:
    """The datasets this shard must hold (by the manifest's config) and those it holds
    that the format defines, in the order they are checked (what binds a symbol first)."""
    f, config = ctx.f, ctx.m.config
    truths = truth_datasets(config, ctx.m.n_drones)
    names = list(SCHEMA)
    if "vehicles" in f:
        names += [f"vehicles/{k}" for k in VEHICLE_SCHEMA]
    names += [k for k in EXTRA_SCHEMA if k in truths or k in f]
    if is_physical(config):
        names += list(BODY_SCHEMA) + [f"sensors/{k}" for k in SENSOR_SCHEMA]
    return names


def check_spec(ctx: ShardContext) -> Iterator[str]:
    """Every dataset's dtype (byte order included) and shape against the format
    (swarmgen/store/spec.py); the truths the dataset was rendered with are required."""
    dims = ctx.dims
    for name in expected_datasets(ctx):
        obj = ctx.f.get(name)
        if obj is None and name in EXTRA_SCHEMA:
            problem = spec_problem(name, None, dims)
            yield f"{problem} (the dataset was rendered with it)"
        elif (problem := spec_problem(name, obj, dims)) is not None:
            yield problem
    ctx.cache["dims"] = dims


def check_fine_table(ctx: ShardContext) -> Iterator[str]:
    """Beside segmentation_fine, a readable fine class table (attribute fine_classes)."""
    if "segmentation_fine" not in ctx.f:
        return
    table = ctx.json_attr("fine_classes")
    if not isinstance(table, list) or not table:
        yield "no readable fine_classes attribute beside segmentation_fine"


def check_camera_finite(ctx: ShardContext) -> Iterator[str]:
    """No NaN or infinite value in position, quaternion, world_from_camera, time, intrinsics."""
    for name in ("position", "quaternion", "world_from_camera", "time", "intrinsics"):
        bad = ~np.isfinite(ctx.array(name))
        if bad.any():
            where = f" (first at {ctx.at(bad.reshape(bad.shape[:2] + (-1,)).any(-1))})" \
                if name not in ("time", "intrinsics") else ""
            yield f"{int(bad.sum())} NaN/infinite value(s) in {name!r}{where}"


def check_camera_rigid(ctx: ShardContext) -> Iterator[str]:
    """world_from_camera is a rigid transform: orthonormal rotation with det +1, last row 0 0 0 1."""
    for what, mask in pose_problems(ctx.array("world_from_camera"), CAMERA_RIGID_TOL)[1:]:  # finite: above
        if mask.any():
            yield f"world_from_camera {what}: {int(mask.sum())} pose(s) (first at {ctx.at(mask)})"


def check_quaternion(ctx: ShardContext) -> Iterator[str]:
    """Unit quaternions (to 1e-6) that give world_from_camera's rotation."""
    q, T = ctx.array("quaternion"), ctx.array("world_from_camera")
    norm = np.linalg.norm(q, axis=-1)
    off = ~(np.abs(norm - 1.0) <= QUAT_TOL)
    if off.any():
        yield f"{int(off.sum())} non-unit quaternion(s) (|q| = {norm[off].flat[0]:.6f} at {ctx.at(off)})"
        return
    if not np.isfinite(T).all():
        return  # reported by camera_finite
    F, N = q.shape[:2]
    R = Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(F, N, 3, 3)
    dis = np.abs(R - T[..., :3, :3]).max(axis=(-1, -2)) > 1e-6
    if dis.any():
        yield f"quaternion disagrees with world_from_camera at {ctx.at(dis)}"


def check_position(ctx: ShardContext) -> Iterator[str]:
    """position is world_from_camera's translation."""
    off = np.abs(ctx.array("position") - ctx.array("world_from_camera")[..., :3, 3]).max(axis=-1) > 1e-9
    if off.any():
        yield f"position disagrees with world_from_camera's translation at {ctx.at(off)}"


def check_frame_index(ctx: ShardContext) -> Iterator[str]:
    """frame_index holds the shard's global frame numbers."""
    rec = ctx.rec
    if not np.array_equal(ctx.array("frame_index"), np.arange(rec["frame_start"], rec["frame_stop"])):
        yield f"frame_index is not {rec['frame_start']}..{rec['frame_stop'] - 1}"


def class_ids(ctx: ShardContext) -> np.ndarray:
    return np.array(sorted(c["id"] for c in ctx.json_attr("classes", [])))


def fine_coarse(ctx: ShardContext) -> np.ndarray:
    """fine id -> its coarse class id (-1: no such fine class)."""
    table = ctx.json_attr("fine_classes", [])
    out = np.zeros(max(c["id"] for c in table) + 1, np.int64) - 1
    for c in table:
        out[c["id"]] = c["coarse"]
    return out

