"""OpenCOOD / OPV2V layout: per-scenario folders, per-agent per-timestamp YAML and camera PNG.

    OUT/{scenario}/data_protocol.yaml                 what the scenario is (swarmgen dataset, conventions)
    OUT/{scenario}/{agent}/{frame:06d}.yaml           the agent's pose, camera, visible vehicles
    OUT/{scenario}/{agent}/{frame:06d}_camera0.png    the agent's RGB image

OUT is what OpenCOOD's ``root_dir`` / ``validate_dir`` names (it lists the scenario folders in
it, the agent folders in each, and the ``*.yaml`` files in each agent folder; the agent
folders must parse as non-negative integers, and the smallest in sorted order is the ego).
``scenario`` is the dataset directory's name, ``agent`` the drone index zero-padded to the
width of the largest (``0``..``5``, or ``00``..``15``), the timestamp the global frame number.

Everything in the YAML is in CARLA's frames (what OpenCOOD and OPV2V use), converted from
swarmgen's (x east, y north, z up; right-handed; OpenCV cameras):

* world: ``(x, y, z)_carla = (x, -y, z)`` (x east, y **south**, z up: left-handed, as UE4);
* a pose is OpenCOOD's ``[x, y, z, roll, yaw, pitch]`` (metres, degrees), read by its
  ``x_to_world``; a heading ``psi`` (rad, CCW from east) is ``yaw = -degrees(psi)``;
* ``lidar_pose`` (= ``true_ego_pos`` = ``predicted_ego_pos``): the agent frame, at the
  camera's position, level, x along the camera's heading (the horizontal direction of
  ``z_cam - y_cam``: the optical axis, or the image's up direction for a camera looking
  straight down), y right, z up;
* ``camera0``: ``cords`` = the camera pose in UE axes (x forward = z_cam, y right = x_cam,
  z up = -y_cam), ``extrinsic`` = the 4x4 camera-to-agent transform (both in those axes;
  ``x1_to_x2(cords, lidar_pose)``), ``intrinsic`` = K (pixels).  A point ``p`` of the agent
  frame lands on pixel ``K @ (y, -z, x)`` of ``(x, y, z) = inv(extrinsic) @ p``;
* ``vehicles``: the vehicles with at least one pixel in this agent's instance mask (OPV2V
  lists those with a LiDAR hit), keyed by instance id: ``location`` = the box's bottom
  centre, ``center`` = ``[0, 0, height / 2]`` (so ``location + center`` is the box centre, as
  OpenCOOD's ``project_world_objects`` computes it), ``extent`` = half length, width, height
  (m), ``angle`` = ``[roll, yaw, pitch]`` = ``[0, -degrees(heading), 0]``, ``speed`` km/h;
* ``ego_speed``: the drone's speed in km/h (finite differences of the camera positions).

A ``swarmgen`` key holds the view's frame, time, drone and its swarmgen pose
(``world_from_camera``, OpenCV axes) for readers that want them.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ...store import ShardReader, load_manifest
from .coco import put
from .encode import png_bytes
from .source import blocks, complete_manifest
from .target import ExportDir, export_identity

#: CARLA world from swarmgen world (mirror y: north -> south)
CARLA_FROM_WORLD = np.diag([1.0, -1.0, 1.0])
#: OpenCV camera axes from UE camera axes: p_cv = CV_FROM_UE @ p_ue (x_ue fwd, y_ue right, z_ue up)
CV_FROM_UE = np.array([[0.0, 1.0, 0.0],
                       [0.0, 0.0, -1.0],
                       [1.0, 0.0, 0.0]])
CONVENTIONS = ("CARLA/OpenCOOD: world x east, y south, z up (left-handed), metres; poses "
               "[x, y, z, roll, yaw, pitch] in degrees for opencood x_to_world; camera cords and extrinsic in "
               "UE axes (x forward, y right, z up); pixel = K @ (y, -z, x) of a camera-frame point; "
               "speeds km/h; vehicle box centre = location + center, half sizes = extent")


def x_to_world_angles(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, yaw, pitch), degrees, whose OpenCOOD ``x_to_world`` rotation is ``R`` (3, 3), a
    rotation of CARLA's frames.  At pitch +-90 deg (gimbal lock) roll is set to 0."""
    sp = float(np.clip(R[2, 0], -1.0, 1.0))
    pitch = math.asin(sp)
    if math.hypot(R[2, 1], R[2, 2]) < 1e-9:
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    else:
        roll = math.atan2(-R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    return math.degrees(roll), math.degrees(yaw), math.degrees(pitch)


def pose_list(T: np.ndarray) -> list[float]:
    """OpenCOOD pose ``[x, y, z, roll, yaw, pitch]`` of a (4, 4) transform in CARLA's frames."""
    roll, yaw, pitch = x_to_world_angles(T[:3, :3])
    return [float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), roll + 0.0, yaw + 0.0, pitch + 0.0]  # no -0.0


def agent_heading(world_from_camera: np.ndarray) -> np.ndarray:
    """(...,) heading of the agent frame, rad CCW from east: the direction of the horizontal
    part of ``z_cam - y_cam`` (optical axis plus the image's up direction), for
    ``world_from_camera`` (..., 4, 4)."""
    d = world_from_camera[..., :3, 2] - world_from_camera[..., :3, 1]
    return np.arctan2(d[..., 1], d[..., 0])


