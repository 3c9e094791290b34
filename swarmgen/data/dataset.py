"""SwarmDataset: a reader of swarmgen shards; one sample = one frame of the whole swarm.

    from swarmgen.data import SwarmDataset, SwarmLoader, TrainPolicy, transforms as T
    ds = SwarmDataset("data/nh16", split="train", transform=T.Compose([
        T.Corrupt(TrainPolicy()), T.Normalize(), T.LongLabels(),
        T.RadiusGraph(25.0), T.PoseFeatures(scale=25.0)]))
    loader = SwarmLoader(ds, batch_size=4, num_workers=2, shuffle=True)   # PyG Batch per step

The reader decides *what* is read: dataset directories or campaigns (``where=``,
``split_by=``), the split's frames (``split=``, ``fractions``, ``block``, ``gap``, or
``frames=``), ``stride``, ``drones``, ``modalities``, and how corrupted views are
materialised (``variants=``).  Everything else is a transform (swarmgen/data/
transforms.py, composable like ``torch_geometric.transforms``): graphs, edge features,
resizing, normalisation, the corruption policy.  The keys of a sample are listed in
swarmgen/data/sample.py.

The keyword arguments of earlier releases still work and build the same chain
(:func:`default_transform`): ``SwarmDataset(root, split="train", threshold=25.0,
corruption=TrainPolicy(), size=(112, 112), dtype="uint8")``.  They and ``transform=``
exclude each other.

``__getitems__`` (what DataLoader calls for a batch) decodes all frames of a batch
straight into batch-sized buffers and applies the transforms once to the whole
``Batch`` (batching.py); ``torch_geometric.loader.DataLoader`` works too.  HDF5 files are
opened lazily in each process that reads (DataLoader workers included).

``root`` may be a campaign directory (``swarmgen campaign run``; or a list mixing
campaigns and datasets): its finished runs are served together, ``where={"drones": 16,
"scene_seed": range(8)}`` keeps runs whose parameters match (a value, a collection, or
a predicate per key), ``split_by="runs"`` assigns whole runs (flights) to train / val /
test by ``fractions`` instead of frame blocks, and ``ds.run_params[sample.source]``
gives a sample's run parameters.  Runs with different drone counts batch into one PyG
graph; different resolutions need a ``Resize``.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path
from typing import Callable, Sequence

import h5py
import numpy as np
import torch
from torch_geometric.data import Batch

from ..config import ConfigError
from ..corrupt import corrupt_view, get as get_corruption
from ..store import ShardError, load_manifest, shard_name, variant_path
from .batching import Prebatched, assemble, complete_bookkeeping, empty, in_worker
from .policy import EvalPolicy, TrainPolicy
from .reader import ViewReader
from .sample import SwarmData
from .splits import SPLITS, block_splits
from . import transforms as T
from .transforms import IMAGENET_MEAN, IMAGENET_STD, ReadRequest

MODALITIES = ("rgb", "depth", "segmentation", "instance", "normals", "flow", "covisibility", "overlap")
# the optional truths (swarmgen render --modalities): loader modality -> (shard arrays, render modality)
TRUTHS = {"normals": (("normals",), "normals"),
          "flow": (("flow_forward", "flow_backward", "flow_valid"), "flow"),
          "covisibility": (("covisibility",), "covisibility"),
          "overlap": (("overlap",), "covisibility")}
COVIS_MAX_DRONES = 64  # larger swarms store only the overlap (bits do not fit an integer)
VARIANTS = ("auto", "stored", "on_the_fly")
GRAPHS = ("radius", "knn", "complete", "overlap")
# the keywords that build the default transform chain (default_transform)
CONVENIENCE = ("size", "depth_cap", "graph", "threshold", "k", "self_loops", "corruption", "dtype", "mean", "std",
               "pose_scale", "comm")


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


def overlap_matrices(data) -> torch.Tensor:
    """(B, N, N) float32 per-frame overlap of a batch (B = 1 for one frame):
    ``[b, i, j]`` = fraction of drone i's valid pixels that drone j sees, from the
    ``overlap`` key's (B*N, N) node rows; ``[b] * attention_mask(batch)[b]`` weighs
    attention by it."""
    ov = data.overlap
    return ov.reshape(-1, ov.shape[1], ov.shape[1])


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




def default_transform(size=None, depth_cap=None, graph="radius", threshold=None, k=4, self_loops=False,
                      corruption=None, dtype="float", mean=IMAGENET_MEAN, std=IMAGENET_STD,
                      pose_scale=None, comm=None) -> T.Compose:
    """The chain that SwarmDataset's convenience keywords stand for:
    ``[Corrupt] [DepthCap] [Resize] [Normalize, LongLabels] graph [CommModel [OverlapWeight]] PoseFeatures``.

    graph : "radius" (``threshold`` metres, default 25, inf = complete), "knn" (``k``),
            "complete", or "overlap" (``threshold`` a fraction of a view in [0, 1], no
            default: edges j -> i where j sees at least that share of i's view, with
            ``edge_weight``; re-weighted after a ``comm`` model removes edges)
    dtype : "float" (normalised images, int64 labels) or "uint8" (stored bytes; normalise
            on the device with :func:`normalize`)
    """
    if graph not in GRAPHS:
        raise ConfigError(f"graph must be one of {', '.join(GRAPHS)}, got {graph!r}")
    if graph == "overlap" and threshold is None:
        raise ConfigError("graph='overlap' needs threshold= (the fraction of a drone's view a neighbour must see, "
                          "in [0, 1], e.g. 0.1)")
    threshold = 25.0 if threshold is None else threshold
    if dtype not in ("float", "uint8"):
        raise ConfigError(f"dtype must be 'float' or 'uint8', got {dtype!r}")
    if corruption is not None and not isinstance(corruption, (TrainPolicy, EvalPolicy)):
        raise ConfigError(f"corruption must be a TrainPolicy or EvalPolicy, got {type(corruption).__name__}")
    steps = [T.Corrupt(corruption) if corruption is not None else None,
             T.DepthCap(depth_cap) if depth_cap is not None else None,
             T.Resize(size) if size is not None else None]
    if dtype == "float":
        steps += [T.Normalize(mean, std), T.LongLabels()]
    steps.append({"radius": lambda: T.RadiusGraph(threshold, self_loops), "knn": lambda: T.KNNGraph(k, self_loops),
                  "complete": lambda: T.CompleteGraph(self_loops),
                  "overlap": lambda: T.OverlapGraph(threshold, self_loops)}[graph]())
    if comm is not None:
        from .comm import CommModel

        if not isinstance(comm, CommModel):
            raise ConfigError(f"comm must be a swarmgen.data.CommModel, got {type(comm).__name__}")
        steps.append(comm)
        if graph == "overlap":  # the weights of the edges that survived the link
            steps.append(T.OverlapWeight())
    steps.append(T.PoseFeatures(pose_scale))
    return T.Compose(steps)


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


def _flatten(transform) -> list:
    if transform is None:
        return []
    if isinstance(transform, T.Compose):
        return [x for t in transform.transforms for x in _flatten(t)]
    return [transform]


class SwarmDataset(torch.utils.data.Dataset):
    """Frames of one or more swarmgen datasets (or campaigns), one sample per frame.

    Parameters (reader)
    ----------
    root : a dataset directory (``swarmgen render --out``), a campaign directory, or a list
    split : "train" | "val" | "test" | "all" (default "train"); not with ``frames``
    fractions, block, gap, split_seed : the block split (swarmgen/data/splits.py)
    frames : explicit frame indices (instead of a split)
    stride : every k-th frame of the split
    modalities : of "rgb", "depth", "segmentation", "instance" (default the first three) and
        the optional truths "normals", "flow", "covisibility", "overlap" (rendered with
        ``swarmgen render --modalities``; keys in swarmgen/data/sample.py); those a
        transform needs (``T.OverlapGraph``: "overlap") are added
    drones : a subset of the flight's drone indices (graphs among them only)
    variants : "auto" (stored ``swarmgen corrupt`` variant if present, else computed with
        the same function: equal pixels), "stored" (missing = error) or "on_the_fly"
    where, split_by : campaign filters and split by whole runs (module docstring)
    transform : a callable, usually ``transforms.Compose([...])``; ``None`` = the default
        chain of the convenience keywords below

    Convenience keywords (build :func:`default_transform`; not with ``transform``):
    size, depth_cap, graph ("radius"; or "knn", "complete", "overlap"), threshold (25.0
    metres; for "overlap" a required fraction), k (4), self_loops (False),
    corruption (a TrainPolicy / EvalPolicy), dtype ("float"), mean, std (ImageNet),
    pose_scale (None: edge translations in metres).
    """

    def __init__(self, root: str | Path | Sequence[str | Path], split: str | None = None, *,
                 fractions=(0.75, 0.15, 0.10), block: int = 50, gap: int = 2, split_seed: int = 0,
                 frames: Sequence[int] | None = None, stride: int = 1,
                 modalities: Sequence[str] = ("rgb", "depth", "segmentation"),
                 drones: Sequence[int] | None = None, variants: str = "auto",
                 where: dict | None = None, split_by: str = "frames",
                 transform: Callable | None = None, **convenience):
        unknown = sorted(set(convenience) - set(CONVENIENCE))
        if unknown:
            raise TypeError(f"SwarmDataset got an unexpected keyword argument {unknown[0]!r}")
        given = {k: v for k, v in convenience.items() if v is not None}
        if transform is not None and given:
            raise ConfigError(f"pass either transform= or the convenience keywords ({', '.join(sorted(given))}), "
                              f"not both: put the equivalent transforms (swarmgen.data.transforms) in the chain")
        if frames is not None and split is not None:
            raise ConfigError(f"frames= picks the frames itself; drop split={split!r} (or drop frames=)")
        split = "train" if split is None and frames is None else split
        roots = [root] if isinstance(root, (str, Path)) else list(root)
        if split_by not in ("frames", "runs"):
            raise ConfigError(f"split_by must be 'frames' or 'runs', got {split_by!r}")
        self.roots, self.run_params = expand_roots(roots, where)
        bad = sorted(set(modalities) - set(MODALITIES))
        if bad:
            hint = "; the images are 'rgb'" if bad[0] == "images" else ""
            raise ConfigError(f"unknown modality {bad[0]!r}; valid: {', '.join(MODALITIES)}{hint}")
        if split is not None and split not in SPLITS + ("all",):
            raise ConfigError(f"split must be train, val, test or all, got {split!r}")
        if variants not in VARIANTS:
            raise ConfigError(f"variants must be one of {', '.join(VARIANTS)}, got {variants!r}")
        self.transform = default_transform(**given) if transform is None else transform
        steps = _flatten(self.transform)
        corrupts = [t for t in steps if isinstance(t, T.Corrupt)]
        if len(corrupts) > 1:
            raise ConfigError("more than one T.Corrupt in the transform chain; use one policy")
        self.corruption = corrupts[0].policy if corrupts else None
        self._corrupt = corrupts[0] if corrupts else None
        self.corruption_types = corrupts[0].types if corrupts else ()
        self._batched = all(isinstance(t, T.BaseTransform) and t.batched for t in steps)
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
                raise ShardError(f"{r / shard_name(missing[0])}: shard not rendered; finish the dataset by rerunning "
                                 f"`swarmgen render --out {r}` with the options that made it (recorded in "
                                 f"{r / 'manifest.json'})")
        needed = [m for m in getattr(self.transform, "requires", ()) if m not in modalities]
        self.modalities = tuple(modalities) + tuple(needed)
        self.variants = variants
        self.truths = self._check_truths()
        n_drones = self.manifests[0].n_drones
        self._subset = drones is not None
        self.drones = np.arange(n_drones) if drones is None else np.asarray(drones, np.int64)
        if any(m.n_drones != n_drones for m in self.manifests) and drones is not None:
            raise ConfigError("drones= needs datasets with equal drone counts")
        if self.drones.size and (self.drones.min() < 0 or self.drones.max() >= n_drones):
            raise ConfigError(f"drones: indices must be in 0..{n_drones - 1}")
        if stride < 1:
            raise ConfigError(f"stride must be >= 1, got {stride}")
        self.split, self.stride = split, stride
        self.index = self._frames(split, frames, stride, fractions, block, gap, split_seed, split_by)
        self._epoch = torch.zeros(1, dtype=torch.int64).share_memory_()  # seen by workers
        self._files: dict[str, h5py.File] = {}
        self._readers: dict[tuple[str, str], ViewReader] = {}
        self._meta: dict[str, dict] = {}
        self._pid = None

    def _check_truths(self) -> tuple[str, ...]:
        """The optional truths every dataset holds (its first shard's arrays); asking for
        one that some dataset lacks is an error naming the render option."""
        held = set(TRUTHS)
        for r, m in zip(self.roots, self.manifests):
            path = r / m.shards[min(m.shards)]["file"]
            try:
                with h5py.File(path, "r") as f:
                    arrays = {k for k in f.keys() if isinstance(f.get(k), h5py.Dataset)}
            except OSError:
                raise ShardError(f"{path}: missing or not a readable HDF5 file; delete it and rerun "
                                 f"`swarmgen render --out {r}` with the options that made it") from None
            have = {t for t, (names, _) in TRUTHS.items() if set(names) <= arrays}
            for t in self.modalities:
                if t in TRUTHS and t not in have:
                    raise ConfigError(self._lacks(r, m, t))
            held &= have
        return tuple(t for t in TRUTHS if t in held)

    @staticmethod
    def _lacks(root, m, modality: str) -> str:
        names, option = TRUTHS[modality]
        if modality == "covisibility" and m.n_drones > COVIS_MAX_DRONES:
            return (f"{root}: has {m.n_drones} drones, and covisibility bits are stored only up to "
                    f"{COVIS_MAX_DRONES}; use modalities 'overlap' (stored for any swarm) instead")
        return (f"{root}: rendered without {modality!r} (its shards hold no {names[0]!r}); render it with "
                f"`swarmgen render --modalities {option}` (or 'all'), or drop {modality!r} from modalities=")

    def _frames(self, split, frames, stride, fractions, block, gap, split_seed, split_by) -> list[tuple[int, int]]:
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
        if not index and frames is None:
            total = sum(m.n_frames for m in self.manifests)
            how = (f"{len(self.roots)} runs split by runs" if held is not None
                   else f"{total} frames in blocks of {block}")
            warnings.warn(f"the {split!r} split of {self._where()} is empty ({how}, fractions {tuple(fractions)}); "
                          "render more frames, pass a smaller block=, or use split='all'", stacklevel=3)
        return index

    # --- what a user looks at ----------------------------------------------------------
    def __len__(self) -> int:
        return len(self.index)

    @property
    def num_classes(self) -> int:
        """Number of segmentation classes (ids 0..num_classes-1)."""
        return len(self.classes)

    @property
    def class_names(self) -> list[str]:
        return [c["name"] for c in self.classes]

    @property
    def num_drones(self) -> int:
        return len(self.drones)

    def _where(self) -> str:
        return str(self.roots[0]) if len(self.roots) == 1 else f"{len(self.roots)} datasets ({self.roots[0]}, ...)"

    def __repr__(self) -> str:
        total = sum(m.n_frames for m in self.manifests)
        split = self.split if self.split is not None else "frames="
        drones = (f"{len(self.drones)} of {self.manifests[0].n_drones}" if self._subset
                  else str(self.manifests[0].n_drones) if len({m.n_drones for m in self.manifests}) == 1
                  else "/".join(str(n) for n in sorted({m.n_drones for m in self.manifests})))
        sizes = sorted({(int(m.config["trajectory"]["camera"]["height"]), int(m.config["trajectory"]["camera"]["width"]))
                        for m in self.manifests})
        lines = [f"root: {self._where()}",
                 f"split: {split} ({len(self)} of {total} frames{f', stride {self.stride}' if self.stride > 1 else ''})",
                 f"drones: {drones}",
                 f"stored size: {', '.join(f'{h}x{w}' for h, w in sizes)}",
                 f"modalities: {', '.join(self.modalities)}",
                 f"stored truths: {', '.join(self.truths) or 'none'} (of {', '.join(TRUTHS)})",
                 f"classes: {self.num_classes} ({', '.join(self.class_names)})",
                 f"variants: {self.variants}",
                 "transform: " + repr(self.transform).replace("\n", "\n  ")]
        return "SwarmDataset(\n  " + "\n  ".join(lines) + "\n)"

    def set_epoch(self, epoch: int) -> None:
        """Select the training corruptions of ``epoch`` (call before iterating, as for
        DistributedSampler; works with persistent workers)."""
        self._epoch[0] = int(epoch)

    # --- files ----------------------------------------------------------------------------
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
                                 "(`swarmgen render --out DIR` / `swarmgen corrupt DIR`)") from None
            except OSError:
                raise ShardError(f"{path}: not a readable HDF5 file (truncated or foreign); delete it "
                                 "and rerun the command that makes it") from None
            attrs = self._files[key].attrs
            for k, v in (expect or {}).items():
                if k == "config":  # compare what decides the arrays: seed, scene, trajectory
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
    def __getitem__(self, idx: int) -> SwarmData:
        """One frame of the swarm (keys in swarmgen/data/sample.py), transformed."""
        small, nodes = self._read([self._request(idx)])
        data = SwarmData(**small[0].to_dict(), **nodes)
        return self.transform(data) if self.transform is not None else data

    def __getitems__(self, indices: Sequence[int]) -> Prebatched:
        """The frames ``indices`` as one block-diagonal ``Batch`` (used by DataLoader;
        :class:`SwarmLoader` passes it through without a copy).  Images are decoded in
        place into batch buffers and the transforms run once on the whole batch; a
        chain with a transform that cannot take a batch runs frame by frame."""
        indices = list(indices)
        if not indices:
            raise ValueError("no indices: a batch needs at least one frame")
        requests = [self._request(i) for i in indices]
        if "overlap" in self.modalities:
            self._check_counts([len(r.drones) for r in requests])
        sizes = {self._stored_size(r.source) for r in requests}
        if self._batched and len(sizes) == 1:
            small, nodes = self._read(requests)
            batch = assemble(small, nodes)
            if self.transform is not None:
                batch = self.transform(batch)
                complete_bookkeeping(batch)
            self._check_sizes(batch)
            return Prebatched(batch)
        items = []
        for r in requests:
            small, nodes = self._read([r])
            data = SwarmData(**small[0].to_dict(), **nodes)
            items.append(self.transform(data) if self.transform is not None else data)
        self._check_sizes(items)
        return Prebatched(Batch.from_data_list(items))

    @staticmethod
    def _check_counts(counts: list[int]) -> None:
        if len(set(counts)) > 1:
            raise ConfigError(f"frames of {' and '.join(map(str, sorted(set(counts))))} drones in one batch cannot "
                              "stack their (N, N) 'overlap' rows; batch runs of one drone count (campaign where=) "
                              "or drop 'overlap'")

    def _check_sizes(self, data) -> None:
        frames = data if isinstance(data, list) else [data]
        sizes = {tuple(d[k].shape[-2:]) for d in frames for k in T.Resize.SIZE_KEYS if k in d}
        if len(sizes) > 1:
            raise ConfigError(f"frames of different resolutions {sorted(sizes)} in one batch; "
                              "resize them (SwarmDataset(size=(H, W)) or T.Resize((H, W)))")

    def _request(self, idx: int) -> ReadRequest:
        s, frame = self.index[idx]
        m = self.manifests[s]
        traj = m.config["trajectory"]
        req = ReadRequest(frame=frame, source=s, seed=int(m.seed), epoch=int(self._epoch[0]),
                          drones=self._drones_of(s), frame_period=float(traj["duration"]) / int(traj["frames"]),
                          n_flight=int(m.n_drones))
        if self.transform is not None and hasattr(self.transform, "plan"):
            self.transform.plan(req)
        return req

    def _drones_of(self, s: int) -> np.ndarray:
        return self.drones if self._subset else np.arange(self.manifests[s].n_drones)

    def _stored_size(self, s: int) -> tuple[int, int]:
        cam = self.manifests[s].config["trajectory"]["camera"]
        return int(cam["height"]), int(cam["width"])

    def _read(self, requests: list[ReadRequest]) -> tuple[list[SwarmData], dict[str, torch.Tensor]]:
        """Read ``requests`` (frames of one stored size) into batch buffers, stored
        dtypes: per-frame small ``SwarmData`` + node tensors (rows of all frames)."""
        counts = [len(r.drones) for r in requests]
        sizes = {self._stored_size(r.source) for r in requests}
        if len(sizes) > 1:
            raise ConfigError(f"frames of different resolutions {sorted(sizes)} in one read")
        (h, w), rows, shared = sizes.pop(), sum(counts), in_worker()
        want = self.modalities
        # raw buffers, stored dtypes; in shared memory inside a worker (no hand-over copy)
        buf = {}
        if "rgb" in want:
            buf["rgb"] = empty((rows, h, w, 3), torch.uint8, shared)
        if "depth" in want:
            buf["depth"] = empty((rows, h, w), torch.float32, shared)
        if "segmentation" in want:
            buf["segmentation"] = empty((rows, h, w), torch.uint8, shared)
        if "instance" in want:
            buf["instance"] = np.empty((rows, h, w), np.uint16)
        if "normals" in want:
            buf["normals"] = empty((rows, h, w, 3), torch.float16, shared)
        if "flow" in want:
            for k in ("flow_forward", "flow_backward"):
                buf[k] = empty((rows, h, w, 2), torch.float32, shared)
            buf["flow_valid"] = empty((rows, h, w, 2), torch.uint8, shared)
        if "covisibility" in want:  # int64 whatever the stored width (torch lacks uint16/32/64 arithmetic)
            buf["covisibility"] = empty((rows, h, w), torch.int64, shared)
        if "overlap" in want:
            self._check_counts(counts)
            buf["overlap"] = empty((rows, counts[0]), torch.float32, shared)
        comm_images = "rgb" in want and any(r.comm_images for r in requests)
        if comm_images and not all(r.comm_images for r in requests):
            raise ConfigError("a batch mixes frames with and without communicated images; use one CommModel")
        comm_rgb = empty((rows, h, w, 3), torch.uint8, shared) if comm_images else None
        arrays = {k: v.numpy() if isinstance(v, torch.Tensor) else v for k, v in buf.items()}
        small, r0 = [], 0
        for req, n in zip(requests, counts):
            data = self._fill(req, {k: a[r0:r0 + n] for k, a in arrays.items()})
            if req.comm_frame is not None:
                self._fill_comm(req, data, comm_rgb.numpy()[r0:r0 + n] if comm_images else None)
            for key, value in req.extras.items():
                data[key] = torch.from_numpy(np.ascontiguousarray(value))
            small.append(data)
            r0 += n
        nodes = {}
        if comm_images:
            nodes["rgb_comm"] = comm_rgb.permute(0, 3, 1, 2)
        if "rgb" in want:  # (rows, H, W, 3) bytes seen as (rows, 3, H, W): a channels-last view
            nodes["rgb"] = buf["rgb"].permute(0, 3, 1, 2)
        if "depth" in want:
            valid = empty((rows, h, w), torch.bool, shared)
            np.greater(arrays["depth"], 0, out=valid.numpy())  # (NumPy: 2x torch.gt's speed here)
            nodes["depth"], nodes["depth_valid"] = buf["depth"][:, None], valid[:, None]
        if "segmentation" in want:
            nodes["segmentation"] = buf["segmentation"]
        if "instance" in want:
            inst = empty((rows, h, w), torch.int64, shared)
            np.copyto(inst.numpy(), arrays["instance"], casting="unsafe")
            nodes["instance"] = inst
        for key in ("normals", "flow_forward", "flow_backward", "flow_valid"):  # channels-last views
            if key in buf:
                nodes[key] = buf[key].permute(0, 3, 1, 2)
        for key in ("covisibility", "overlap"):
            if key in buf:
                nodes[key] = buf[key]
        return small, nodes

    def _fill(self, req: ReadRequest, slots: dict[str, np.ndarray]) -> SwarmData:
        """Read the views of ``req`` into ``slots`` (stored dtypes and size); return the
        frame's small tensors."""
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
                if t is not None and (str(path), k) not in self._readers and k not in self._file(path):
                    raise ConfigError(self._lacks(path, m, t))
                if k == "covisibility":
                    reader = self._reader(path, k)
                    raw = np.empty((len(d),) + reader.view_shape, reader.dset.dtype)
                    reader.read(local, pick, raw)
                    flight_bits_to_sample(raw, pick, a)
                elif k == "overlap":
                    ov = self._overlap(path, root, m)[local]
                    a[...] = ov if pick is None else ov[np.ix_(d, d)]
                else:
                    self._reader(path, k).read(local, pick, a)
        except ConfigError:
            raise
        except (OSError, KeyError, ValueError) as e:
            raise ShardError(f"{path}: unreadable ({e}); delete it and rerun `swarmgen render --out {root}` "
                             "with the options that made it") from None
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
            time=torch.tensor([float(meta["time"][local])], dtype=torch.float64), source=torch.tensor([s]))

    def _fill_comm(self, req: ReadRequest, data, rgb: np.ndarray | None) -> None:
        """What the drones of ``req`` sent for frame ``req.comm_frame`` (CommModel): the
        true poses then (``pose_sent``; noise is added by the transform) and, into
        ``rgb``, the views then (corrupted as the policy made that frame)."""
        s = req.source
        m = self.manifests[s]
        sent = max(int(req.comm_frame), 0)  # comm_frame < 0: nothing sent yet (edges dropped)
        data.comm_frame = torch.tensor([int(req.comm_frame) if req.comm_frame >= 0 else -1])
        shard, local = divmod(sent, m.frames_per_shard)
        path = self.roots[s] / m.shards[shard]["file"]
        meta = self._shard_meta(path, self._shard_expect(m, shard))
        data.pose_sent = torch.as_tensor(meta["world_from_camera"][local][req.drones], dtype=torch.float32)
        if rgb is None:
            return
        past = ReadRequest(frame=sent, source=s, seed=req.seed, epoch=req.epoch, drones=req.drones,
                           frame_period=req.frame_period, n_flight=req.n_flight)
        if self._corrupt is not None:
            self._corrupt.plan(past)
        self._fill(past, {"rgb": rgb})

    def _shard_meta(self, path: Path, expect: dict) -> dict:
        """The small arrays of a shard (poses, times, K), read once per process."""
        f = self._file(path, expect)
        key = str(path)
        if key not in self._meta:
            try:
                self._meta[key] = {
                    **{k: f[k][()] for k in ("world_from_camera", "position", "quaternion", "time")},
                    "intrinsics": f["intrinsics"][()].astype(np.float64)}
            except (OSError, KeyError) as e:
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

    def _overlap(self, path: Path, root, m) -> np.ndarray:
        """The shard's (F, N, N) overlap matrices, read once per process."""
        meta = self._meta[str(path)]
        if "overlap" not in meta:
            f = self._file(path)
            if "overlap" not in f:
                raise ConfigError(self._lacks(path, m, "overlap"))
            meta["overlap"] = f["overlap"][()]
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
            self._reader(path, "rgb", expect).read(local, np.array([drone]), rgb[i:i + 1])
        except (OSError, KeyError, IndexError, ValueError) as e:
            raise ShardError(f"{path}: unreadable variant file ({e}); delete it and rerun "
                             f"`swarmgen corrupt {root} --types {name} --intensities {level}`") from None
