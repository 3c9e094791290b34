"""Integrity check of a dataset against its manifest (``swarmgen verify``).

Every shard and variant file named by the manifest is checked, in this order:
present; size and sha256 as recorded (truncated / altered); a readable HDF5 file of
this dataset and format version (foreign: another dataset's shard, a file of a newer
swarmgen); shapes as the manifest says; then its contents, read view by view: no NaN or
infinite values, depth >= 0, class ids in the class table, instance ids in the
instance table, depth == 0 exactly where instance == 0, unit quaternions that agree
with ``world_from_camera``, and the global frame numbers of the shard; then the vehicle
table (group ``vehicles``, where the shard has one): every array of ``VEHICLE_SCHEMA``
with its dtype and (F, V) shape, the same vehicles (V, instance_id, class_id, kind,
moving, size) in every shard, instance ids of class ``vehicle`` in
``instance_classes``, no moving vehicle unless ``scene.traffic.mode`` is ``moving``,
parked vehicles at one pose with zero velocity, finite values and headings in
[-pi, pi).  A dataset whose shards have no group ``vehicles`` (rendered before the
table existed) passes; one where only some shards have it does not.  Physical flights
(``trajectory.dynamics: quadrotor``): ``world_from_body`` and ``wind`` (F, N, ...) and
the group ``sensors`` with the dtypes and shapes of ``BODY_SCHEMA`` / ``SENSOR_SCHEMA``,
finite values, rigid body poses (orthonormal rotation with det +1 to 1e-9, last row
0 0 0 1) whose origin is the camera position, IMU / GNSS time stamps strictly
increasing at their configured rates and covering exactly the shard's time span
([first frame's time, next frame's time), the last shard to the flight's end); a
kinematic dataset's shards hold none of these.  Each problem is
one line naming the file, what is wrong and how to fix it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import FORMAT_VERSION
from ..store import EXTRA_SCHEMA, DatasetError, load_manifest, sha256_file

QUAT_TOL = 1e-6
RENDER_FIX = "delete it and rerun `swarmgen render` with the same --out"
CORRUPT_FIX = "delete it and rerun `swarmgen corrupt` with the same types and intensities"


@dataclass
class Report:
    """Problems found (one line each) and what was checked."""

    problems: list[str] = field(default_factory=list)
    files: int = 0
    bytes: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems

    def text(self) -> str:
        if self.ok:
            return f"ok: {self.files} files, {self.bytes / 1e9:.2f} GB checked, no problems"
        return "\n".join(self.problems + [f"{len(self.problems)} problem(s) in {self.files} files checked"])


def _check_file(path: Path, rec: dict, what: str, fix: str, report: Report) -> bool:
    """Presence, size and checksum of one recorded file; True if it matches the record."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        report.problems.append(f"{path}: missing ({what} is recorded in the manifest but the file is gone); "
                               f"{fix.replace('delete it and ', '')}")
        return False
    report.files += 1
    report.bytes += size
    if size < rec["bytes"]:
        report.problems.append(f"{path}: truncated ({size} of {rec['bytes']} bytes); {fix}")
        return False
    if size != rec["bytes"]:
        report.problems.append(f"{path}: altered (size {size} != recorded {rec['bytes']} bytes); {fix}")
        return False
    if sha256_file(path) != rec["sha256"]:
        report.problems.append(f"{path}: altered (sha256 differs from the manifest: bytes changed); {fix}")
        return False
    return True


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    return v.item() if hasattr(v, "item") else v


def _open(path: Path, p: list, fix: str):
    """(h5py.File, its attributes as plain values), or None after recording the problem."""
    import h5py
    import hdf5plugin  # noqa: F401  (blosc filter)

    try:
        f = h5py.File(path, "r")
    except OSError:
        p.append(f"{path}: not an HDF5 file (truncated or foreign); {fix}")
        return None
    return f, {k: _attr(v) for k, v in f.attrs.items()}


