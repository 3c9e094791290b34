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
from ..config.labels import LabelConfig
from ..config.dataset import identity_dict
from ..corrupt import corrupt_view, get as get_corruption
from ..store import ShardError, load_manifest, shard_name, variant_path
from .batching import Prebatched, assemble, complete_bookkeeping, empty, in_worker
from .policy import EvalPolicy, TrainPolicy
from .reader import ViewReader
from .sample import SwarmData
from .splits import SPLITS, block_splits
from . import transforms as T
from .transforms import IMAGENET_MEAN, IMAGENET_STD, ReadRequest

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
CLASS_TABLES = ("coarse", "fine")
LABELS = ("segmentation_fine", "boxes", "bev")  # the detection labels: ds.labels, not ds.truths
# the per-frame (V, ...) keys of the boxes (a Batch stacks them as (B*V, ...); frame_stack)
VEHICLE_KEYS = ("vehicle_id", "vehicle_class", "vehicle_moving", "vehicle_valid", "box3d", "vehicle_velocity")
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


def frame_stack(data, key: str, per_frame: int | None = None) -> torch.Tensor:
    """(B, K, ...) of a per-frame key that a Batch stacks as (B*K, ...) rows (B = 1 for
    one frame): ``bev``/``bev_vehicle`` (B*Y, X) -> (B, Y, X), the vehicle keys
    ``box3d`` (B*V, 7), ``vehicle_velocity``, ``vehicle_id``, ... -> (B, V, ...).
    ``per_frame`` = K; default: from ``num_vehicles`` for the vehicle keys, from
    ``bev_origin`` (one row per frame) for the BEV maps."""
    x = data[key]
    if per_frame is None:
        if key in VEHICLE_KEYS:
            n = data.num_vehicles
            per_frame = int(n[0]) if len(n) else 0
        else:
            per_frame = x.shape[0] // data.bev_origin.shape[0]
    b = data.bev_origin.shape[0] if key not in VEHICLE_KEYS else len(data.num_vehicles)
    return x.reshape((b, per_frame) + tuple(x.shape[1:]))


