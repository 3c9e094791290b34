"""The HDF5 shard format: contiguous frames of the whole swarm in one file.

Layout of ``shard-XXXXX.h5`` (F frames, N drones, H x W pixels), all datasets at the root::

    rgb                (F,N,H,W,3) uint8    colour image
    depth              (F,N,H,W)   float32  planar z-depth in metres; 0.0 = invalid
                                            (sky / beyond range), never NaN
    segmentation       (F,N,H,W)   uint8    class id per pixel (see attrs["classes"])
    instance           (F,N,H,W)   uint16   instance id per pixel, 0 = none
    position           (F,N,3)     float64  camera position, metres, world frame
    quaternion         (F,N,4)     float64  (w,x,y,z) rotation world_from_camera
    world_from_camera  (F,N,4,4)   float64  homogeneous camera-to-world transform
    time               (F,)        float64  seconds since trajectory start
    frame_index        (F,)        int64    global frame number in the dataset
    intrinsics         (3,3)       float64  pinhole K (pixels), shared by all cameras

Optional vehicle table (group ``vehicles``, V vehicles of the scene, parked and moving;
written by ``swarmgen render`` whenever the scene has vehicles; world frame, metres)::

    vehicles/instance_id  (V,)      uint16   instance id (as in ``instance``), same all flight
    vehicles/class_id     (V,)      uint8    semantic class id
    vehicles/kind         (V,)      uint8    index into the group attribute ``kinds`` (JSON list)
    vehicles/moving       (V,)      uint8    1 = driven by the traffic simulation
    vehicles/size         (V,3)     float64  box length, width, height, metres
    vehicles/position     (F,V,3)   float64  box centre at each frame's time, metres
    vehicles/heading      (F,V)     float64  yaw of the length axis, rad CCW from +x (east)
    vehicles/velocity     (F,V,3)   float64  velocity of the box centre, m/s

Optional per-view truths (root datasets, written only when rendered with
``swarmgen render --modalities``; :data:`EXTRA_SCHEMA` lists them, docs/format.md
specifies each: frames, units, flags, tolerances)::

    normals            (F,N,H,W,3) float16  unit surface normal, camera frame (OpenCV axes); 0 = none
    flow_forward       (F,N,H,W,2) float32  optical flow to frame t+1, pixels (du, dv)
    flow_backward      (F,N,H,W,2) float32  optical flow to frame t-1, pixels (du, dv)
    flow_valid         (F,N,H,W,2) uint8    bit flags of [..., 0] forward / [..., 1] backward flow
    covisibility       (F,N,H,W)   uint8..uint64  bit j set: drone j sees this pixel's point
    overlap            (F,N,N)     float32  fraction of i's valid pixels that j sees

Physical flight (written only with ``trajectory.dynamics: quadrotor``; kinematic shards
hold none of these): root datasets :data:`BODY_SCHEMA` and group ``sensors``
(:data:`SENSOR_SCHEMA`, its own time stamps: every sample in [time of the shard's first
frame, time of the frame after its last), the last shard up to the flight's end)::

    world_from_body    (F,N,4,4)   float64  body-to-world transform (body x forward, y left,
                                            z up; origin at the centre of mass = camera centre)
    wind               (F,N,3)     float64  air velocity at the drone, m/s, world frame
    sensors/imu_time       (M,)     float64  seconds (flight clock, as ``time``)
    sensors/gyro           (M,N,3)  float64  angular velocity + noise + bias, rad/s, body frame
    sensors/accel          (M,N,3)  float64  specific force + noise + bias, m/s^2, body frame
    sensors/gnss_time      (G,)     float64  seconds
    sensors/gnss_position  (G,N,3)  float64  position + white error, metres, world frame

Image datasets are chunked one view per chunk, ``chunks=(1,1,H,W[,3])`` (measured by
bench/chunking.py: faster to decode even for whole frames, 5.7x for one drone), and
compressed with ``none``, ``lzf`` (h5py built-in), ``gzip`` (level 1) or ``blosc``
(lz4 + byte shuffle, from ``hdf5plugin``); small arrays are stored uncompressed.  Root
attributes (:data:`REQUIRED_ATTRS` plus any extra JSON-able scalars) hold metadata:
``format_version``, ``seed``, ``shard_index``, ``frame_start``/``frame_stop`` (global
frame range, stop exclusive), ``config`` (JSON text of the full config) and ``classes``
(JSON text: list of ``{"id", "name", "color"}``).

Reading needs only h5py (plus ``import hdf5plugin`` for blosc-compressed shards)::

    import json, h5py
    import hdf5plugin  # only needed for blosc-compressed shards
    with h5py.File("data/demo/shard-00000.h5", "r") as f:
        meta = dict(f.attrs)                       # format_version, seed, frame_start, ...
        classes = json.loads(f.attrs["classes"])   # [{"id": 0, "name": ..., "color": ...}]
        K = f["intrinsics"][()]                    # (3,3)
        for i in range(f["rgb"].shape[0]):         # frame i: N chunk reads (one per view) per modality
            rgb, depth = f["rgb"][i], f["depth"][i]           # (N,H,W,3) u8, (N,H,W) f32 m
            seg, inst = f["segmentation"][i], f["instance"][i]
            T = f["world_from_camera"][i]          # (N,4,4)
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import h5py
import numpy as np

from swarmgen import FORMAT_VERSION
from swarmgen.config.traffic import VEHICLE_KINDS

from .atomic import atomic_write, hdf5_file
from .spec import (
    BODY_SCHEMA,
    EXTRA_SCHEMA,
    SCHEMA,
    SENSOR_SCHEMA,
    VEHICLE_SCHEMA,
    ShardError,
    check_class_ids,
    check_poses,
    check_shard_spec,
)

IMAGE_MODALITIES = ("rgb", "depth", "segmentation", "instance")
COMPRESSIONS = ("none", "lzf", "gzip", "blosc")
REQUIRED_ATTRS = ("format_version", "seed", "shard_index", "frame_start", "frame_stop", "config", "classes")


def _is_image(template: tuple) -> bool:
    return template[:4] == ("F", "N", "H", "W")


SENSORS = "sensors"  # the modality name of the group in read(modalities=...)


def _check_table(where: str, table: dict, schema: dict, dims: dict) -> None:
    """Keys, dtypes and shapes of ``table`` against ``schema``; binds new symbols in ``dims``."""
    if not isinstance(table, dict) or set(table) != set(schema):
        got = sorted(table) if isinstance(table, dict) else type(table).__name__
        raise ValueError(f"ShardData.{where}: expected a dict with keys {sorted(schema)}, got {got}")
    for name, (dtype, template, _) in schema.items():
        _check_array(f"ShardData.{where}[{name!r}]", table[name], (dtype,), template, dims)


def _check_array(label: str, arr, dtypes: tuple, template: tuple, dims: dict) -> None:
    """``arr`` is an ndarray of one of ``dtypes`` shaped like ``template`` (ints fixed,
    symbols bound in ``dims`` on first sight); ValueError naming ``label`` otherwise."""
    want = f"dtype {'/'.join(map(str, dtypes))} with shape ({','.join(map(str, template))})"
    if not isinstance(arr, np.ndarray) or arr.dtype not in dtypes or arr.ndim != len(template):
        raise ValueError(f"{label}: expected {want}, got "
                         f"{getattr(arr, 'dtype', type(arr).__name__)} {getattr(arr, 'shape', '')}")
    for sym, n in zip(template, arr.shape):
        expected = dims.setdefault(sym, n) if isinstance(sym, str) else sym
        if n != expected:
            bound = ", ".join(f"{k}={v}" for k, v in dims.items())
            raise ValueError(f"{label}: expected {want} ({bound}), got shape {arr.shape}")


def sensor_window(frame_times: np.ndarray, streams: dict, chosen: np.ndarray) -> dict:
    """The samples of ``streams`` (:data:`SENSOR_SCHEMA` arrays) inside the windows of the
    chosen frames: sample time in [frame_times[i], frame_times[i + 1]) for ``chosen[i]``
    (the last frame's window is open-ended), in time order.

    frame_times : (F,) s increasing ; chosen : (F,) bool ; returns a dict like ``streams``.
    """
    out = {}
    for clock, names in (("imu_time", ("gyro", "accel")), ("gnss_time", ("gnss_position",))):
        ts = streams[clock]
        owner = np.searchsorted(frame_times, ts, side="right") - 1     # the frame whose window holds it
        keep = (owner >= 0) & chosen[np.clip(owner, 0, None)]
        out[clock] = ts[keep]
        for name in names:
            out[name] = streams[name][keep]
    return {k: out[k] for k in SENSOR_SCHEMA}


def shard_name(index: int) -> str:
    """File name of shard ``index``: ``shard_name(3) == "shard-00003.h5"``."""
    return f"shard-{index:05d}.h5"


def _plain_attr(key: str, value: Any) -> Any:
    """Normalise an attribute value to a plain Python scalar/str, or raise ValueError."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return value
    raise ValueError(
        f"ShardData.attrs[{key!r}]: expected an int, float, bool or str, got {type(value).__name__}; "
        "store structured values as JSON text"
    )


@dataclasses.dataclass(frozen=True, eq=False)
class ShardData:
    """In-memory contents of one shard (see the module docstring for shapes and units).

    Image fields may be ``None`` when read with a ``modalities`` subset; every other field
    is always present.  Shapes and dtypes are checked on construction (``ValueError``).
    """

    rgb: np.ndarray | None
    depth: np.ndarray | None
    segmentation: np.ndarray | None
    instance: np.ndarray | None
    position: np.ndarray
    quaternion: np.ndarray
    world_from_camera: np.ndarray
    time: np.ndarray
    frame_index: np.ndarray
    intrinsics: np.ndarray
    attrs: dict
    vehicles: dict | None = None  # the vehicle table (VEHICLE_SCHEMA names -> arrays) or None
    extras: dict | None = None  # optional truths (EXTRA_SCHEMA names -> arrays) or None
    # the physical flight (BODY_SCHEMA names -> (F, N, ...) arrays) and its sensor streams
    # (SENSOR_SCHEMA names -> arrays), or None: init arguments kept as attributes ``body`` /
    # ``sensors``, not dataclass fields, so code that enumerates the fields still sees the
    # arrays of SCHEMA plus attrs, vehicles and extras
    body: dataclasses.InitVar[dict | None] = None
    sensors: dataclasses.InitVar[dict | None] = None

    def __post_init__(self, body: dict | None = None, sensors: dict | None = None) -> None:
        object.__setattr__(self, "body", body)
        object.__setattr__(self, "sensors", sensors)
        dims: dict[str, int] = {}
        for name, (dtype, template, _) in SCHEMA.items():
            arr = getattr(self, name)
            want = f"dtype {dtype} with shape ({','.join(map(str, template))})"
            if arr is None and name in IMAGE_MODALITIES:
                continue
            if not isinstance(arr, np.ndarray):
                raise ValueError(f"ShardData.{name}: expected a numpy array of {want}, got {type(arr).__name__}")
            if arr.dtype != dtype or arr.ndim != len(template):
                raise ValueError(f"ShardData.{name}: expected {want}, got {arr.dtype} {arr.shape}")
            for sym, n in zip(template, arr.shape):
                expected = dims.setdefault(sym, n) if isinstance(sym, str) else sym
                if n != expected:
                    bound = ", ".join(f"{k}={v}" for k, v in dims.items())
                    raise ValueError(f"ShardData.{name}: expected {want} ({bound}), got shape {arr.shape}")
        if self.vehicles is not None:
            if not isinstance(self.vehicles, dict) or set(self.vehicles) != set(VEHICLE_SCHEMA):
                got = sorted(self.vehicles) if isinstance(self.vehicles, dict) else type(self.vehicles).__name__
                raise ValueError(f"ShardData.vehicles: expected a dict with keys {sorted(VEHICLE_SCHEMA)}, got {got}")
            vdims = {"F": dims["F"]}
            for name, (dtype, template, _) in VEHICLE_SCHEMA.items():
                arr = self.vehicles[name]
                want = f"dtype {dtype} with shape ({','.join(map(str, template))})"
                if not isinstance(arr, np.ndarray) or arr.dtype != dtype or arr.ndim != len(template):
                    raise ValueError(f"ShardData.vehicles[{name!r}]: expected {want}, got {getattr(arr, 'shape', arr)!r:.60}")
                for sym, n in zip(template, arr.shape):
                    expected = vdims.setdefault(sym, n) if isinstance(sym, str) else sym
                    if n != expected:
                        raise ValueError(f"ShardData.vehicles[{name!r}]: expected {want} "
                                         f"(F={vdims['F']}, V={vdims.get('V')}), got shape {arr.shape}")
        if self.extras is not None:
            if not isinstance(self.extras, dict):
                raise ValueError(f"ShardData.extras: expected a dict, got {type(self.extras).__name__}")
            for name, arr in self.extras.items():
                if name not in EXTRA_SCHEMA:
                    raise ValueError(f"ShardData.extras: unknown array {name!r}; known: {', '.join(EXTRA_SCHEMA)}")
                dtypes, template, _ = EXTRA_SCHEMA[name]
                _check_array(f"ShardData.extras[{name!r}]", arr, tuple(dtypes), template, dims)
        if self.body is not None:
            _check_table("body", self.body, BODY_SCHEMA, {"F": dims["F"], "N": dims["N"]})
        if self.sensors is not None:
            _check_table("sensors", self.sensors, SENSOR_SCHEMA, {"N": dims["N"]})
        if self.depth is not None and not np.all((self.depth >= 0) & (self.depth < np.inf)):
            raise ValueError("ShardData.depth: values must be finite and >= 0 metres, never NaN (0.0 = invalid)")
        if not isinstance(self.attrs, dict):
            raise ValueError(f"ShardData.attrs: expected a dict, got {type(self.attrs).__name__}")
        missing = [k for k in REQUIRED_ATTRS if k not in self.attrs]
        if missing:
            raise ValueError(f"ShardData.attrs: missing required keys {missing}")
        attrs = {str(k): _plain_attr(str(k), v) for k, v in self.attrs.items()}
        for key in REQUIRED_ATTRS:
            want_str = key in ("config", "classes")
            if want_str != isinstance(attrs[key], str) or (not want_str and type(attrs[key]) is not int):
                kind = "JSON text" if want_str else "an integer"
                raise ValueError(f"ShardData.attrs[{key!r}]: expected {kind}, got {attrs[key]!r:.60}")
        for key in ("config", "classes"):
            try:
                json.loads(attrs[key])
            except ValueError:
                raise ValueError(f"ShardData.attrs[{key!r}]: not valid JSON text") from None
        object.__setattr__(self, "attrs", attrs)

    @property
    def n_frames(self) -> int:
        return self.position.shape[0]

    @property
    def n_drones(self) -> int:
        return self.position.shape[1]

    @property
    def modalities(self) -> tuple[str, ...]:
        """Image modalities present (not ``None``)."""
        return tuple(m for m in IMAGE_MODALITIES if getattr(self, m) is not None)

    @property
    def image_size(self) -> tuple[int, int] | None:
        """``(H, W)`` in pixels, or ``None`` if no image modality is present."""
        for m in self.modalities:
            return tuple(getattr(self, m).shape[2:4])
        return None

    @property
    def nbytes(self) -> int:
        """Uncompressed size of all arrays, bytes."""
        table = sum(a.nbytes for a in self.vehicles.values()) if self.vehicles is not None else 0
        table += sum(a.nbytes for a in self.extras.values()) if self.extras is not None else 0
        table += sum(a.nbytes for t in (self.body, self.sensors) if t is not None for a in t.values())
        return table + sum(getattr(self, n).nbytes for n in SCHEMA if getattr(self, n) is not None)


def filter_kwargs(compression: str) -> dict:
    """The h5py create_dataset keywords of ``compression`` (one of :data:`COMPRESSIONS`)."""
    if compression == "none":
        return {}
    if compression == "lzf":
        return {"compression": "lzf"}
    if compression == "gzip":
        return {"compression": "gzip", "compression_opts": 1}
    if compression == "blosc":
        import hdf5plugin  # lazy: only blosc needs the plugin

        return dict(hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))
    raise ValueError(f"compression {compression!r} is not one of {', '.join(COMPRESSIONS)}")