def _first(mask: np.ndarray) -> str:
    """'frame f, drone d' of the first True of an (F, N, ...) mask."""
    idx = np.argwhere(mask)[0]
    return f"frame {idx[0]}, drone {idx[1]}" if len(idx) >= 2 else f"index {tuple(idx)}"


def _config_identity(config: dict) -> dict:
    """The manifest's form of a shard's config (no GL platform, no default modalities)."""
    from ..config.dataset import identity_dict

    return identity_dict(config)


def _truth_datasets(config: dict, n_drones: int) -> tuple[str, ...]:
    """The optional truth datasets every shard of a dataset with ``config`` holds."""
    from ..config.render import TRUTH_DATASETS

    names = []
    for m in config.get("render", {}).get("modalities", ()):
        names += [d for d in TRUTH_DATASETS.get(m, ()) if not (d == "covisibility" and n_drones > 64)]
    return tuple(names)


NORMAL_TOL = 2e-3  # |n| of a stored float16 unit normal is within 1 +- 2e-3


def _check_truths(f, truths, k: int, depth: np.ndarray, N: int, flag) -> None:
    """Frame ``k``'s optional truths: unit normals (zero where nothing was hit), finite
    flow with flags 0..7 whose surface bit is depth > 0, co-visibility bits of drones
    0..N-1 other than the pixel's own, none where nothing was hit, overlap in [0, 1]
    with a unit diagonal.  ``depth`` is (N, H, W); ``flag(kind, mask (1, N, ...), k)``."""
    hit = depth > 0
    if "normals" in truths:
        length = np.linalg.norm(f["normals"][k].astype(np.float32), axis=-1)
        flag("normal not of unit length", (np.abs(length - 1) > NORMAL_TOL)[None] & hit[None], k)
        flag("normal where nothing was hit", (length > 0)[None] & ~hit[None], k)
    if "flow_valid" in truths:
        valid = f["flow_valid"][k]                                      # (N, H, W, 2)
        flag("flow flags beyond 7", (valid > 7).any(-1)[None], k)
        flag("flow surface flag differs from depth > 0", ((valid & 1) != hit[..., None]).any(-1)[None], k)
        for name in ("flow_forward", "flow_backward"):
            flag(f"{name} not finite", ~np.isfinite(f[name][k]).all(-1)[None], k)
    if "covisibility" in truths:
        bits = f["covisibility"][k].astype(np.uint64)                    # (N, H, W)
        flag("co-visibility bit of a drone beyond the swarm", (bits >> np.uint64(N) != 0)[None]
             if N < 64 else np.zeros((1,) + bits.shape, bool), k)
        own = (bits >> np.arange(N, dtype=np.uint64)[:, None, None]) & np.uint64(1)
        flag("co-visibility bit of the pixel's own drone", (own == 1)[None], k)
        flag("co-visibility where nothing was hit", ((bits != 0) & ~hit)[None], k)
    if "overlap" in truths:
        o = f["overlap"][k]                                              # (N, N)
        flag("overlap outside [0, 1]", (~((o >= 0) & (o <= 1)))[None], k)
        flag("overlap diagonal not 1", (np.diag(o) != 1)[None, :, None], k)


def _traffic_mode(config: dict) -> str:
    """The dataset config's scene.traffic.mode (``parked`` for configs older than traffic)."""
    t = config.get("scene", {}).get("traffic", "parked")
    return t if isinstance(t, str) else t.get("mode", "parked")


VEHICLE_STATIC = ("instance_id", "class_id", "kind", "moving", "size")  # the same in every shard


