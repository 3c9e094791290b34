"""SwarmDataset: one sample = one frame of the whole swarm, as a PyG ``Data`` graph.

    from swarmgen.data import SwarmDataset, SwarmLoader, TrainPolicy
    ds = SwarmDataset("data/nh16", split="train", threshold=25.0, corruption=TrainPolicy())
    loader = SwarmLoader(ds, batch_size=4, num_workers=2, shuffle=True)   # PyG Batch per step

(``torch_geometric.loader.DataLoader`` works too; SwarmLoader skips its collation
copy, see batching.py.)

Keys of every sample (N drones, H x W pixels; node-level tensors have N first, so
PyG's ``Batch`` concatenates them into one block-diagonal graph of B*N nodes):

    images            (N, 3, H, W)  float32 normalised (default ImageNet mean/std), or
                                    uint8 with ``dtype="uint8"`` (normalise on the device
                                    with :func:`normalize`)
    depth             (N, 1, H, W)  float32 metres, 0 where invalid
    depth_valid       (N, 1, H, W)  bool (rendered surface and, if set, depth <= depth_cap)
    segmentation      (N, H, W)     int64 class ids (uint8 with ``dtype="uint8"``)
    instance          (N, H, W)     int64 instance ids        (with "instance" in modalities)
    pose              (N, 4, 4)     float32 world_from_camera (OpenCV camera axes)
    position          (N, 3)        float32 metres
    quaternion        (N, 4)        float32 (w, x, y, z)
    intrinsics        (N, 3, 3)     float32, scaled to the output size
    corruption        (N,)          int64 index into ``corruption_types`` (-1 = clean)
    intensity         (N,)          int64 1..5 (0 = clean)
    drone             (N,)          int64 drone index in the flight
    edge_index        (2, E)        int64, column (j, i) = message from j to i
    edge_attr         (E, 10)       float32 pose of j in i's camera frame (see graph.py)
    frame, time, source  (1,)       frame index, seconds, index of the dataset directory

Splits are contiguous frame blocks with gaps (see splits.py); ``split="all"`` takes
every frame (for splits by whole datasets, pass different directories).  HDF5 files
are opened lazily in each process that reads (DataLoader workers included).

``root`` may be a campaign directory (``swarmgen campaign run``; or a list mixing
campaigns and datasets): its finished runs are served together, ``where={"drones": 16,
"scene_seed": range(8)}`` keeps runs whose parameters match (a value, a collection, or
a predicate per key), ``split_by="runs"`` assigns whole runs (flights) to train / val /
test by ``fractions`` instead of frame blocks, and ``ds.run_params[sample.source]``
gives a sample's run parameters.  Runs with different drone counts batch into one PyG
graph; different resolutions need ``size=``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import cv2
import h5py
import numpy as np
import torch
# imported here, not lazily: importing torch_geometric (which pulls in triton through
# torch._dynamo) after Mesa's software GL was used in this process segfaults
from torch_geometric.data import Data

from ..config import ConfigError
from ..corrupt import corrupt_view, get as get_corruption
from ..store import ShardError, load_manifest, shard_name, variant_path
from .batching import Prebatched, assemble, empty, in_worker
from .graph import edge_features, knn_graph, radius_graph
from .policy import EvalPolicy, TrainPolicy
from .reader import ViewReader
from .splits import block_splits

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
MODALITIES = ("rgb", "depth", "segmentation", "instance")


def normalize(images: torch.Tensor, mean=IMAGENET_MEAN, std=IMAGENET_STD) -> torch.Tensor:
    """uint8 (..., 3, H, W) -> float32 normalised, on whatever device ``images`` is."""
    m = torch.tensor(mean, device=images.device, dtype=torch.float32).view(3, 1, 1) * 255.0
    s = torch.tensor(std, device=images.device, dtype=torch.float32).view(3, 1, 1) * 255.0
    return (images.float() - m) / s


def attention_mask(batch) -> torch.Tensor:
    """(B, N, N) bool dense mask of a batched graph: mask[b, i, j] = j sends to i."""
    from torch_geometric.utils import to_dense_adj

    adj = to_dense_adj(batch.edge_index, batch.batch)  # adj[b, src, dst]
    return adj.transpose(1, 2).bool()


def _matches(params: dict, where: dict) -> bool:
    for key, want in where.items():
        if key not in params:  # runs of one campaign may vary different axes
            return False
        value = params[key]
        if callable(want):
            ok = want(value)
        elif isinstance(want, (list, tuple, set, frozenset, range)):
            ok = value in want
        else:
            ok = value == want
        if not ok:
            return False
    return True


def expand_roots(roots, where: dict | None) -> tuple[list[Path], list[dict]]:
    """Dataset directories of ``roots``, campaign directories expanded into their runs
    (filtered by ``where``), with each one's run parameters ({} for a plain dataset)."""
    out, params = [], []
    for r in map(Path, roots):
        if (r / "manifest.json").exists() or not (r / "campaign.json").exists():
            if where:
                raise ConfigError(f"{r}: where= filters the runs of a campaign directory; this is a single dataset")
            out.append(r)
            params.append({})
            continue
        from ..campaign.manifest import load_runs  # a campaign: OUT/campaign.json + OUT/runs/<id>/

        runs = load_runs(r)
        keys = sorted({k for run in runs for k in run.params})
        unknown = sorted(set(where or {}) - set(keys))
        if unknown:
            raise ConfigError(f"where: {r} has no run parameter {unknown[0]!r}; its runs vary {', '.join(keys)}")
        chosen = [run for run in runs if _matches(run.params, where or {})]
        if not chosen:
            raise ConfigError(f"where={where!r} matches none of the {len(runs)} runs of {r}")
        for run in chosen:
            if not run.complete:
                raise ShardError(f"{run.path}: campaign run {run.id} is not finished ({run.shards_done} of "
                                 f"{run.n_shards} shards); finish it with `swarmgen campaign run` (see "
                                 f"`swarmgen campaign status {r}`)")
            out.append(run.path)
            params.append({"run": run.id, **run.params})
    return out, params