def carla_transforms(world_from_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The agent frame and the UE-axes camera frame of one view, as (4, 4) CARLA-world
    transforms (see the module doc), from swarmgen's ``world_from_camera`` (4, 4)."""
    psi = float(agent_heading(world_from_camera))
    c, s = math.cos(-psi), math.sin(-psi)
    t = CARLA_FROM_WORLD @ world_from_camera[:3, 3]
    agent = np.eye(4)
    agent[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    agent[:3, 3] = t
    cam = np.eye(4)
    cam[:3, :3] = CARLA_FROM_WORLD @ world_from_camera[:3, :3] @ CV_FROM_UE
    cam[:3, 3] = t
    return agent, cam


def vehicle_entry(position: np.ndarray, size: np.ndarray, heading: float, velocity: np.ndarray) -> dict:
    """OPV2V ``vehicles`` entry of a box: centre ``position`` (3,) m and ``velocity`` (3,) m/s
    in swarmgen's world, ``size`` (length, width, height) m, ``heading`` rad CCW from east."""
    x, y, z = CARLA_FROM_WORLD @ np.asarray(position, float)
    h = float(size[2])
    return {"angle": [0.0, -math.degrees(float(heading)), 0.0], "center": [0.0, 0.0, h / 2],
            "extent": [float(size[0]) / 2, float(size[1]) / 2, h / 2],
            "location": [float(x), float(y), float(z) - h / 2],
            "speed": float(np.linalg.norm(velocity)) * 3.6}


def view_yaml(world_from_camera: np.ndarray, K: np.ndarray, vehicles: dict[int, dict], speed_kmh: float,
              meta: dict) -> dict:
    """The OPV2V annotation of one view (module doc); ``vehicles`` instance id -> entry."""
    agent, cam = carla_transforms(world_from_camera)
    lidar = pose_list(agent)
    extrinsic = np.eye(4)  # same origin: a pure rotation
    extrinsic[:3, :3] = agent[:3, :3].T @ cam[:3, :3]
    return {"camera0": {"cords": pose_list(cam), "extrinsic": extrinsic.tolist(), "intrinsic": K.tolist()},
            "ego_speed": float(speed_kmh), "lidar_pose": lidar, "predicted_ego_pos": list(lidar),
            "true_ego_pos": list(lidar), "vehicles": vehicles, "swarmgen": meta}


def _dump(doc: dict) -> bytes:
    import yaml

    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return yaml.dump(doc, Dumper=dumper, sort_keys=False, default_flow_style=False).encode()


def _drone_speeds(directory: Path, m) -> np.ndarray:
    """(F, N) speed of every camera, km/h, from central differences of the stored positions."""
    pos, t = [], []
    for i in sorted(m.shards):
        with ShardReader(directory / m.shards[i]["file"]) as r:
            d = r.read(modalities=())
            pos.append(d.position)
            t.append(d.time)
    pos, t = np.concatenate(pos), np.concatenate(t)
    if len(t) < 2:
        return np.zeros(pos.shape[:2])
    v = np.gradient(pos, t, axis=0)
    return np.linalg.norm(v, axis=-1) * 3.6


def export_opencood(directory: str | os.PathLike, out: str | os.PathLike, progress=None) -> ExportDir:
    """Export dataset ``directory`` into ``out`` in the OpenCOOD / OPV2V layout (module doc);
    resumable like :func:`~.airsim.export_airsim`: files already written are kept,
    ``data_protocol.yaml`` is written last, then the completion marker."""
    directory, out = Path(directory), Path(out)
    m = load_manifest(directory)
    complete_manifest(m, directory)
    target = ExportDir(out, export_identity(m, "opencood"))
    if target.complete:
        return target
    scenario = directory.resolve().name
    width = len(str(m.n_drones - 1))
    speeds = _drone_speeds(directory, m)
    for b in blocks(directory, m):
        veh = b.data.vehicles
        for k, f in enumerate(b.frames):
            for d in range(m.n_drones):
                stem = f"{scenario}/{d:0{width}d}/{int(f):06d}"
                put(target, stem + "_camera0.png", lambda: png_bytes(b.data.rgb[k, d]))  # noqa: B023 (put calls it now)
                if target.has(stem + ".yaml"):
                    target.skipped += 1
                    continue
                seen = {}
                if veh is not None:
                    visible = set(np.unique(b.data.instance[k, d]).tolist())
                    seen = {int(iid): vehicle_entry(veh["position"][k, v], veh["size"][v], veh["heading"][k, v],
                                                    veh["velocity"][k, v])
                            for v, iid in enumerate(veh["instance_id"]) if int(iid) in visible}
                meta = {"frame": int(f), "time": float(b.data.time[k]), "drone": d,
                        "world_from_camera": b.data.world_from_camera[k, d].tolist()}
                doc = view_yaml(b.data.world_from_camera[k, d], b.data.intrinsics, seen, speeds[f, d], meta)
                target.write(stem + ".yaml", _dump(doc))
            if progress is not None:
                progress(m.n_drones)
    protocol = {"swarmgen": {"dataset": scenario, "format_version": m.format_version, "seed": m.seed,
                             "config_hash": m.config_hash, "n_frames": m.n_frames, "n_drones": m.n_drones,
                             "agents": [f"{d:0{width}d}" for d in range(m.n_drones)], "conventions": CONVENTIONS,
                             "config": m.config}}
    target.write(f"{scenario}/data_protocol.yaml", _dump(protocol), replace=True)
    target.finish()
    return target