def _check_vehicles(path: Path, index: int, f, a: dict, F: int, m, p: list, state: dict, fix: str) -> None:
    """The vehicle table of one open shard (see the module docstring).

    ``state`` carries what the shards seen so far had, across calls: ``has`` (shard
    index, whether it had a group), ``ref`` (shard index, its static arrays (V,) / (V, 3)
    and the (V, 3) position / (V,) heading of its first frame).
    """
    import h5py

    from ..store.shard import VEHICLE_SCHEMA

    g = f.get("vehicles")
    has = g is not None
    if "has" not in state:
        state["has"] = (index, has)
    elif state["has"][1] != has:
        j, other = state["has"]
        p.append(f"{path}: {'has' if has else 'has no'} vehicle table (group 'vehicles') but shard {j} "
                 f"{'has one' if other else 'has none'}: the shards come from different renders; {fix}")
        return
    if not has:
        return
    if not isinstance(g, h5py.Group):
        p.append(f"{path}: 'vehicles' is not an HDF5 group; {fix}")
        return
    ids = g.get("instance_id")
    V = ids.shape[0] if isinstance(ids, h5py.Dataset) and ids.ndim == 1 else None
    bad = False
    for name, (dtype, template, _) in VEHICLE_SCHEMA.items():
        ds = g.get(name)
        want = tuple({"F": F, "V": V}.get(d, d) for d in template)
        if not isinstance(ds, h5py.Dataset):
            p.append(f"{path}: vehicle table dataset 'vehicles/{name}' absent; {fix}")
        elif ds.dtype != dtype:
            p.append(f"{path}: vehicles/{name} has dtype {ds.dtype}, expected {dtype}; {fix}")
        elif V is not None and ds.shape != want:
            p.append(f"{path}: vehicles/{name} has shape {ds.shape}, expected {want} "
                     f"(F = {F} frames, V = {V} vehicles); {fix}")
        else:
            continue
        bad = True
    if bad or V is None:
        if not bad:
            p.append(f"{path}: vehicles/instance_id has shape {ids.shape}, expected (V,); {fix}")
        return
    try:
        v = {name: g[name][()] for name in VEHICLE_SCHEMA}
    except OSError as e:
        p.append(f"{path}: unreadable vehicle table ({e}); {fix}")
        return
    finite = True
    for name in ("size", "position", "heading", "velocity"):
        nf = ~np.isfinite(v[name])
        if nf.any():
            finite = False
            p.append(f"{path}: {int(nf.sum())} NaN/infinite value(s) in 'vehicles/{name}'; {fix}")
    h = v["heading"]
    out = np.isfinite(h) & ((h < -np.pi) | (h >= np.pi))
    if out.any():
        fr, k = np.argwhere(out)[0]
        p.append(f"{path}: {int(out.sum())} vehicle heading(s) outside [-pi, pi) (first: vehicle {k} at frame "
                 f"{fr}, {h[fr, k]:.6f} rad); {fix}")
    # the same vehicles in every shard
    if "ref" not in state:
        state["ref"] = (index, {n: v[n] for n in VEHICLE_STATIC}, v["position"][:1], v["heading"][:1])
    j, static, pos0, head0 = state["ref"]
    if static["instance_id"].shape[0] != V:
        p.append(f"{path}: vehicle table has V = {V} vehicles, shard {j} has {static['instance_id'].shape[0]}: "
                 f"every shard holds the same vehicles; {fix}")
        return
    differ = [n for n in VEHICLE_STATIC if not np.array_equal(v[n], static[n], equal_nan=True)]
    if differ:
        p.append(f"{path}: vehicles/{', vehicles/'.join(differ)} differ(s) from shard {j}'s: every shard holds "
                 f"the same vehicles; {fix}")
    # every vehicle is an instance of class 'vehicle'
    try:
        table = np.asarray(json.loads(a["instance_classes"]), np.int64)
        vid = [c["id"] for c in json.loads(a["classes"]) if c["name"] == "vehicle"]
    except (KeyError, TypeError, ValueError):
        p.append(f"{path}: no readable instance_classes / classes attributes to check the vehicle table against; "
                 f"{fix}")
        return
    if not vid:
        p.append(f"{path}: the class table has no class 'vehicle' but the shard has a vehicle table; {fix}")
        return
    iid = v["instance_id"].astype(np.int64)
    cls = np.where(iid < len(table), table[np.minimum(iid, len(table) - 1)], -1)
    wrong = cls != vid[0]
    if wrong.any():
        k = int(np.argmax(wrong))
        got = "beyond the instance table" if cls[k] < 0 else f"of class {cls[k]}"
        p.append(f"{path}: {int(wrong.sum())} vehicle(s) whose instance id is not of class 'vehicle' (id "
                 f"{vid[0]}) in instance_classes (first: vehicle {k}, instance id {iid[k]} {got}); {fix}")
    wrong = v["class_id"] != vid[0]
    if wrong.any():
        k = int(np.argmax(wrong))
        p.append(f"{path}: {int(wrong.sum())} vehicle(s) with class_id != {vid[0]} ('vehicle') (first: vehicle "
                 f"{k}, class_id {v['class_id'][k]}); {fix}")
    kinds = g.attrs.get("kinds")
    if kinds is not None:
        n_kinds = len(json.loads(_attr(kinds)))
        wrong = v["kind"] >= n_kinds
        if wrong.any():
            p.append(f"{path}: {int(wrong.sum())} vehicle(s) with kind beyond the group's {n_kinds} kinds; {fix}")
    # who may move
    moving = v["moving"] != 0
    mode = _traffic_mode(m.config)
    if mode != "moving" and moving.any():
        p.append(f"{path}: {int(moving.sum())} vehicle(s) with moving = 1 but the dataset's scene.traffic.mode is "
                 f"{mode!r} (nothing drives); {fix}")
        return
    if not finite:
        return
    parked = ~moving
    if (v["moving"] > 1).any():
        p.append(f"{path}: vehicles/moving holds values other than 0 and 1; {fix}")
    still = np.all(v["position"][:, parked] == pos0[:, parked], axis=-1) & (v["heading"][:, parked] == head0[:, parked])
    if not still.all():
        fr, k = np.argwhere(~still)[0]
        n = int((~still).any(axis=0).sum())
        p.append(f"{path}: {n} parked vehicle(s) (moving = 0) change position or heading (first: vehicle "
                 f"{np.flatnonzero(parked)[k]} at frame {fr}, against frame 0 of shard {j}); {fix}")
    fast = np.any(v["velocity"][:, parked] != 0, axis=-1)
    if fast.any():
        fr, k = np.argwhere(fast)[0]
        p.append(f"{path}: {int(fast.any(axis=0).sum())} parked vehicle(s) (moving = 0) with non-zero velocity "
                 f"(first: vehicle {np.flatnonzero(parked)[k]} at frame {fr}); {fix}")