def write_shard(path: str | os.PathLike, data: ShardData, compression: str = "blosc") -> Path:
    """Write ``data`` to ``path`` atomically (appears only when complete); return the path.

    ``compression`` is one of :data:`COMPRESSIONS`; the default, ``blosc``, is the one of
    ``RenderConfig.compression`` (``swarmgen render --compression``) and of
    :func:`~swarmgen.store.variant.write_variant`.  All four image modalities are
    required and ``attrs["frame_stop"] - attrs["frame_start"]`` must equal F >= 1.
    """
    path = Path(path)
    filters = filter_kwargs(compression)
    if data.modalities != IMAGE_MODALITIES:
        missing = sorted(set(IMAGE_MODALITIES) - set(data.modalities))
        raise ValueError(f"write_shard: ShardData lacks image modalities {missing}")
    n = data.attrs["frame_stop"] - data.attrs["frame_start"]
    if data.n_frames < 1 or n != data.n_frames:
        raise ValueError(
            f"write_shard: {data.n_frames} frames but attrs frame range "
            f"[{data.attrs['frame_start']}, {data.attrs['frame_stop']}) and at least 1 frame needed"
        )
    if data.attrs["format_version"] > FORMAT_VERSION:
        raise ValueError(f"write_shard: format_version {data.attrs['format_version']} > {FORMAT_VERSION}")
    with atomic_write(path) as tmp:
        with hdf5_file(tmp) as f:  # a full disk: DiskFullError, no temp file, HDF5 closed in order
            for name, (_, _, description) in SCHEMA.items():
                arr = getattr(data, name)
                if name in IMAGE_MODALITIES:
                    ds = f.create_dataset(name, data=arr, chunks=(1, 1) + arr.shape[2:], **filters)
                else:
                    ds = f.create_dataset(name, data=arr)
                ds.attrs["description"] = description
            if data.vehicles is not None:
                g = f.create_group("vehicles")
                g.attrs["kinds"] = json.dumps(list(VEHICLE_KINDS))
                for name, (_, _, description) in VEHICLE_SCHEMA.items():
                    g.create_dataset(name, data=data.vehicles[name]).attrs["description"] = description
            for name, arr in (data.extras or {}).items():
                _, template, description = EXTRA_SCHEMA[name]
                if _is_image(template):
                    ds = f.create_dataset(name, data=arr, chunks=(1, 1) + arr.shape[2:], **filters)
                elif template[0] == "F" and arr.shape[0] > 0 and arr[:1].nbytes >= 1024:
                    # per-frame maps and tables (BEV, boxes): one frame per chunk, compressed like the images
                    ds = f.create_dataset(name, data=arr, chunks=(1,) + arr.shape[1:], **filters)
                else:
                    ds = f.create_dataset(name, data=arr)
                ds.attrs["description"] = description
            for name, (_, _, description) in (BODY_SCHEMA.items() if data.body is not None else ()):
                f.create_dataset(name, data=data.body[name]).attrs["description"] = description
            if data.sensors is not None:
                g = f.create_group(SENSORS)
                for name, (_, _, description) in SENSOR_SCHEMA.items():
                    g.create_dataset(name, data=data.sensors[name]).attrs["description"] = description
            for key, value in data.attrs.items():
                f.attrs[key] = value
    return path


