"""What is read for the frames of a SwarmDataset: shard arrays into batch buffers, the
corrupted views, labels, flight records and what the drones sent (a mixin of
:class:`SwarmDataset <swarmgen.data.SwarmDataset>`; keys in swarmgen/data/sample.py).

A read is a list of :class:`FrameRequest` (frames of one stored size): their node
arrays are decoded into batch-sized buffers (in shared memory inside a DataLoader
worker), each frame's rows a slice of them; everything a frame holds is checked on the
way: the shard's datasets against the store's spec (reader.py), and per sample the
cheap invariants (finite, rigid poses; class ids inside the class table), each failure
one :class:`swarmgen.store.ShardError` naming the file, the global frame and the drone.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..config import ConfigError
from ..config.labels import LabelConfig
from ..corrupt import corrupt_view
from ..corrupt import get as get_corruption
from ..store import BODY_SCHEMA, SENSOR_SCHEMA, ShardError, variant_path
from ..store.shard import sensor_window
from ..store.spec import POSE_TOL, class_id_mask, pose_problems
from .batching import arena, in_worker
from .sample import SwarmData

BEV_CELL_DEFAULT = LabelConfig().bev_cell  # metres: what a dataset without a recorded bev_cell used
MODALITIES = ("rgb", "depth", "segmentation", "instance", "normals", "flow", "covisibility", "overlap", "boxes",
              "bev", "body", "gnss")
# the physical flight's records (trajectory.dynamics: quadrotor): loader modality -> what the shards need
FLIGHT = {"body": "world_from_body", "gnss": "sensors"}
# the optional truths (swarmgen render --modalities): loader modality -> (shard arrays, render modality)
TRUTHS = {"normals": (("normals",), "normals"),
          "flow": (("flow_forward", "flow_backward", "flow_valid"), "flow"),
          "covisibility": (("covisibility",), "covisibility"),
          "overlap": (("overlap",), "covisibility"),
          "boxes": (("box2d", "box2d_projected", "visible_pixels", "silhouette_pixels", "visible_fraction",
                     "truncation"), "boxes"),
          "bev": (("bev_fine", "bev_vehicle", "bev_origin"), "bev")}
COVIS_MAX_DRONES = 64  # larger swarms store only the overlap (bits do not fit an integer)


@dataclass
class FrameRequest:
    """One frame to read: frame ``frame`` of dataset ``source`` (an index of ``roots``),
    drones ``drones`` (flight indices), each drone's corruption (index into
    ``corruption_types``, -1 = clean) and intensity (0 = clean); ``comm_frame``: the frame
    whose poses (and with ``comm_images`` views) the drones received, or None."""

    frame: int
    source: int
    drones: np.ndarray
    corruption: np.ndarray
    intensity: np.ndarray
    epoch: int = 0
    comm_frame: int | None = None
    comm_images: bool = False


def _modality_of(array: str) -> str | None:
    return next((t for t, (names, _) in TRUTHS.items() if array in names), None)


def flight_bits_to_sample(raw: np.ndarray, drones: np.ndarray | None, out: np.ndarray) -> None:
    """Stored covisibility words -> int64 words of the sample's drones.

    raw    : (n, H, W) uint8/16/32/64, bit j = drone j of the flight sees the pixel
    drones : (n,) the sample's flight indices, or None for the whole flight in order
    out    : (n, H, W) int64; bit k = the sample's k-th drone (``drones[k]``) sees it.
             Without a subset the word is the stored one (a uint64 word with bit 63 set
             reads as a negative int64 with the same 64 bits: test bits with
             ``(x >> k) & 1``, which is exact for k = 63 too)
    """
    if drones is None:
        np.copyto(out, raw.view(np.int64) if raw.dtype == np.uint64 else raw, casting="unsafe")
        return
    word = raw.astype(np.uint64, copy=False)
    acc = np.zeros(raw.shape, np.uint64)
    one = np.uint64(1)
    for k, j in enumerate(np.asarray(drones, np.uint64)):
        acc |= ((word >> j) & one) << np.uint64(k)
    np.copyto(out, acc.view(np.int64))


class FrameReader:
    """Reading frames into buffers; mixed into SwarmDataset (which sets the attributes used)."""

    def _drones_of(self, s: int) -> np.ndarray:
        return self.drones if self._subset else np.arange(self.manifests[s].n_drones)

    def _stored_size(self, s: int) -> tuple[int, int]:
        cam = self.manifests[s].config["trajectory"]["camera"]
        return int(cam["height"]), int(cam["width"])

    def _read(self, requests: list[FrameRequest]) -> tuple[list[SwarmData], dict[str, torch.Tensor]]:
        """Read ``requests`` (frames of one stored size) into batch buffers, stored
        dtypes: per-frame ``SwarmData`` of everything but the node images + those node
        tensors (rows of all frames in order).  The buffers are one allocation (in
        shared memory inside a worker: one descriptor when the batch is handed over)."""
        counts = [len(r.drones) for r in requests]
        sizes = {self._stored_size(r.source) for r in requests}
        if len(sizes) > 1:
            raise ConfigError(f"frames of different resolutions {sorted(sizes)} in one batch; "
                              "resize them (T.Resize((H, W)) first in the transform chain)")
        (h, w), rows = sizes.pop(), sum(counts)
        want = self.modalities
        spec: dict[str, tuple[tuple[int, ...], torch.dtype]] = {}
        if "rgb" in want:
            spec["rgb"] = ((rows, h, w, 3), torch.uint8)
        if "depth" in want:
            spec["depth"] = ((rows, h, w), torch.float32)
            spec["depth_valid"] = ((rows, h, w), torch.bool)
        if "segmentation" in want:
            spec["segmentation"] = ((rows, h, w), torch.uint8)
        if "instance" in want:
            spec["instance"] = ((rows, h, w), torch.int64)
        if "normals" in want:
            spec["normals"] = ((rows, h, w, 3), torch.float16)
        if "flow" in want:
            for k in ("flow_forward", "flow_backward"):
                spec[k] = ((rows, h, w, 2), torch.float32)
            spec["flow_valid"] = ((rows, h, w, 2), torch.uint8)
        if "covisibility" in want:  # int64 whatever the stored width (torch lacks uint16/32/64 arithmetic)
            spec["covisibility"] = ((rows, h, w), torch.int64)
        if "overlap" in want:
            self._check_counts(counts)
            spec["overlap"] = ((rows, counts[0]), torch.float32)
        comm_images = "rgb" in want and any(r.comm_images for r in requests)
        if comm_images and not all(r.comm_images for r in requests):
            raise ConfigError("a batch mixes frames with and without communicated images; use one CommModel")
        if comm_images:
            spec["rgb_comm"] = ((rows, h, w, 3), torch.uint8)
        buf = dict(zip(spec, arena(list(spec.values()), in_worker())))
        arrays = {k: v.numpy() for k, v in buf.items() if k not in ("depth_valid", "rgb_comm")}
        small, r0 = [], 0
        for req, n in zip(requests, counts):
            data = self._fill(req, {k: a[r0:r0 + n] for k, a in arrays.items()})
            if req.comm_frame is not None:
                self._fill_comm(req, data, buf["rgb_comm"].numpy()[r0:r0 + n] if comm_images else None)
            small.append(data)
            r0 += n
        nodes = {}
        for key in ("rgb", "rgb_comm", "normals", "flow_forward", "flow_backward", "flow_valid"):
            if key in buf:  # (rows, H, W, C) seen as (rows, C, H, W): a channels-last view
                nodes[key] = buf[key].permute(0, 3, 1, 2)
        if "depth" in buf:
            np.greater(arrays["depth"], 0, out=buf["depth_valid"].numpy())  # (NumPy: 2x torch.gt's speed here)
            nodes["depth"], nodes["depth_valid"] = buf["depth"][:, None], buf["depth_valid"][:, None]
        for key in ("segmentation", "instance", "covisibility", "overlap"):
            if key in buf:
                nodes[key] = buf[key]
        return small, nodes

    def _fill(self, req: FrameRequest, slots: dict[str, np.ndarray], labels: bool = True) -> SwarmData:
        """Read the views of ``req`` into ``slots`` (stored dtypes and size; ``instance``
        widened to int64); return the frame's other tensors.  Checks the frame's poses and
        class ids (module docstring)."""
        s, frame = req.source, req.frame
        root, m = self.roots[s], self.manifests[s]
        shard, local = divmod(frame, m.frames_per_shard)
        path = root / m.shards[shard]["file"]
        meta = self._shard_meta(path, self._shard_expect(m, shard))
        d = req.drones
        pick = None if len(d) == m.n_drones and bool(np.all(d == np.arange(m.n_drones))) else d
        try:
            for k, a in slots.items():
                t = _modality_of(k)  # an optional truth: absent from a later shard = the render hint
                if t is not None and not self.files.has(path, k):
                    raise ConfigError(self._lacks(path, m, t))
                if k == "segmentation" and self.class_table == "fine":
                    if not self.files.has(path, "segmentation_fine"):
                        raise ConfigError(f"{path}: rendered without fine classes (no 'segmentation_fine'); render "
                                          "it with `swarmgen render --modalities segmentation_fine` (or 'all'), "
                                          "or use classes='coarse'")
                    self.files.views(path, "segmentation_fine").read(local, pick, a)
                    self._check_classes(path, frame, d, a)
                elif k == "covisibility":
                    reader = self.files.views(path, k)
                    raw = np.empty((len(d),) + reader.view_shape, reader.dset.dtype)
                    reader.read(local, pick, raw)
                    flight_bits_to_sample(raw, pick, a)
                elif k == "overlap":
                    ov = self._overlap(path, root, m)[local]
                    a[...] = ov if pick is None else ov[np.ix_(d, d)]
                elif k == "instance":
                    reader = self.files.views(path, k)
                    raw = np.empty((len(d),) + reader.view_shape, reader.dset.dtype)
                    reader.read(local, pick, raw)
                    np.copyto(a, raw, casting="unsafe")
                else:
                    self.files.views(path, k).read(local, pick, a)
                    if k == "segmentation":
                        self._check_classes(path, frame, d, a)
            extra = {}
            if labels and "boxes" in self.modalities:
                extra.update(self._boxes(path, m, s, local, d))
            if labels and "bev" in self.modalities:
                extra.update(self._bev(path, m, local))
            if labels and "body" in self.modalities:
                body = self._flight_arrays(path, root, "body")
                extra["body_pose"] = torch.as_tensor(body["world_from_body"][local][d], dtype=torch.float32)
                extra["wind"] = torch.as_tensor(body["wind"][local][d], dtype=torch.float32)
            if labels and "gnss" in self.modalities:
                extra["gnss_error"] = torch.as_tensor(self.gnss_error(s, frame, d), dtype=torch.float32)
        except (ConfigError, ShardError):
            raise
        except (OSError, KeyError, ValueError, IndexError, TypeError) as e:
            raise ShardError(f"{path}: unreadable ({e}); delete it and rerun `swarmgen render --out {root}` "
                             "with the options that made it") from None
        self._check_poses(path, meta, local, frame, d)
        kind, level = req.corruption, req.intensity
        if "rgb" in slots:
            for i in np.flatnonzero(kind >= 0):
                self._variant(root, m, shard, local, frame, int(d[i]), slots["rgb"], i,
                              self.corruption_types[kind[i]], int(level[i]))
        f32 = torch.float32
        K = meta["intrinsics"]
        return SwarmData(
            num_nodes=len(d),
            pose=torch.as_tensor(meta["world_from_camera"][local][d], dtype=f32),
            position=torch.as_tensor(meta["position"][local][d], dtype=f32),
            quaternion=torch.as_tensor(meta["quaternion"][local][d], dtype=f32),
            intrinsics=torch.as_tensor(np.repeat(K[None], len(d), 0), dtype=f32),
            corruption=torch.from_numpy(np.asarray(kind, np.int64).copy()),
            intensity=torch.from_numpy(np.asarray(level, np.int64).copy()),
            drone=torch.from_numpy(np.asarray(d, np.int64).copy()), frame=torch.tensor([frame]),
            time=torch.tensor([float(meta["time"][local])], dtype=torch.float64), source=torch.tensor([s]), **extra)

    def _label_arrays(self, path: Path, m, modality: str) -> dict[str, np.ndarray]:
        """A shard's small per-frame label arrays of ``modality`` ("boxes": the (F, N, V)
        box arrays and the vehicle table; "bev": bev_origin), read once per process."""
        meta = self.files.cache[str(path)]
        key = "labels/" + modality
        if key not in meta:
            f = self.files.file(path)
            names = TRUTHS[modality][0] if modality == "boxes" else ("bev_origin",)
            if any(n not in f for n in names):
                raise ConfigError(self._lacks(path, m, modality))
            got = {n: self.files.array(path, n) for n in names}
            if modality == "boxes":
                V = got["box2d"].shape[2]
                g = f["vehicles"] if "vehicles" in f else None
                if g is None and V:
                    raise ShardError(f"{path}: holds boxes of {V} vehicles but no vehicle table; delete it and rerun "
                                     "`swarmgen render` with the options that made it")
                F = got["box2d"].shape[0]
                for n, shape, dt in (("instance_id", (V,), np.uint16), ("class_id", (V,), np.uint8),
                                     ("kind", (V,), np.uint8), ("moving", (V,), np.uint8),
                                     ("size", (V, 3), np.float64), ("position", (F, V, 3), np.float64),
                                     ("heading", (F, V), np.float64), ("velocity", (F, V, 3), np.float64)):
                    got["vehicles/" + n] = (self.files.array(path, "vehicles/" + n) if g is not None
                                            else np.zeros(shape, dt))
                got["vehicles/kinds"] = json.loads(g.attrs["kinds"]) if g is not None else []
            meta[key] = got
        return meta[key]

    def _vehicle_classes(self, arrays: dict) -> np.ndarray:
        """(V,) int64 class of each vehicle in the served table: the vehicle table's
        (coarse) class_id, or with ``classes="fine"`` the fine class named by its kind."""
        if self.class_table != "fine":
            return arrays["vehicles/class_id"].astype(np.int64)
        ids = {c["name"]: c["id"] for c in self.classes}
        kinds = arrays["vehicles/kinds"]
        missing = sorted({kinds[k] for k in arrays["vehicles/kind"] if kinds[k] not in ids})
        if missing:
            raise ConfigError(f"vehicle kind {missing[0]!r} has no class in the fine table "
                              f"({', '.join(ids)}); use classes='coarse'")
        return np.array([ids[kinds[k]] for k in arrays["vehicles/kind"]], np.int64)

    def _boxes(self, path: Path, m, s: int, local: int, d: np.ndarray) -> dict[str, torch.Tensor]:
        """The frame's box keys (sample.py), V padded to ``pad_vehicles`` if set."""
        a = self._label_arrays(path, m, "boxes")
        V = a["box2d"].shape[2]
        n = self._served_vehicles(s)
        if V > n or V != self._vehicle_counts[s]:
            raise ShardError(f"{path}: holds {V} vehicles, the dataset's first shard {self._vehicle_counts[s]}; "
                             "delete it and rerun `swarmgen render` with the options that made it")
        pad = n - V

        def views(name, fill, dtype):
            x = a[name][local][d].astype(dtype)
            if pad:
                x = np.concatenate([x, np.full((len(d), pad) + x.shape[2:], fill, dtype)], 1)
            return torch.from_numpy(np.ascontiguousarray(x))

        def rows(x, fill, dtype):
            x = np.asarray(x).astype(dtype)
            if pad:
                x = np.concatenate([x, np.full((pad,) + x.shape[1:], fill, dtype)], 0)
            return torch.from_numpy(np.ascontiguousarray(x))

        out = {"box2d": views("box2d", np.nan, np.float32),
               "box2d_projected": views("box2d_projected", np.nan, np.float32),
               "visible_pixels": views("visible_pixels", 0, np.int32),
               "silhouette_pixels": views("silhouette_pixels", 0, np.int32),
               "visible_fraction": views("visible_fraction", 0, np.float32),
               "truncation": views("truncation", 1, np.float32)}
        out["box_visible"] = out["visible_pixels"] > 0
        classes = self._vehicle_classes(a)
        bad = class_id_mask(classes, self._class_ids) if classes.size else classes.astype(bool)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ShardError(f"{path}: vehicle table: vehicle {k} has class id {int(classes[k])}, not in the class "
                             f"table (ids {self._class_table_text()}); delete the shard and rerun "
                             "`swarmgen render` with the options that made it")
        box3d = np.concatenate([a["vehicles/position"][local], a["vehicles/size"],
                                a["vehicles/heading"][local][:, None]], 1)
        out.update(vehicle_id=rows(a["vehicles/instance_id"], 0, np.int64),
                   vehicle_class=rows(classes, -1, np.int64),
                   vehicle_moving=rows(a["vehicles/moving"] > 0, False, bool),
                   vehicle_valid=rows(np.ones(V, bool), False, bool),
                   box3d=rows(box3d.reshape(V, 7), np.nan, np.float32),
                   vehicle_velocity=rows(a["vehicles/velocity"][local].reshape(V, 3), np.nan, np.float32),
                   num_vehicles=torch.tensor([n]))
        return out

    def _bev(self, path: Path, m, local: int) -> dict[str, torch.Tensor]:
        """The frame's BEV keys: ``bev`` (Y, X) uint8 in the served class table,
        ``bev_vehicle`` (Y, X) int64, ``bev_origin`` (1, 2) float64, ``bev_cell`` (1,)."""
        origin = self._label_arrays(path, m, "bev")["bev_origin"]
        if not (self.files.has(path, "bev_fine") and self.files.has(path, "bev_vehicle")):
            raise ConfigError(self._lacks(path, m, "bev"))
        fine = self.files.dataset(path, "bev_fine")[local]
        cls = fine if self.class_table == "fine" else self._coarse_lut()[fine]
        veh = self.files.dataset(path, "bev_vehicle")[local].astype(np.int64)
        cell = float(((m.config.get("render") or {}).get("labels") or {}).get("bev_cell", BEV_CELL_DEFAULT))
        return {"bev": torch.from_numpy(np.ascontiguousarray(cls)), "bev_vehicle": torch.from_numpy(veh),
                "bev_origin": torch.from_numpy(np.asarray(origin[local], np.float64).reshape(1, 2)),
                "bev_cell": torch.tensor([cell], dtype=torch.float64)}

    def _coarse_lut(self) -> np.ndarray:
        """(256,) uint8: coarse class id of every fine id (the table's coarse column)."""
        if getattr(self, "_lut", None) is None:
            background = next((c["id"] for c in self.coarse_classes if c["name"] == "background"), 0)
            lut = np.full(256, background, np.uint8)
            for c in self.fine_classes:
                lut[c["id"]] = c["coarse"]
            self._lut = lut
        return self._lut

    def _fill_comm(self, req: FrameRequest, data, rgb: np.ndarray | None) -> None:
        """What the drones of ``req`` sent for frame ``req.comm_frame`` (CommModel): the
        true poses then (``pose_sent``; the transform adds the noise), into ``rgb`` the
        views then (corrupted as the policy made that frame), and the stream the model
        draws from (``comm_stream`` = dataset seed, epoch, flight drone count;
        ``frame_period`` seconds)."""
        s = req.source
        m = self.manifests[s]
        traj = m.config["trajectory"]
        sent = max(int(req.comm_frame), 0)  # comm_frame < 0: nothing sent yet (edges dropped)
        data.comm_frame = torch.tensor([int(req.comm_frame) if req.comm_frame >= 0 else -1])
        data.comm_stream = torch.tensor([[int(m.seed), int(req.epoch), int(m.n_drones)]], dtype=torch.int64)
        data.frame_period = torch.tensor([float(traj["duration"]) / int(traj["frames"])], dtype=torch.float64)
        path, local, meta = self._locate(s, sent)
        self._check_poses(path, meta, local, sent, req.drones)
        data.pose_sent = torch.as_tensor(meta["world_from_camera"][local][req.drones], dtype=torch.float32)
        if "gnss" in self.modalities:
            data.gnss_error_sent = torch.as_tensor(self.gnss_error(s, sent, req.drones), dtype=torch.float32)
        if rgb is None:
            return
        kind, level = self._assignment(len(req.drones), sent, req.epoch, int(m.seed))
        past = FrameRequest(frame=sent, source=s, drones=req.drones, corruption=kind, intensity=level,
                            epoch=req.epoch)
        self._fill(past, {"rgb": rgb}, labels=False)

    def _assignment(self, n: int, frame: int, epoch: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """(n,) corruption index and intensity of each drone of ``frame``: the policy's
        pure function of (policy seed, epoch, frame, dataset seed); all clean without one."""
        if self.corruption is None:
            return np.full(n, -1, np.int64), np.zeros(n, np.int64)
        kind, level = self.corruption.assign(n, frame, epoch, seed)
        return np.asarray(kind, np.int64), np.asarray(level, np.int64)

    # --- per-sample invariants ------------------------------------------------------------
    def _check_poses(self, path: Path, meta: dict, local: int, frame: int, drones: np.ndarray) -> None:
        """The drones' stored poses at ``local`` are finite rigid transforms (judged once per
        shard for all its frames, looked up per sample)."""
        if "bad_pose" not in meta:
            # the store's rigidity test (as ShardReader, export and verify judge poses)
            (_, nonfinite), *rigid = pose_problems(meta["world_from_camera"])
            nonfinite = (nonfinite | ~np.isfinite(meta["position"]).all(-1)
                         | ~np.isfinite(meta["quaternion"]).all(-1))
            meta["bad_pose"] = nonfinite, np.logical_or.reduce([mask for _, mask in rigid])
        nonfinite, nonrigid = meta["bad_pose"]
        for bad, what in ((nonfinite, "is not finite (NaN or inf in world_from_camera, position or quaternion)"),
                          (nonrigid, f"is not a rigid transform (world_from_camera's rotation not orthonormal "
                                     f"with det 1 within {POSE_TOL:g}, or its last row not (0, 0, 0, 1))")):
            row = bad[local][drones]
            if row.any():
                k = int(drones[int(np.flatnonzero(row)[0])])
                raise ShardError(f"{path}: frame {frame} drone {k}: the stored camera pose {what}; delete the "
                                 "shard and rerun `swarmgen render` with the options that made it")

    def _class_table_text(self) -> str:
        ids = self._class_ids
        return f"0..{ids[-1]}" if self._class_ids_contiguous else ", ".join(map(str, ids))

    def _check_classes(self, path: Path, frame: int, drones: np.ndarray, seg: np.ndarray) -> None:
        """Every class id of ``seg`` (n, H, W) is in the served class table."""
        top = self._max_class_id
        if not seg.size or (int(seg.max()) <= top and self._class_ids_contiguous):
            return  # the usual case: one max over the views
        bad = class_id_mask(seg, self._class_ids)
        if bad.any():
            i = int(np.flatnonzero(bad.reshape(len(seg), -1).any(1))[0])
            raise ShardError(f"{path}: frame {frame} drone {int(drones[i])}: segmentation holds class id "
                             f"{int(seg[i][bad[i]][0])}, not in the class table (ids "
                             f"{self._class_table_text()}); delete the shard and "
                             "rerun `swarmgen render` with the options that made it")

    def _shard_meta(self, path: Path, expect: dict) -> dict:
        """The small arrays of a shard (poses, times, K), read once per process."""
        self.files.file(path, expect)
        meta = self.files.cache[str(path)]
        if "world_from_camera" not in meta:
            for k in ("world_from_camera", "position", "quaternion", "time", "intrinsics"):
                meta[k] = self.files.array(path, k)
        return meta

    # --- the physical flight's records (trajectory.dynamics: quadrotor) -------------------
    def _flight_arrays(self, path: Path, root, what: str) -> dict[str, np.ndarray]:
        """A shard's ``body`` (world_from_body, wind) or ``sensors`` streams, read once per process."""
        meta = self.files.cache[str(path)]
        key = "flight/" + what
        if key not in meta:
            f = self.files.file(path)
            names = list(BODY_SCHEMA) if what == "body" else ["sensors/" + k for k in SENSOR_SCHEMA]
            if any(n not in f for n in names):
                raise ConfigError(self._no_flight(root, "body" if what == "body" else "gnss"))
            meta[key] = {n.split("/")[-1]: self.files.array(path, n) for n in names}
        return meta[key]

    def _locate(self, s: int, frame: int) -> tuple[Path, int, dict]:
        """(shard path, local frame, its small arrays) of frame ``frame`` of dataset ``s``."""
        m = self.manifests[s]
        shard, local = divmod(int(frame), m.frames_per_shard)
        path = self.roots[s] / m.shards[shard]["file"]
        return path, local, self._shard_meta(path, self._shard_expect(m, shard))

    def _gnss_stream(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        """Dataset ``s``'s whole GNSS stream: times (G,) s, positions (G, N, 3) m (all shards)."""
        key = f"gnss-stream/{self.roots[s]}"
        self._locate(s, 0)  # opens a file first: a fresh process resets the caches
        if key not in self.files.cache:
            m = self.manifests[s]
            parts = [self._flight_arrays(*self._locate(s, m.shards[i]["frame_start"])[:1], self.roots[s], "sensors")
                     for i in sorted(m.shards)]
            self.files.cache[key] = (np.concatenate([p["gnss_time"] for p in parts]),
                               np.concatenate([p["gnss_position"] for p in parts]))
        return self.files.cache[key]

    def gnss_error(self, s: int, frame: int, drones: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) float64 metres, world: the GNSS position linearly interpolated at the
        frame's time (between the fixes before and after it, from whichever shards hold
        them; clamped to the first / last fix outside the stream) minus the true position
        (the body origin = camera centre), for ``drones`` (None: all) of frame ``frame``
        of dataset ``s`` (an index of ``roots``).  Physical flights only."""
        path, local, meta = self._locate(s, frame)
        gt, gp = self._gnss_stream(s)
        t = float(meta["time"][local])
        if gt.size == 1:
            est = gp[0]
        else:
            i = int(np.clip(np.searchsorted(gt, t, side="right") - 1, 0, gt.size - 2))
            u = float(np.clip((t - gt[i]) / (gt[i + 1] - gt[i]), 0.0, 1.0))
            est = (1.0 - u) * gp[i] + u * gp[i + 1]
        err = est - meta["position"][local]
        return err if drones is None else err[np.asarray(drones, np.int64)]

    def body(self, idx: int) -> dict[str, np.ndarray]:
        """Sample ``idx``'s body pose: ``world_from_body`` (n, 4, 4) float64 (body x
        forward, y left, z up, origin at the centre of mass) and ``wind`` (n, 3) m/s world,
        for the sample's drones (physical flights only; also modality ``"body"``)."""
        s, frame = self.index[idx]
        path, local, _ = self._locate(s, frame)
        b = self._flight_arrays(path, self.roots[s], "body")
        d = self._drones_of(s)
        return {k: v[local][d] for k, v in b.items()}

    def sensors(self, idx: int) -> dict[str, np.ndarray]:
        """The sensor samples of sample ``idx``'s frame window [t_frame, t_next frame)
        (the flight's last frame: to its end), for the sample's drones: ``imu_time`` (M,)
        s, ``gyro`` (M, n, 3) rad/s and ``accel`` (M, n, 3) m/s^2 body frame, ``gnss_time``
        (G,) s, ``gnss_position`` (G, n, 3) m world (docs/format.md; physical flights only)."""
        s, frame = self.index[idx]
        path, local, meta = self._locate(s, frame)
        streams = self._flight_arrays(path, self.roots[s], "sensors")
        chosen = np.zeros(meta["time"].shape[0], bool)
        chosen[local] = True
        w = sensor_window(meta["time"], streams, chosen)
        d = self._drones_of(s)
        return {k: v if v.ndim == 1 else v[:, d] for k, v in w.items()}

    def _overlap(self, path: Path, root, m) -> np.ndarray:
        """The shard's (F, N, N) overlap matrices, read once per process."""
        meta = self.files.cache[str(path)]
        if "overlap" not in meta:
            f = self.files.file(path)
            if "overlap" not in f:
                raise ConfigError(self._lacks(path, m, "overlap"))
            meta["overlap"] = self.files.array(path, "overlap")
        return meta["overlap"]

    def _variant(self, root, m, shard, local, frame, drone, rgb, i, name, level) -> None:
        """Replace view ``rgb[i]`` (drone ``drone``, clean) by its corrupted version."""
        key = f"{name}/{level}"
        rec = m.variants.get(key, {}).get("shards", {}).get(shard)
        path = variant_path(root, name, level, shard)
        if self.variants == "on_the_fly" or (self.variants == "auto" and rec is None):
            if get_corruption(name).needs_context:
                raise ConfigError(f"{name} cannot be computed on the fly by the loader; "
                                  f"store it with `swarmgen corrupt {root} --types {name}`")
            rgb[i] = corrupt_view(rgb[i], name, level, m.seed, frame, drone)[0]
            return
        if rec is None:
            raise ShardError(f"{path}: variant {key} of shard {shard} is not stored; run "
                             f"`swarmgen corrupt {root} --types {name} --intensities {level}` "
                             "or use variants='auto' or 'on_the_fly'")
        expect = {"corruption": name, "intensity": level, "shard_index": shard,
                  "source_sha256": m.shards[shard]["sha256"]}
        try:
            self.files.views(path, "rgb", expect).read(local, np.array([drone]), rgb[i:i + 1])
        except ShardError:
            raise
        except (OSError, KeyError, IndexError, ValueError, TypeError) as e:
            raise ShardError(f"{path}: unreadable variant file ({e}); delete it and rerun "
                             f"`swarmgen corrupt {root} --types {name} --intensities {level}`") from None