RIGID_TOL = 1e-9


def _check_physical(path: Path, f, rec: dict, m, t: np.ndarray, pos: np.ndarray, p: list, fix: str) -> None:
    """The physical flight's records of one open shard (module docstring).  ``t`` (F,)
    and ``pos`` (F, N, 3) are the shard's frame times and camera positions."""
    import h5py

    from ..config import TrajectoryConfig, from_dict
    from ..store import BODY_SCHEMA, SENSOR_SCHEMA

    traj = m.config.get("trajectory", {})
    held = [k for k in BODY_SCHEMA if k in f] + (["sensors"] if "sensors" in f else [])
    if traj.get("dynamics", "kinematic") != "quadrotor":
        if held:
            p.append(f"{path}: holds {', '.join(held)} but the dataset's trajectory.dynamics is kinematic (only "
                     f"physical flights record them); {fix}")
        return
    try:
        cfg = from_dict(TrajectoryConfig, traj, "manifest.json config.trajectory")
    except Exception as e:  # a manifest this swarmgen cannot read as a config: say so once
        p.append(f"{path}: the manifest's trajectory config is unreadable ({e}); {fix}")
        return
    F, N = t.shape[0], pos.shape[1]
    g = f.get("sensors")
    if not isinstance(g, h5py.Group):
        p.append(f"{path}: no group 'sensors' (a dynamics: quadrotor flight records its IMU and GNSS); {fix}")
        return
    dims = {"F": F, "N": N}
    arrays = {}
    for where, names, schema in (("", BODY_SCHEMA, BODY_SCHEMA), ("sensors/", SENSOR_SCHEMA, SENSOR_SCHEMA)):
        for name in names:
            dtype, template, _ = schema[name]
            ds = f.get(where + name)
            ok = isinstance(ds, h5py.Dataset) and ds.dtype == dtype and len(ds.shape) == len(template)
            if ok:
                for sym, n in zip(template, ds.shape):
                    ok &= (dims.setdefault(sym, n) if isinstance(sym, str) else sym) == n
            if not ok:
                shape = tuple(dims.get(d, d) for d in template)
                got = "absent" if not isinstance(ds, h5py.Dataset) else f"{ds.dtype} {ds.shape}"
                p.append(f"{path}: dataset {where + name!r} {got}, expected {dtype} {shape}; {fix}")
                return
            try:
                arrays[where + name] = ds[()]
            except OSError as e:
                p.append(f"{path}: unreadable data in {where + name!r} ({e}); {fix}")
                return
    for name, arr in arrays.items():
        bad = ~np.isfinite(arr)
        if bad.any():
            p.append(f"{path}: {int(bad.sum())} NaN/infinite value(s) in {name!r}; {fix}")
            return
    T = arrays["world_from_body"]
    R = T[..., :3, :3]
    ortho = np.abs(np.einsum("fnji,fnjk->fnik", R, R) - np.eye(3)).max(axis=(-1, -2)) > RIGID_TOL
    flipped = np.linalg.det(R) <= 0
    row = np.any(T[..., 3, :] != (0.0, 0.0, 0.0, 1.0), axis=-1)
    for what, mask in (("a rotation that is not orthonormal", ortho), ("a reflection (det <= 0)", flipped),
                       ("a last row other than 0 0 0 1", row)):
        if mask.any():
            p.append(f"{path}: world_from_body is not rigid: {int(mask.sum())} pose(s) with {what} (first at "
                     f"{_first(mask)}); {fix}")
    if np.abs(T[..., :3, 3] - pos).max(initial=0) > RIGID_TOL:
        p.append(f"{path}: world_from_body's origin differs from the camera position (the camera sits at the "
                 f"centre of mass); {fix}")
    period = cfg.quadrotor.time_scale * cfg.duration / cfg.frames      # the physical flight's frame period, s
    q = cfg.quadrotor
    last = rec["frame_stop"] >= cfg.frames
    lo = t[0] if F else 0.0
    hi = t[-1] + 2.0 / q.rate if last else rec["frame_stop"] * period   # last shard: the flight's end
    for clock, step in (("imu_time", q.sensors.imu_every / q.rate), ("gnss_time", 1.0 / q.sensors.gnss_rate)):
        ts = arrays["sensors/" + clock]
        tol = 1e-9 * max(1.0, hi)
        if ts.size and np.any(np.diff(ts) <= 0):
            p.append(f"{path}: sensors/{clock} is not strictly increasing; {fix}")
        elif ts.size > 1 and np.abs(np.diff(ts) - step).max() > 1e-6:
            p.append(f"{path}: sensors/{clock} is not sampled every {step:g} s (the configured rate); {fix}")
        elif ts.size and (ts[0] < lo - tol or ts[-1] > hi + tol or (not last and ts[-1] >= hi - tol)):
            p.append(f"{path}: sensors/{clock} spans [{ts[0]:.6f}, {ts[-1]:.6f}] s, outside the shard's "
                     f"[{lo:.6f}, {hi:.6f}{']' if last else ')'} s; {fix}")
        elif not ts.size and hi - lo >= step:
            p.append(f"{path}: sensors/{clock} is empty but the shard spans {hi - lo:.3f} s; {fix}")
        elif ts.size and (ts[0] - lo >= step + tol or (not last and hi - ts[-1] > step + tol)):
            p.append(f"{path}: sensors/{clock} [{ts[0]:.6f}, {ts[-1]:.6f}] s does not cover the shard's "
                     f"[{lo:.6f}, {hi:.6f}) s (a gap of more than one sample at an end); {fix}")