def bev_maps(data, key: str = "bev") -> torch.Tensor:
    """(B, Y, X) BEV maps of a frame or batch (``bev``: class ids in the dataset's table,
    ``bev_vehicle``: instance ids); the Batch holds them as (B*Y, X) rows."""
    return frame_stack(data, key)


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
        the optional truths "normals", "flow", "covisibility", "overlap", "boxes", "bev"
        (rendered with ``swarmgen render --modalities``; keys in swarmgen/data/sample.py);
        and the physical flight's records ("body": ``body_pose`` (N, 4, 4) float32
        world_from_body and ``wind`` (N, 3) m/s world; "gnss": ``gnss_error`` (N, 3) float32
        metres, :meth:`gnss_error`; shards of ``--dynamics quadrotor`` only; the raw sensor
        samples of a frame: :meth:`sensors`); those a transform needs (``T.OverlapGraph``:
        "overlap", ``CommModel(position_error="gnss")``: "gnss") are added
    classes : "coarse" (default: the paper's 5 classes, ``segmentation`` as stored) or
        "fine" (``segmentation`` = the stored ``segmentation_fine`` ids; ``classes``,
        ``class_names``, ``num_classes`` from the shards' ``fine_classes`` table, whose
        ``coarse`` column maps each onto the 5); ``bev`` and ``vehicle_class`` follow it
    pad_vehicles : None, or pad every frame's boxes to this many vehicles (>= every
        dataset's V, e.g. ``ds.max_vehicles``) so that scenes with different vehicle
        counts batch together (``vehicle_valid`` marks the real ones)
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
                 where: dict | None = None, split_by: str = "frames", classes: str = "coarse",
                 pad_vehicles: int | None = None, transform: Callable | None = None, **convenience):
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
        if classes not in CLASS_TABLES:
            raise ConfigError(f"classes must be 'coarse' (the paper's 5) or 'fine' (the finer table), got {classes!r}")
        if pad_vehicles is not None and (isinstance(pad_vehicles, bool) or not isinstance(pad_vehicles, int)
                                         or pad_vehicles < 0):
            raise ConfigError(f"pad_vehicles must be a vehicle count >= 0 (e.g. ds.max_vehicles) or None, "
                              f"got {pad_vehicles!r}")
        self.class_table, self.pad_vehicles = classes, pad_vehicles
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
        self.coarse_classes = self.classes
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
        self._check_flight()
        self.fine_classes = self._fine_table()  # [{"id", "name", "color", "coarse"}] or None
        if classes == "fine":
            self.classes = self.fine_classes
        self._vehicle_counts = self._count_vehicles() if "boxes" in self.modalities else None
        if pad_vehicles is not None and self._vehicle_counts is not None and max(self._vehicle_counts) > pad_vehicles:
            s = self._vehicle_counts.index(max(self._vehicle_counts))
            raise ConfigError(f"{self.roots[s]}: has {max(self._vehicle_counts)} vehicles, more than pad_vehicles="
                              f"{pad_vehicles}; pass pad_vehicles=ds.max_vehicles ({max(self._vehicle_counts)}) or more")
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
        held = set(TRUTHS) | {"segmentation_fine"}
        for r, m in zip(self.roots, self.manifests):
            path = r / m.shards[min(m.shards)]["file"]
            try:
                with h5py.File(path, "r") as f:
                    arrays = {k for k in f.keys() if isinstance(f.get(k), h5py.Dataset)}
            except OSError:
                raise ShardError(f"{path}: missing or not a readable HDF5 file; delete it and rerun "
                                 f"`swarmgen render --out {r}` with the options that made it") from None
            have = {t for t, (names, _) in TRUTHS.items() if set(names) <= arrays}
            have |= {"segmentation_fine"} & arrays
            for t in self.modalities:
                if t in TRUTHS and t not in have:
                    raise ConfigError(self._lacks(r, m, t))
            held &= have
        # the per-view truths (issue 13) and, apart, the detection labels (issue 14)
        self.labels = tuple(t for t in LABELS if t in held)
        return tuple(t for t in TRUTHS if t in held and t not in LABELS)

    def _check_flight(self) -> None:
        """``body`` / ``gnss`` need shards of a physical flight (``world_from_body``, group ``sensors``)."""
        want = [t for t in FLIGHT if t in self.modalities]
        for s, r in enumerate(self.roots):
            if not want:
                return
            with h5py.File(self._first_shard(s), "r") as f:
                held = {t for t in want if FLIGHT[t] in f}
            for t in want:
                if t not in held:
                    raise ConfigError(self._no_flight(r, t))

    @staticmethod
    def _no_flight(root, modality: str) -> str:
        what = {"body": "body pose (world_from_body)", "gnss": "sensor streams (group 'sensors')"}[modality]
        return (f"{root}: holds no {what}: only physical flights record it; render the dataset with `swarmgen render "
                f"--dynamics quadrotor`, or drop {modality!r} from modalities= (CommModel(position_error='gnss') "
                f"needs 'gnss')")

    def _first_shard(self, s: int) -> Path:
        m = self.manifests[s]
        return self.roots[s] / m.shards[min(m.shards)]["file"]

    def _fine_table(self) -> list[dict] | None:
        """The fine class table (shard attribute ``fine_classes``), needed for
        ``classes="fine"`` and for the coarse ``bev``; the same in every dataset."""
        if self.class_table != "fine" and "bev" not in self.modalities:
            return None
        tables = []
        for s, r in enumerate(self.roots):
            path = self._first_shard(s)
            with h5py.File(path, "r") as f:
                has = "segmentation_fine" in f or self.class_table != "fine"
                text = f.attrs.get("fine_classes")
            if not has or text is None:
                raise ConfigError(f"{r}: rendered without fine classes (its shards hold no 'segmentation_fine'); "
                                  "render it with `swarmgen render --modalities segmentation_fine` (or 'all'), "
                                  "or use classes='coarse'")
            tables.append(sorted(json.loads(text), key=lambda c: c["id"]))
        for s, t in enumerate(tables):
            if t != tables[0]:
                raise ConfigError(f"{self.roots[s]}: its fine class table differs from {self.roots[0]}'s; combine "
                                  "datasets with the same classes")
        return tables[0]

    def _count_vehicles(self) -> list[int]:
        """V (vehicles of the scene) of every dataset, from its first shard's table."""
        out = []
        for s in range(len(self.roots)):
            with h5py.File(self._first_shard(s), "r") as f:
                out.append(int(f["box2d"].shape[2]))
        return out

    @property
    def max_vehicles(self) -> int:
        """The largest vehicle count V of the datasets (for ``pad_vehicles=``); needs
        the ``boxes`` modality."""
        if self._vehicle_counts is None:
            raise ConfigError("max_vehicles counts the boxes' vehicles; read them with modalities=(..., 'boxes')")
        return max(self._vehicle_counts)

    def _served_vehicles(self, s: int) -> int:
        return self.pad_vehicles if self.pad_vehicles is not None else self._vehicle_counts[s]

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
                 f"stored truths: {', '.join(self.truths) or 'none'} "
                 f"(of {', '.join(t for t in TRUTHS if t not in LABELS)})",
                 f"stored labels: {', '.join(self.labels) or 'none'} (of {', '.join(LABELS)})",
                 f"classes: {self.class_table}, {self.num_classes} ({', '.join(self.class_names)})",
                 *([f"boxes: box2d, box2d_projected, box_visible, visible_pixels, silhouette_pixels, "
                    f"visible_fraction, truncation (N, V, ...); vehicle_id, vehicle_class, vehicle_moving, "
                    f"vehicle_valid, box3d, vehicle_velocity (V, ...); V = "
                    + "/".join(map(str, sorted(set(self._vehicle_counts))))
                    + (f", padded to {self.pad_vehicles}" if self.pad_vehicles is not None else "")]
                   if "boxes" in self.modalities else []),
                 *([f"bev: bev (classes), bev_vehicle (Y, X) of "
                    + ", ".join(f"{y}x{x}" for y, x in sorted({self._bev_shape(s) for s in range(len(self.roots))}))
                    + " cells, bev_origin, bev_cell"] if "bev" in self.modalities else []),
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
                        cfg = identity_dict(json.loads(attrs.get("config", "{}")))  # the manifest's form
                    except (ValueError, AttributeError, KeyError):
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
        if "boxes" in self.modalities:
            self._check_vehicles(requests)
        if "bev" in self.modalities:
            self._check_bev(requests)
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

    def _check_vehicles(self, requests: list[ReadRequest]) -> None:
        counts = sorted({self._served_vehicles(r.source) for r in requests})
        if len(counts) > 1:
            raise ConfigError(f"frames of scenes with {' and '.join(map(str, counts))} vehicles in one batch cannot "
                              f"stack their (N, V, 4) boxes; pass SwarmDataset(pad_vehicles=ds.max_vehicles) "
                              f"({self.max_vehicles}) or batch runs of one scene (campaign where=)")

    def _bev_shape(self, s: int) -> tuple[int, int]:
        lab = (self.manifests[s].config.get("render") or {}).get("labels") or {}
        return LabelConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in lab.items()}).bev_shape

    def _check_bev(self, requests: list[ReadRequest]) -> None:
        shapes = sorted({self._bev_shape(r.source) for r in requests})
        if len(shapes) > 1:
            raise ConfigError(f"frames with BEV maps of {' and '.join(f'{y}x{x}' for y, x in shapes)} cells in one "
                              "batch cannot stack; batch runs of one render.labels window (campaign where=)")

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

    def _fill(self, req: ReadRequest, slots: dict[str, np.ndarray], labels: bool = True) -> SwarmData:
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
                if k == "segmentation" and self.class_table == "fine":
                    if (str(path), "segmentation_fine") not in self._readers and "segmentation_fine" not in self._file(path):
                        raise ConfigError(f"{path}: rendered without fine classes (no 'segmentation_fine'); render "
                                          "it with `swarmgen render --modalities segmentation_fine` (or 'all'), "
                                          "or use classes='coarse'")
                    self._reader(path, "segmentation_fine").read(local, pick, a)
                elif k == "covisibility":
                    reader = self._reader(path, k)
                    raw = np.empty((len(d),) + reader.view_shape, reader.dset.dtype)
                    reader.read(local, pick, raw)
                    flight_bits_to_sample(raw, pick, a)
                elif k == "overlap":
                    ov = self._overlap(path, root, m)[local]
                    a[...] = ov if pick is None else ov[np.ix_(d, d)]
                else:
                    self._reader(path, k).read(local, pick, a)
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
            time=torch.tensor([float(meta["time"][local])], dtype=torch.float64), source=torch.tensor([s]), **extra)

    def _label_arrays(self, path: Path, m, modality: str) -> dict[str, np.ndarray]:
        """A shard's small per-frame label arrays of ``modality`` ("boxes": the (F, N, V)
        box arrays and the vehicle table; "bev": bev_origin), read once per process."""
        meta = self._meta[str(path)]
        key = "labels/" + modality
        if key not in meta:
            f = self._file(path)
            names = TRUTHS[modality][0] if modality == "boxes" else ("bev_origin",)
            if any(n not in f for n in names):
                raise ConfigError(self._lacks(path, m, modality))
            got = {n: f[n][()] for n in names}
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
                    got["vehicles/" + n] = g[n][()] if g is not None else np.zeros(shape, dt)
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
        box3d = np.concatenate([a["vehicles/position"][local], a["vehicles/size"],
                                a["vehicles/heading"][local][:, None]], 1)
        out.update(vehicle_id=rows(a["vehicles/instance_id"], 0, np.int64),
                   vehicle_class=rows(self._vehicle_classes(a), -1, np.int64),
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
        f = self._file(path)
        if "bev_fine" not in f or "bev_vehicle" not in f:
            raise ConfigError(self._lacks(path, m, "bev"))
        fine = f["bev_fine"][local]
        cls = fine if self.class_table == "fine" else self._coarse_lut()[fine]
        veh = f["bev_vehicle"][local].astype(np.int64)
        cell = float(((m.config.get("render") or {}).get("labels") or {}).get("bev_cell", LabelConfig().bev_cell))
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
        if "gnss" in self.modalities:
            data.gnss_error_sent = torch.as_tensor(self.gnss_error(s, sent, req.drones), dtype=torch.float32)
        if rgb is None:
            return
        past = ReadRequest(frame=sent, source=s, seed=req.seed, epoch=req.epoch, drones=req.drones,
                           frame_period=req.frame_period, n_flight=req.n_flight)
        if self._corrupt is not None:
            self._corrupt.plan(past)
        self._fill(past, {"rgb": rgb}, labels=False)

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

    # --- the physical flight's records (trajectory.dynamics: quadrotor) -------------------
    def _flight_arrays(self, path: Path, root, what: str) -> dict[str, np.ndarray]:
        """A shard's ``body`` (world_from_body, wind) or ``sensors`` streams, read once per process."""
        from ..store import BODY_SCHEMA, SENSOR_SCHEMA

        meta = self._meta[str(path)]
        key = "flight/" + what
        if key not in meta:
            f = self._file(path)
            names = BODY_SCHEMA if what == "body" else ["sensors/" + k for k in SENSOR_SCHEMA]
            if any(n not in f for n in names):
                raise ConfigError(self._no_flight(root, "body" if what == "body" else "gnss"))
            meta[key] = {n.split("/")[-1]: f[n][()] for n in names}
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
        if key not in self._meta:
            m = self.manifests[s]
            parts = [self._flight_arrays(*self._locate(s, m.shards[i]["frame_start"])[:1], self.roots[s], "sensors")
                     for i in sorted(m.shards)]
            self._meta[key] = (np.concatenate([p["gnss_time"] for p in parts]),
                               np.concatenate([p["gnss_position"] for p in parts]))
        return self._meta[key]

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
        from ..store.shard import sensor_window

        s, frame = self.index[idx]
        path, local, meta = self._locate(s, frame)
        streams = self._flight_arrays(path, self.roots[s], "sensors")
        chosen = np.zeros(meta["time"].shape[0], bool)
        chosen[local] = True
        w = sensor_window(meta["time"], streams, chosen)
        d = self._drones_of(s)
        return {k: v if v.ndim == 1 else v[:, d] for k, v in w.items()}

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