class SwarmDataset(torch.utils.data.Dataset):
    def __init__(self, root: str | Path | Sequence[str | Path], split: str = "train", *,
                 fractions=(0.75, 0.15, 0.10), block: int = 50, gap: int = 2, split_seed: int = 0,
                 frames: Sequence[int] | None = None, stride: int = 1,
                 modalities: Sequence[str] = ("rgb", "depth", "segmentation"),
                 size: tuple[int, int] | None = None, drones: Sequence[int] | None = None,
                 depth_cap: float | None = None, graph: str = "radius", threshold: float = 25.0,
                 k: int = 4, self_loops: bool = False, corruption: TrainPolicy | EvalPolicy | None = None,
                 variants: str = "stored", dtype: str = "float", mean=IMAGENET_MEAN, std=IMAGENET_STD,
                 where: dict | None = None, split_by: str = "frames"):
        roots = [root] if isinstance(root, (str, Path)) else list(root)
        if split_by not in ("frames", "runs"):
            raise ConfigError(f"split_by must be 'frames' or 'runs', got {split_by!r}")
        self.roots, self.run_params = expand_roots(roots, where)
        bad = sorted(set(modalities) - set(MODALITIES))
        if bad:
            raise ConfigError(f"unknown modality {bad[0]!r}; valid: {', '.join(MODALITIES)}")
        if split not in ("train", "val", "test", "all"):
            raise ConfigError(f"split must be train, val, test or all, got {split!r}")
        if graph not in ("radius", "knn"):
            raise ConfigError(f"graph must be 'radius' or 'knn', got {graph!r}")
        if variants not in ("stored", "on_the_fly"):
            raise ConfigError(f"variants must be 'stored' or 'on_the_fly', got {variants!r}")
        if dtype not in ("float", "uint8"):
            raise ConfigError(f"dtype must be 'float' or 'uint8', got {dtype!r}")
        self.manifests = [load_manifest(r) for r in self.roots]
        tables = [m.config.get("scene", {}).get("classes") for m in self.manifests]
        if any(t != tables[0] for t in tables):
            raise ConfigError(f"{self.roots[[t != tables[0] for t in tables].index(True)]}: its class table differs "
                              f"from {self.roots[0]}'s; combine datasets with the same classes")
        # [{"id", "name", "color"}, ...] in id order: the segmentation classes
        self.classes = sorted(tables[0] or [], key=lambda c: c["id"])
        for r, m in zip(self.roots, self.manifests):
            missing = [i for i in range(m.n_shards) if i not in m.shards]
            if missing:
                raise ShardError(f"{r / shard_name(missing[0])}: shard not rendered; finish `swarmgen render {r}`")
        self.modalities = tuple(modalities)
        self.size, self.depth_cap = size, depth_cap
        self.graph, self.threshold, self.k, self.self_loops = graph, threshold, k, self_loops
        self.corruption, self.variants, self.dtype = corruption, variants, dtype
        self.mean, self.std = mean, std
        n_drones = self.manifests[0].n_drones
        self._subset = drones is not None
        self.drones = np.arange(n_drones) if drones is None else np.asarray(drones, np.int64)
        if any(m.n_drones != n_drones for m in self.manifests) and drones is not None:
            raise ConfigError("drones= needs datasets with equal drone counts")
        if self.drones.size and (self.drones.min() < 0 or self.drones.max() >= n_drones):
            raise ConfigError(f"drones: indices must be in 0..{n_drones - 1}")
        self.corruption_types = tuple(corruption.types) if corruption is not None else ()
        for t in self.corruption_types:
            get_corruption(t)
        if stride < 1:
            raise ConfigError(f"stride must be >= 1, got {stride}")
        index = []
        held = None  # split by runs: whole flights per split (block_splits over runs, no gaps needed)
        if split_by == "runs" and split != "all" and frames is None:
            if len(self.roots) < 2:
                raise ConfigError("split_by='runs' needs several runs (a campaign or a list of datasets)")
            held = set(block_splits(len(self.roots), fractions, 1, 0, split_seed)[split].tolist())
        for s, m in enumerate(self.manifests):
            if frames is not None:
                chosen = np.asarray(frames, np.int64)
                if chosen.size and (chosen.min() < 0 or chosen.max() >= m.n_frames):
                    raise ConfigError(f"frames: indices must be in 0..{m.n_frames - 1} for {self.roots[s]}")
            elif held is not None:
                chosen = np.arange(m.n_frames) if s in held else np.arange(0)
            elif split == "all":
                chosen = np.arange(m.n_frames)
            else:
                chosen = block_splits(m.n_frames, fractions, block, gap, split_seed)[split]
            index += [(s, int(f)) for f in chosen[::stride]]
        self.index = index
        self._epoch = torch.zeros(1, dtype=torch.int64).share_memory_()  # seen by workers
        self._mean_hwc = torch.tensor(mean, dtype=torch.float32) * 255.0  # for channels-last bytes
        self._inv_std_hwc = 1.0 / (torch.tensor(std, dtype=torch.float32) * 255.0)
        self._files: dict[str, h5py.File] = {}
        self._readers: dict[tuple[str, str], ViewReader] = {}
        self._meta: dict[str, dict] = {}
        self._pid = None

    # --- bookkeeping -----------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.index)

    def set_epoch(self, epoch: int) -> None:
        """Select the training corruptions of ``epoch`` (call before iterating, as for
        DistributedSampler; works with persistent workers)."""
        self._epoch[0] = int(epoch)

    def _file(self, path: Path, expect: dict | None = None) -> h5py.File:
        """Open ``path`` once per process; ``expect`` = attributes it must have."""
        if self._pid != os.getpid():  # a fresh (worker) process: never share HDF5 handles
            self._files, self._readers, self._meta, self._pid = {}, {}, {}, os.getpid()
        key = str(path)
        if key not in self._files:
            import hdf5plugin  # noqa: F401  (blosc filter)

            try:
                self._files[key] = h5py.File(path, "r")
            except FileNotFoundError:
                raise ShardError(f"{path}: missing; rerun the command that makes it "
                                 "(`swarmgen render` / `swarmgen corrupt`)") from None
            except OSError:
                raise ShardError(f"{path}: not a readable HDF5 file (truncated or foreign); delete it "
                                 "and rerun the command that makes it") from None
            attrs = self._files[key].attrs
            for k, v in (expect or {}).items():
                if k == "config":  # compare what decides the arrays: seed, scene, trajectory
                    import json

                    try:
                        cfg = json.loads(attrs.get("config", "{}"))
                    except ValueError:
                        cfg = {}
                    got = {n: cfg.get(n) for n in v}
                else:
                    got = attrs.get(k)
                    got = got.item() if hasattr(got, "item") else got
                if got != v:
                    self._files.pop(key).close()
                    what = k if k == "config" else f"{k} = {got!r}, expected {v!r}"
                    raise ShardError(f"{path}: belongs to another dataset or shard ({what} differs); "
                                     "delete it and rerun the command that makes it")
        return self._files[key]

    def _shard_expect(self, m, shard: int) -> dict:
        rec = m.shards[shard]
        return {"shard_index": shard, "frame_start": rec["frame_start"], "frame_stop": rec["frame_stop"],
                "seed": m.seed, "config": {k: m.config.get(k) for k in ("seed", "scene", "trajectory")}}

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_files"], state["_pid"] = {}, None  # handles never cross processes
        state["_readers"], state["_meta"] = {}, {}
        return state

    # --- samples and batches --------------------------------------------------------------
    def __getitem__(self, idx: int) -> Data:
        """One frame of the swarm as a PyG ``Data`` (keys in the module docstring)."""
        small, nodes = self._load([idx])
        return Data(**small[0].to_dict(), **nodes)

    def __getitems__(self, indices: Sequence[int]) -> Prebatched:
        """The frames ``indices`` as one block-diagonal ``Batch``, images decoded in place
        (used by DataLoader; :class:`SwarmLoader` passes it through without a copy)."""
        small, nodes = self._load(list(indices))
        return Prebatched(assemble(small, nodes))

    def _drones_of(self, s: int) -> np.ndarray:
        return self.drones if self._subset else np.arange(self.manifests[s].n_drones)

    def _out_size(self, s: int) -> tuple[int, int]:
        if self.size is not None:
            return tuple(self.size)
        cam = self.manifests[s].config["trajectory"]["camera"]
        return int(cam["height"]), int(cam["width"])

    def _load(self, indices: list[int]) -> tuple[list[Data], dict[str, torch.Tensor]]:
        """Read ``indices`` into batch buffers: per-frame small graphs + node tensors."""
        if not indices:
            raise ValueError("no indices: a batch needs at least one frame")
        where = [self.index[i] for i in indices]
        counts = [len(self._drones_of(s)) for s, _ in where]
        sizes = {self._out_size(s) for s, _ in where}
        if len(sizes) > 1:
            raise ConfigError(f"frames of different resolutions {sorted(sizes)} in one batch; "
                              "pass size=(H, W) to SwarmDataset")
        (h, w), rows, shared = sizes.pop(), sum(counts), in_worker()
        u8 = self.dtype == "uint8"
        want = self.modalities
        # raw buffers, stored dtypes; those delivered as they are live in shared memory
        buf = {}
        if "rgb" in want:
            buf["rgb"] = empty((rows, h, w, 3), torch.uint8, shared and u8)
        if "depth" in want:
            buf["depth"] = empty((rows, h, w), torch.float32, shared)
        if "segmentation" in want:
            buf["segmentation"] = empty((rows, h, w), torch.uint8, shared and u8)
        if "instance" in want:
            buf["instance"] = np.empty((rows, h, w), np.uint16)
        arrays = {k: v.numpy() if isinstance(v, torch.Tensor) else v for k, v in buf.items()}
        small, r0 = [], 0
        for (s, frame), n in zip(where, counts):
            slots = {k: a[r0:r0 + n] for k, a in arrays.items()}
            small.append(self._fill(s, frame, slots))
            r0 += n
        nodes = {}
        if "rgb" in want:  # (rows, H, W, 3) bytes seen as (rows, 3, H, W): a channels-last view
            img = buf["rgb"]
            if not u8:
                # cast, then in place: 2.5x faster than one type-promoting torch.sub(out=)
                img = empty((rows, h, w, 3), torch.float32, shared).copy_(img)
                img.sub_(self._mean_hwc).mul_(self._inv_std_hwc)
            nodes["images"] = img.permute(0, 3, 1, 2)
        if "depth" in want:
            depth = buf["depth"]
            valid = empty((rows, h, w), torch.bool, shared)
            np.greater(arrays["depth"], 0, out=valid.numpy())  # depth_cap zeroed what lies beyond it
                                                               # (NumPy: 2x torch.gt's speed here)
            nodes["depth"], nodes["depth_valid"] = depth[:, None], valid[:, None]
        if "segmentation" in want:  # raw bytes in uint8 mode (cast on the device), else int64
            seg = buf["segmentation"]
            if not u8:
                seg = empty((rows, h, w), torch.int64, shared).copy_(seg)
            nodes["segmentation"] = seg
        if "instance" in want:
            inst = empty((rows, h, w), torch.int64, shared)
            np.copyto(inst.numpy(), arrays["instance"], casting="unsafe")
            nodes["instance"] = inst
        return small, nodes

    def _fill(self, s: int, frame: int, slots: dict[str, np.ndarray]) -> Data:
        """Write frame ``frame`` of dataset ``s`` into ``slots`` (stored dtypes, output
        size); return the frame's small tensors as a ``Data``."""
        root, m = self.roots[s], self.manifests[s]
        shard, local = divmod(frame, m.frames_per_shard)
        path = root / m.shards[shard]["file"]
        meta = self._shard_meta(path, self._shard_expect(m, shard))
        d = self._drones_of(s)
        pick = None if len(d) == m.n_drones and bool(np.all(d == np.arange(m.n_drones))) else d
        H, W = meta["size"]
        resize = (H, W) != next(iter(slots.values())).shape[1:3] if slots else False
        # read at the stored size: straight into the slots unless we resize afterwards
        raw = {k: (np.empty((len(d), H, W) + v.shape[3:], v.dtype) if resize else v) for k, v in slots.items()}
        try:
            for k, a in raw.items():
                self._reader(path, k).read(local, pick, a)
        except (OSError, KeyError, ValueError) as e:
            raise ShardError(f"{path}: unreadable ({e}); delete it and rerun `swarmgen render`") from None

        if "depth" in raw and self.depth_cap is not None:  # before any resize: beyond the cap = invalid
            dep = raw["depth"]
            dep[dep > self.depth_cap] = 0

        kind, level = self._assignment(len(d), frame, m.seed)
        if "rgb" in raw:
            for i in np.flatnonzero(kind >= 0):
                self._variant(root, m, shard, local, frame, int(d[i]), raw["rgb"], i,
                              self.corruption_types[kind[i]], int(level[i]))
        K = meta["intrinsics"]
        if resize:
            rgb, depth, seg, inst, K = self._resize(raw.get("rgb"), raw.get("depth"), raw.get("segmentation"),
                                                    raw.get("instance"), K, (H, W))
            for k, v in (("rgb", rgb), ("depth", depth), ("segmentation", seg), ("instance", inst)):
                if v is not None:
                    np.copyto(slots[k], v, casting="unsafe")

        pose = meta["world_from_camera"][local][d]
        position = meta["position"][local][d]
        ei = (radius_graph(position, self.threshold, self.self_loops) if self.graph == "radius"
              else knn_graph(position, self.k, self.self_loops))
        f32 = torch.float32
        return Data(
            num_nodes=len(d),
            pose=torch.as_tensor(pose, dtype=f32), position=torch.as_tensor(position, dtype=f32),
            quaternion=torch.as_tensor(meta["quaternion"][local][d], dtype=f32),
            intrinsics=torch.as_tensor(np.repeat(K[None], len(d), 0), dtype=f32),
            edge_index=torch.from_numpy(ei), edge_attr=torch.from_numpy(edge_features(pose, ei)),
            corruption=torch.from_numpy(kind), intensity=torch.from_numpy(level),
            drone=torch.from_numpy(d.copy()), frame=torch.tensor([frame]),
            time=torch.tensor([float(meta["time"][local])], dtype=torch.float64), source=torch.tensor([s]))

    def _shard_meta(self, path: Path, expect: dict) -> dict:
        """The small arrays of a shard (poses, times, K), read once per process."""
        f = self._file(path, expect)
        key = str(path)
        if key not in self._meta:
            try:
                self._meta[key] = {
                    **{k: f[k][()] for k in ("world_from_camera", "position", "quaternion", "time")},
                    "intrinsics": f["intrinsics"][()].astype(np.float64),
                    "size": tuple(f[next(n for n in MODALITIES if n in f)].shape[2:4])}
            except (OSError, KeyError, StopIteration) as e:
                raise ShardError(f"{path}: unreadable ({e!r}); delete it and rerun `swarmgen render`") from None
        return self._meta[key]

    def _reader(self, path: Path, name: str, expect: dict | None = None) -> ViewReader:
        key = (str(path), name)
        if key not in self._readers:
            f = self._file(path, expect)
            if name not in f:
                raise KeyError(f"no {name!r} array")
            self._readers[key] = ViewReader(f[name])
        return self._readers[key]

    def _assignment(self, n: int, frame: int, stream: int) -> tuple[np.ndarray, np.ndarray]:
        """``stream``: the dataset's seed, so the runs of a campaign draw independently."""
        if self.corruption is None:
            return np.full(n, -1, np.int64), np.zeros(n, np.int64)
        return self.corruption.assign(n, frame, int(self._epoch[0]), stream)

    def _variant(self, root, m, shard, local, frame, drone, rgb, i, name, level) -> None:
        """Replace view ``rgb[i]`` (drone ``drone``, clean) by its corrupted version."""
        if self.variants == "on_the_fly":
            if get_corruption(name).needs_context:
                raise ConfigError(f"{name} cannot be computed on the fly by the loader; "
                                  f"store it with `swarmgen corrupt {root} --types {name}`")
            rgb[i] = corrupt_view(rgb[i], name, level, m.seed, frame, drone)[0]
            return
        key = f"{name}/{level}"
        rec = m.variants.get(key, {}).get("shards", {}).get(shard)
        path = variant_path(root, name, level, shard)
        if rec is None:
            raise ShardError(f"{path}: variant {key} of shard {shard} is not stored; run "
                             f"`swarmgen corrupt {root} --types {name} --intensities {level}` "
                             "or use variants='on_the_fly'")
        expect = {"corruption": name, "intensity": level, "shard_index": shard,
                  "source_sha256": m.shards[shard]["sha256"]}
        try:
            self._reader(path, "rgb", expect).read(local, np.array([drone]), rgb[i:i + 1])
        except (OSError, KeyError, IndexError, ValueError) as e:
            raise ShardError(f"{path}: unreadable variant file ({e}); delete it and rerun "
                             f"`swarmgen corrupt {root} --types {name} --intensities {level}`") from None

    def _resize(self, rgb, depth, seg, inst, K, hw):
        (H, W), (h, w) = hw, self.size
        sx, sy = w / W, h / H

        def each(a, interp):
            return np.stack([cv2.resize(x, (w, h), interpolation=interp) for x in a])

        area = cv2.INTER_AREA if sx < 1 and sy < 1 else cv2.INTER_LINEAR
        rgb = each(rgb, area) if rgb is not None else None
        # NEAREST_EXACT samples the source pixel under the output pixel's centre (plain
        # NEAREST takes the top-left one, shifting labels against RGB, depth and K)
        seg = each(seg, cv2.INTER_NEAREST_EXACT) if seg is not None else None
        inst = each(inst.astype(np.int32), cv2.INTER_NEAREST_EXACT) if inst is not None else None
        if depth is not None:  # average valid depths only; a pixel is valid if most of it was
            valid = (depth > 0).astype(np.float32)
            num, den = each(depth * valid, area), each(valid, area)
            depth = np.where(den > 0.5, num / np.maximum(den, 1e-6), 0).astype(np.float32)
        K = K.copy()
        # pixel centres at integer coordinates: u' + 0.5 = (u + 0.5) * sx
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return rgb, depth, seg, inst, K