def _check_shard_contents(path: Path, index: int, m, report: Report, fix: str = RENDER_FIX,
                          vehicles: dict | None = None) -> None:
    import h5py
    import hdf5plugin  # noqa: F401  (blosc filter)

    p = report.problems
    rec = m.shards[index]
    cam = m.config["trajectory"]["camera"]
    F, N, H, W = rec["frame_stop"] - rec["frame_start"], m.n_drones, cam["height"], cam["width"]
    opened = _open(path, p, fix)
    if opened is None:
        return
    f, a = opened
    with f:
        version = a.get("format_version")
        if version is None:
            p.append(f"{path}: foreign (not a swarmgen shard: no format_version attribute); {fix}")
            return
        if version != m.format_version or version > FORMAT_VERSION:
            p.append(f"{path}: format_version {version} != the dataset's {m.format_version} "
                     f"(this swarmgen reads {FORMAT_VERSION}); {fix}")
            return
        try:
            config = json.loads(a["config"])
        except (KeyError, TypeError, ValueError):
            p.append(f"{path}: foreign (no readable config attribute); {fix}")
            return
        if _config_identity(config) != m.config or a.get("seed") != m.seed:
            p.append(f"{path}: foreign (made by another dataset: seed {a.get('seed')} / config differ from "
                     f"the manifest's seed {m.seed}); {fix}")
            return
        if (a.get("shard_index"), a.get("frame_start"), a.get("frame_stop")) != \
                (index, rec["frame_start"], rec["frame_stop"]):
            p.append(f"{path}: foreign (it is shard {a.get('shard_index')} with frames "
                     f"[{a.get('frame_start')}, {a.get('frame_stop')}), the manifest expects shard {index} with "
                     f"[{rec['frame_start']}, {rec['frame_stop']})); {fix}")
            return
        want = {"rgb": (F, N, H, W, 3), "depth": (F, N, H, W), "segmentation": (F, N, H, W),
                "instance": (F, N, H, W), "position": (F, N, 3), "quaternion": (F, N, 4),
                "world_from_camera": (F, N, 4, 4), "time": (F,), "frame_index": (F,), "intrinsics": (3, 3)}
        for name, shape in want.items():
            ds = f.get(name)
            if not isinstance(ds, h5py.Dataset) or ds.shape != shape:
                got = "absent" if not isinstance(ds, h5py.Dataset) else f"shape {ds.shape}"
                p.append(f"{path}: dataset {name!r} {got}, expected shape {shape}; {fix}")
                return
        truths = _truth_datasets(m.config, N)
        dims = {"F": F, "N": N, "H": H, "W": W}
        if isinstance(f.get("vehicles/instance_id"), h5py.Dataset):
            dims["V"] = f["vehicles/instance_id"].shape[0]
        for name in truths:
            ds = f.get(name)
            dtypes, template, _ = EXTRA_SCHEMA[name]
            ok = isinstance(ds, h5py.Dataset) and ds.dtype in dtypes and len(ds.shape) == len(template)
            if ok:  # other symbols (BEV cells Y, X) are bound by the first array that has them
                for sym, n in zip(template, ds.shape):
                    ok &= (dims.setdefault(sym, n) if isinstance(sym, str) else sym) == n
            if not ok:
                shape = tuple(dims.get(d, d) for d in template)
                got = "absent" if not isinstance(ds, h5py.Dataset) else f"{ds.dtype} {ds.shape}"
                p.append(f"{path}: dataset {name!r} {got}, expected {'/'.join(map(str, dtypes))} {shape} "
                         f"(the dataset was rendered with it); {fix}")
                return
        class_ids = np.array(sorted(c["id"] for c in json.loads(a["classes"])))
        coarse_of_fine = None
        if "segmentation_fine" in truths:
            if "fine_classes" not in a:
                p.append(f"{path}: no fine_classes attribute beside segmentation_fine; {fix}")
                return
            table = json.loads(a["fine_classes"])
            coarse_of_fine = np.zeros(max(c["id"] for c in table) + 1, np.int64) - 1
            for c in table:
                coarse_of_fine[c["id"]] = c["coarse"]
        n_instances = len(json.loads(a["instance_classes"])) if "instance_classes" in a else None
        try:
            q, T = f["quaternion"][()], f["world_from_camera"][()]
            pos, t, fi, K = f["position"][()], f["time"][()], f["frame_index"][()], f["intrinsics"][()]
            seen: dict[str, tuple[int, str]] = {}

            def flag(kind: str, mask: np.ndarray, offset: int = 0):
                if mask.any() and kind not in seen:
                    idx = np.argwhere(mask)[0]
                    seen[kind] = (int(mask.sum()), f"frame {idx[0] + offset}, drone {idx[1]}")
                elif mask.any():
                    seen[kind] = (seen[kind][0] + int(mask.sum()), seen[kind][1])

            for k in range(F):  # one frame at a time: constant memory
                depth, seg = f["depth"][k][None], f["segmentation"][k][None]
                inst, rgb = f["instance"][k][None], f["rgb"][k]
                flag("depth NaN", np.isnan(depth), k)
                flag("depth infinite", np.isinf(depth), k)
                flag("depth negative", depth < 0, k)
                flag("class id not in the class table", ~np.isin(seg, class_ids), k)
                if n_instances is not None:
                    flag("instance id beyond the instance table", inst >= n_instances, k)
                flag("depth == 0 differs from instance == 0", (depth == 0) != (inst == 0), k)
                del rgb
                _check_truths(f, truths, k, depth[0], N, flag)
                if "segmentation_fine" in truths and coarse_of_fine is not None:
                    fine = f["segmentation_fine"][k]
                    flag("fine class id not in the fine table", fine[None] >= len(coarse_of_fine), k)
                    flag("fine class's coarse class differs from segmentation",
                         (coarse_of_fine[np.minimum(fine, len(coarse_of_fine) - 1)] != seg[0])[None], k)
                for name in ("visible_fraction", "truncation"):
                    if name in truths:
                        v = f[name][k]
                        flag(f"{name} outside [0, 1]", (~((v >= 0) & (v <= 1)))[None], k)
        except OSError as e:
            p.append(f"{path}: unreadable data ({e}); {fix}")
            return
        for kind, (count, where) in seen.items():
            p.append(f"{path}: {count} pixel(s) with {kind} (first at {where}); {fix}")
        for name, arr in (("position", pos), ("quaternion", q), ("world_from_camera", T), ("time", t),
                          ("intrinsics", K)):
            bad = ~np.isfinite(arr)
            if bad.any():
                p.append(f"{path}: {int(bad.sum())} NaN/infinite value(s) in {name!r}; {fix}")
        norm = np.linalg.norm(q, axis=-1)
        off = np.abs(norm - 1.0) > QUAT_TOL
        if off.any():
            p.append(f"{path}: {int(off.sum())} non-unit quaternion(s) (|q| = {norm[off].flat[0]:.6f} at "
                     f"{_first(off)}); {fix}")
        else:
            from scipy.spatial.transform import Rotation

            R = Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(F, N, 3, 3)
            dis = np.abs(R - T[..., :3, :3]).max(axis=(-1, -2)) > 1e-6
            if dis.any():
                p.append(f"{path}: quaternion disagrees with world_from_camera at {_first(dis)}; {fix}")
        if np.abs(pos - T[..., :3, 3]).max(initial=0) > 1e-9:
            p.append(f"{path}: position disagrees with world_from_camera's translation; {fix}")
        if not np.array_equal(fi, np.arange(rec["frame_start"], rec["frame_stop"])):
            p.append(f"{path}: frame_index is not {rec['frame_start']}..{rec['frame_stop'] - 1}; {fix}")
        _check_vehicles(path, index, f, a, F, m, p, {} if vehicles is None else vehicles, fix)
        _check_physical(path, f, rec, m, t, pos, p, fix)