def _frame_indices(frames: Any, n: int) -> np.ndarray | slice:
    """Normalise ``frames`` (None, int, slice or sequence of local indices) for ``n`` frames."""
    if frames is None:
        return slice(0, n)
    if isinstance(frames, slice):
        start, stop, step = frames.indices(n)
        return slice(start, stop) if step == 1 else np.arange(start, stop, step)
    idx = np.asarray(frames, dtype=np.int64).reshape(-1)
    bad = idx[(idx < -n) | (idx >= n)]
    if bad.size:
        raise IndexError(f"frame {int(bad[0])} out of range for a shard of {n} frames")
    idx = np.where(idx < 0, idx + n, idx)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


class ShardReader:
    """An open shard, for loaders that read many frames from one file.

    ``with ShardReader(path) as r: r.read(frames=[i], modalities=["rgb"])``.  Opening
    checks that the file is a swarmgen shard of a supported version (:class:`ShardError`
    otherwise).  ``attrs`` holds the root attributes as plain Python values.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.exists():
            raise ShardError(f"{self.path}: no such shard file; rerun `swarmgen render` to create it")
        try:
            import hdf5plugin  # noqa: F401  (registers the blosc filter for reading)
        except ImportError:  # pragma: no cover - only blosc shards need it
            pass
        try:
            self._f = h5py.File(self.path, "r")
        except OSError:
            raise self._error("not an HDF5 file (truncated or foreign)") from None
        try:
            raw = dict(self._f.attrs)
            if "format_version" not in raw:
                raise self._error("not a swarmgen shard (no format_version attribute)")
            self.attrs = {k: _plain_attr(k, v) for k, v in raw.items()}
            version = self.attrs["format_version"]
            if not isinstance(version, int) or version > FORMAT_VERSION:
                raise ShardError(
                    f"{self.path}: shard format_version {version!r} is newer than this swarmgen "
                    f"supports ({FORMAT_VERSION}); upgrade swarmgen to read it"
                )
            missing = [k for k in REQUIRED_ATTRS if k not in raw]
            if missing:
                raise self._error(f"not a complete swarmgen shard (missing attribute {missing[0]!r})")
            for key in ("seed", "shard_index", "frame_start", "frame_stop"):
                if type(self.attrs[key]) is not int:
                    raise self._error(f"attribute {key!r} is {self.attrs[key]!r:.40}, expected an integer")
            # every dataset's dtype and shape against the format, before any data is read
            self.dims = check_shard_spec(self.path, self._f)
            self.n_frames = int(self._f["position"].shape[0])
        except ShardError:
            self._f.close()
            raise
        except (OSError, ValueError, KeyError) as e:
            self._f.close()
            raise self._error(f"unreadable shard metadata ({e})") from None

    @property
    def extras(self) -> tuple[str, ...]:
        """Names of the optional truths (:data:`EXTRA_SCHEMA`) this shard holds."""
        return tuple(k for k in EXTRA_SCHEMA if isinstance(self._f.get(k), h5py.Dataset))

    @property
    def has_body(self) -> bool:
        """Whether the shard holds the physical flight's ``world_from_body`` and ``wind``."""
        return all(isinstance(self._f.get(k), h5py.Dataset) for k in BODY_SCHEMA)

    @property
    def has_sensors(self) -> bool:
        """Whether the shard holds the sensor streams (group ``sensors``)."""
        return isinstance(self._f.get(SENSORS), h5py.Group)

    def sensors(self, frames: Any = None) -> dict:
        """The sensor samples of frames ``frames`` (as in :meth:`read`): those whose time
        stamp lies in [time of a chosen frame, time of the frame after it) (after the
        shard's last frame: up to the end of what the shard holds), in time order.

        Returns ``{name: array}`` of :data:`SENSOR_SCHEMA` (M and G the samples kept).
        """
        if not self.has_sensors:
            raise ShardError(f"{self.path}: holds no sensor streams (group 'sensors'); only physical flights "
                             "have them: render the dataset with `swarmgen render --dynamics quadrotor`")
        sel = _frame_indices(frames, self.n_frames)
        chosen = np.zeros(self.n_frames, bool)
        chosen[sel] = True
        try:
            g = self._f[SENSORS]
            return sensor_window(self._f["time"][()], {k: g[k][()] for k in SENSOR_SCHEMA}, chosen)
        except (OSError, KeyError) as e:
            raise self._error(f"corrupt data in group 'sensors' ({e})") from None

    def _error(self, problem: str) -> ShardError:
        return ShardError(f"{self.path}: {problem}; delete it and rerun `swarmgen render` to re-create it")

    def read(self, frames: Any = None, modalities: Iterable[str] | None = None) -> ShardData:
        """Read a :class:`ShardData`.

        ``frames``: None (all), an int, a slice, or a sequence of local frame indices
        (0..F-1 within this shard, negatives from the end, any order, repeats allowed).
        ``modalities``: image modalities (:data:`IMAGE_MODALITIES`) and optional truths
        (:data:`EXTRA_SCHEMA`, in ``extras``) and ``"sensors"`` (the sensor streams of the
        chosen frames' windows, see :meth:`sensors`) to read; None = everything the shard
        holds.  Image modalities not asked for are ``None``; an optional truth asked for but
        not in the shard is an error that says how to render it.  Pose/time arrays (and the
        physical flight's ``world_from_body`` / ``wind``, in ``body``) are always read.
        """
        have = self.extras
        mods = (IMAGE_MODALITIES + have + ((SENSORS,) if self.has_sensors else ())
                if modalities is None else tuple(modalities))
        unknown = [m for m in mods if m not in IMAGE_MODALITIES and m not in EXTRA_SCHEMA and m != SENSORS]
        if unknown:
            raise ValueError(f"unknown modality {unknown[0]!r}; choose from "
                             f"{', '.join(IMAGE_MODALITIES + tuple(EXTRA_SCHEMA) + (SENSORS,))}")
        sensors = self.sensors(frames) if SENSORS in mods else None
        absent = [m for m in mods if m in EXTRA_SCHEMA and m not in have]
        if absent:
            raise ShardError(f"{self.path}: holds no {absent[0]!r} (rendered without it); render the dataset "
                             f"with `swarmgen render --modalities ...` naming it (see `swarmgen render --help`)")
        sel = _frame_indices(frames, self.n_frames)
        arrays: dict[str, Any] = {}
        try:
            for name in SCHEMA:
                ds = self._f[name]
                if name in IMAGE_MODALITIES and name not in mods:
                    arrays[name] = None
                elif name == "intrinsics":
                    arrays[name] = ds[()]
                elif isinstance(sel, slice):
                    arrays[name] = ds[sel]
                else:
                    out = np.empty((len(sel),) + ds.shape[1:], ds.dtype)
                    for k, i in enumerate(sel):  # chunk-aligned single-frame reads
                        ds.read_direct(out, np.s_[i], np.s_[k])
                    arrays[name] = out
            extras = {}
            for name in (m for m in mods if m in EXTRA_SCHEMA):
                ds = self._f[name]
                if isinstance(sel, slice):
                    extras[name] = ds[sel]
                else:
                    out = np.empty((len(sel),) + ds.shape[1:], ds.dtype)
                    for k, i in enumerate(sel):
                        ds.read_direct(out, np.s_[i], np.s_[k])
                    extras[name] = out
            body = None
            if self.has_body:
                name = "world_from_body"
                body = {}
                for name in BODY_SCHEMA:
                    body[name] = self._f[name][sel] if isinstance(sel, slice) else self._f[name][()][sel]
            vehicles = None
            if "vehicles" in self._f:
                name = "vehicles"
                g = self._f["vehicles"]
                vehicles = {}
                for key, (_, template, _) in VEHICLE_SCHEMA.items():
                    ds = g[key]
                    if template[0] != "F":
                        vehicles[key] = ds[()]
                    elif isinstance(sel, slice):
                        vehicles[key] = ds[sel]
                    else:
                        vehicles[key] = ds[()][sel]
        except (OSError, KeyError) as e:
            raise self._error(f"corrupt data in dataset {name!r} ({e})") from None
        # the cheap invariants of what was read: rigid camera poses, class ids in the class table
        frames_read = self.attrs["frame_start"] + np.arange(self.n_frames)[sel]
        check_poses(self.path, "world_from_camera", arrays["world_from_camera"], frames_read)
        if arrays["segmentation"] is not None:
            try:
                ids = [int(c["id"]) for c in json.loads(self.attrs["classes"])]
            except (TypeError, ValueError, KeyError):
                raise self._error("unreadable class table (attribute 'classes')") from None
            check_class_ids(self.path, "segmentation", arrays["segmentation"], ids, frames_read)
        try:
            return ShardData(attrs=dict(self.attrs), vehicles=vehicles, extras=extras or None, body=body,
                             sensors=sensors, **arrays)
        except ValueError as e:
            raise self._error(f"inconsistent contents ({e})") from None

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "ShardReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_shard(
    path: str | os.PathLike, frames: Any = None, modalities: Sequence[str] | None = None
) -> ShardData:
    """Read shard ``path`` (see :meth:`ShardReader.read` for ``frames``/``modalities``).

    Raises :class:`ShardError` naming the file for a missing, truncated, foreign or
    too-new file.
    """
    with ShardReader(path) as r:
        return r.read(frames, modalities)