def _check_variant_contents(path: Path, key: str, v: dict, index: int, m, report: Report) -> None:

    p, fix = report.problems, CORRUPT_FIX
    rec = m.shards.get(index)
    cam = m.config["trajectory"]["camera"]
    opened = _open(path, p, fix)
    if opened is None:
        return
    f, a = opened
    with f:
        got = (a.get("corruption"), a.get("intensity"), a.get("shard_index"), a.get("seed"))
        if got != (v["corruption"], v["intensity"], index, m.seed):
            p.append(f"{path}: foreign (holds {got[0]}/{got[1]} of shard {got[2]}, seed {got[3]}; the manifest "
                     f"expects {key} of shard {index}, seed {m.seed}); {fix}")
            return
        if a.get("format_version") != m.format_version:
            p.append(f"{path}: format_version {a.get('format_version')} != the dataset's {m.format_version}; {fix}")
            return
        if rec is not None:
            shape = (rec["frame_stop"] - rec["frame_start"], m.n_drones, cam["height"], cam["width"], 3)
            if "rgb" not in f or f["rgb"].shape != shape:
                p.append(f"{path}: rgb shape {f['rgb'].shape if 'rgb' in f else 'absent'} != {shape}; {fix}")
                return
            try:
                for k in range(shape[0]):
                    f["rgb"][k]
                for name in json.loads(a.get("params", "[]")):
                    if not np.isfinite(f[name][()]).all():
                        p.append(f"{path}: NaN/infinite values in parameter {name!r}; {fix}")
            except (OSError, KeyError) as e:
                p.append(f"{path}: unreadable data ({e}); {fix}")


def verify_dataset(directory: str | os.PathLike, contents: bool = True) -> Report:
    """Check dataset ``directory`` against its manifest; ``contents=False`` checks only
    presence, sizes and checksums (no decoding).  Never raises for a damaged dataset:
    every finding is a line of :attr:`Report.problems`."""
    directory = Path(directory)
    report = Report()
    try:
        m = load_manifest(directory)
    except DatasetError as e:
        report.problems.append(str(e))
        return report
    if m.format_version != FORMAT_VERSION:
        report.problems.append(f"{directory}/manifest.json: format_version {m.format_version} is not "
                               f"{FORMAT_VERSION}; re-render the dataset with this swarmgen")
    vehicles: dict = {}  # what the vehicle tables of the shards checked so far hold
    for i in range(m.n_shards):
        rec = m.shards.get(i)
        if rec is None:
            report.problems.append(f"{directory}: shard {i} not rendered yet (not in the manifest); "
                                   "rerun `swarmgen render` with the same --out to finish it")
            continue
        path = directory / rec["file"]
        if _check_file(path, rec, f"shard {i}", RENDER_FIX, report) and contents:
            _check_shard_contents(path, i, m, report, vehicles=vehicles)
    for key, v in sorted(m.variants.items()):
        for i in range(m.n_shards):
            rec = v["shards"].get(i)
            if rec is None:
                report.problems.append(f"{directory}: variant {key} lacks shard {i}; rerun `swarmgen corrupt`")
                continue
            path = directory / rec["file"]
            if not _check_file(path, rec, f"variant {key} of shard {i}", CORRUPT_FIX, report):
                continue
            if i in m.shards and rec["source_sha256"] != m.shards[i]["sha256"]:
                report.problems.append(f"{path}: stale (made from another version of shard {i}); {CORRUPT_FIX}")
            elif contents:
                _check_variant_contents(path, key, v, i, m, report)
    return report
