"""SwarmDataset: a reader of swarmgen shards; one sample = one frame of the whole swarm.

    from swarmgen.data import SwarmDataset, SwarmLoader, TrainPolicy, transforms as T
    ds = SwarmDataset("data/nh16", split="train", corruption=TrainPolicy(), transform=T.Compose([
        T.Normalize(), T.LongLabels(), T.RadiusGraph(25.0), T.PoseFeatures(scale=25.0)]))
    loader = SwarmLoader(ds, batch_size=4, num_workers=2, shuffle=True)   # PyG Batch per step

The arguments decide *what* is read: dataset directories or campaigns (``where=``,
``split_by=``), the split's frames (``split=``, ``fractions``, ``block``, ``gap``, or
``frames=``), ``stride``, ``drones``, ``modalities``, ``classes``, and which views are
read corrupted (``corruption=`` a TrainPolicy / EvalPolicy, materialised from stored
variants or computed on the fly: ``variants=``).  Everything computed after reading is
a transform (swarmgen/data/transforms.py, composable like ``torch_geometric.transforms``):
graphs, edge features, resizing, normalisation, the communication model.  The keys of
a sample are listed in swarmgen/data/sample.py.

One path serves a sample and a batch: ``__getitems__`` (what DataLoader calls) reads
the frames into batch-sized buffers (frames.py), applies the chain's leading row-wise
transforms once to all rows and the rest frame by frame, and returns the frames, whose
node tensors are row views of the buffers; ``__getitem__(i)`` is ``__getitems__([i])[0]``.
:class:`SwarmLoader` collates them without copying the images (batching.py);
``torch_geometric.loader.DataLoader`` works too.  HDF5 files are opened lazily in each
process that reads (DataLoader workers included) and checked before use (reader.py).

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
import warnings
from pathlib import Path
from typing import Callable, Sequence

import h5py
import numpy as np
import torch

from ..campaign.manifest import load_runs  # a campaign: OUT/campaign.json + OUT/runs/<id>/
from ..config import ConfigError
from ..config.labels import LabelConfig
from ..corrupt import get as get_corruption
from ..store import ShardError, load_manifest, shard_name
from . import transforms as T
from .comm import CommModel
from .frames import COVIS_MAX_DRONES, FLIGHT, MODALITIES, TRUTHS, FrameReader, FrameRequest
from .policy import EvalPolicy, TrainPolicy
from .reader import ShardFiles
from .sample import FRAME_KEYS, SwarmData
from .splits import SPLITS, block_splits

CLASS_TABLES = ("coarse", "fine")
LABELS = ("segmentation_fine", "boxes", "bev")  # the detection labels: ds.labels, not ds.truths
VARIANTS = ("auto", "stored", "on_the_fly")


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


def _flatten(transform) -> list:
    if transform is None:
        return []
    if isinstance(transform, T.Compose):
        return [x for t in transform.transforms for x in _flatten(t)]
    return [transform]


class SwarmDataset(FrameReader, torch.utils.data.Dataset):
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
    corruption : None (clean views) or a TrainPolicy / EvalPolicy: which drones' views are
        read corrupted, a pure function of (policy seed, epoch, frame, dataset seed);
        ``corruption`` / ``intensity`` of a sample say what each drone got.  Corruptions
        apply to the views at their stored size, before any transform
    variants : how corrupted views are read: "auto" (stored ``swarmgen corrupt`` variant
        if present, else computed with the same function: equal pixels), "stored"
        (missing = error) or "on_the_fly"
    where, split_by : campaign filters and split by whole runs (module docstring)
    transform : a callable applied to every sample, usually ``transforms.Compose([...])``
        (None: samples as read, stored dtypes, no graph)
    """

    def __init__(self, root: str | Path | Sequence[str | Path], split: str | None = None, *,
                 fractions=(0.75, 0.15, 0.10), block: int = 50, gap: int = 2, split_seed: int = 0,
                 frames: Sequence[int] | None = None, stride: int = 1,
                 modalities: Sequence[str] = ("rgb", "depth", "segmentation"),
                 drones: Sequence[int] | None = None, corruption: TrainPolicy | EvalPolicy | None = None,
                 variants: str = "auto", where: dict | None = None, split_by: str = "frames",
                 classes: str = "coarse", pad_vehicles: int | None = None, transform: Callable | None = None):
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
        if corruption is not None and not isinstance(corruption, (TrainPolicy, EvalPolicy)):
            raise ConfigError(f"corruption must be a TrainPolicy or EvalPolicy, got {type(corruption).__name__}")
        if transform is not None and not callable(transform):
            raise ConfigError(f"transform must be callable (e.g. T.Compose([...])), got {type(transform).__name__}")
        self.class_table, self.pad_vehicles = classes, pad_vehicles
        self.corruption = corruption
        self.corruption_types = tuple(corruption.types) if corruption is not None else ()
        if corruption is not None:
            for t in self.corruption_types:
                get_corruption(t)  # an unknown name is a ConfigError naming the valid ones
        self.transform = transform
        steps = _flatten(transform)
        comms = [t for t in steps if isinstance(t, CommModel)]
        if len(comms) > 1:
            raise ConfigError("more than one CommModel in the transform chain; use one communication model")
        self._comm = comms[0] if comms else None
        n_head = next((i for i, t in enumerate(steps) if not getattr(t, "rowwise", False)), len(steps))
        self._head, self._tail = T.Compose(steps[:n_head]), T.Compose(steps[n_head:])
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
        self._class_ids = sorted(int(c["id"]) for c in self.classes) or list(range(256))
        self._max_class_id = self._class_ids[-1]
        self._class_ids_contiguous = self._class_ids == list(range(len(self._class_ids)))
        self.files = ShardFiles(self._dims)

    def _check_truths(self) -> tuple[str, ...]:
        """The optional truths every dataset holds (its first shard's arrays); asking for
        one that some dataset lacks is an error naming the render option."""
        held = set(TRUTHS) | {"segmentation_fine"}
        for s, (r, m) in enumerate(zip(self.roots, self.manifests)):
            arrays = self._first_shard_facts(s)["arrays"]
            have = {t for t, (names, _) in TRUTHS.items() if set(names) <= arrays}
            have |= {"segmentation_fine"} & arrays
            for t in self.modalities:
                if t in TRUTHS and t not in have:
                    raise ConfigError(self._lacks(r, m, t))
            held &= have
        # the per-view truths and, apart, the detection labels
        self.labels = tuple(t for t in LABELS if t in held)
        return tuple(t for t in TRUTHS if t in held and t not in LABELS)

    def _check_flight(self) -> None:
        """``body`` / ``gnss`` need shards of a physical flight (``world_from_body``, group ``sensors``)."""
        want = [t for t in FLIGHT if t in self.modalities]
        for s, r in enumerate(self.roots):
            if not want:
                return
            members = self._first_shard_facts(s)["members"]
            held = {t for t in want if FLIGHT[t] in members}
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

    def _first_shard_facts(self, s: int) -> dict:
        """What the constructor learns from dataset ``s``'s first shard, read in one open:
        ``arrays`` (its datasets), ``members`` (datasets and groups), ``fine_classes``
        (the attribute's text or None), ``vehicles`` (V of ``box2d``, or None)."""
        facts = self.__dict__.setdefault("_facts", {})
        if s not in facts:
            path = self._first_shard(s)
            try:
                with h5py.File(path, "r") as f:
                    arrays = {k for k in f.keys() if isinstance(f.get(k), h5py.Dataset)}
                    facts[s] = {"arrays": arrays, "members": set(f.keys()), "fine_classes": f.attrs.get("fine_classes"),
                                "vehicles": int(f["box2d"].shape[2]) if "box2d" in arrays else None}
            except OSError:
                raise ShardError(f"{path}: missing or not a readable HDF5 file; delete it and rerun "
                                 f"`swarmgen render --out {self.roots[s]}` with the options that made it") from None
        return facts[s]

    def _fine_table(self) -> list[dict] | None:
        """The fine class table (shard attribute ``fine_classes``), needed for
        ``classes="fine"`` and for the coarse ``bev``; the same in every dataset."""
        if self.class_table != "fine" and "bev" not in self.modalities:
            return None
        tables = []
        for s, r in enumerate(self.roots):
            facts = self._first_shard_facts(s)
            has = "segmentation_fine" in facts["members"] or self.class_table != "fine"
            text = facts["fine_classes"]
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
        return [self._first_shard_facts(s)["vehicles"] for s in range(len(self.roots))]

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
                 *(["boxes: box2d, box2d_projected, box_visible, visible_pixels, silhouette_pixels, "
                    "visible_fraction, truncation (N, V, ...); vehicle_id, vehicle_class, vehicle_moving, "
                    "vehicle_valid, box3d, vehicle_velocity (V, ...); V = "
                    + "/".join(map(str, sorted(set(self._vehicle_counts))))
                    + (f", padded to {self.pad_vehicles}" if self.pad_vehicles is not None else "")]
                   if "boxes" in self.modalities else []),
                 *(["bev: bev (classes), bev_vehicle (Y, X) of "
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
    def _shard_expect(self, m, shard: int) -> dict:
        return {**m.shard_identity(shard), "config": {k: m.config.get(k) for k in ("seed", "scene", "trajectory")}}

    def _dims(self, path: Path) -> dict:
        """The symbols of shard (or variant) file ``path``'s shape templates: F frames, N
        drones, H x W pixels (from the manifest), V vehicles (the first shard's count)."""
        if not hasattr(self, "_dims_of"):
            self._dims_of = {}
            for s, (root, m) in enumerate(zip(self.roots, self.manifests)):
                h, w = self._stored_size(s)
                for _i, rec in m.shards.items():
                    dims = {"F": int(rec["frame_stop"]) - int(rec["frame_start"]), "N": int(m.n_drones),
                            "H": h, "W": w}
                    if self._vehicle_counts is not None:
                        dims["V"] = self._vehicle_counts[s]
                    self._dims_of[str(root / rec["file"])] = dims
        path = Path(path)
        got = self._dims_of.get(str(path))
        if got is None and len(path.parents) > 2:  # a variant file: ROOT/variants/<kind>/<shard file>
            got = self._dims_of.get(str(path.parents[2] / path.name))
        return dict(got or {})

    # --- samples and batches --------------------------------------------------------------
    def __getitem__(self, idx: int) -> SwarmData:
        """One frame of the swarm (keys in swarmgen/data/sample.py), transformed."""
        return self.__getitems__([idx])[0]

    def __getitems__(self, indices: Sequence[int]) -> list[SwarmData]:
        """The frames ``indices``, transformed; their node tensors are row views of one
        set of batch buffers (``SwarmLoader`` collates them without a copy)."""
        indices = list(indices)
        if not indices:
            raise ValueError("no indices: a batch needs at least one frame")
        requests = [self._request(i) for i in indices]
        if len({self._stored_size(r.source) for r in requests}) > 1:  # one read per stored size
            out = [f for i in indices for f in self.__getitems__([i])]
            self._check_sizes(out)
            return out
        if len(indices) > 1:
            if "overlap" in self.modalities:
                self._check_counts([len(r.drones) for r in requests])
            if "boxes" in self.modalities:
                self._check_vehicles(requests)
            if "bev" in self.modalities:
                self._check_bev(requests)
        small, nodes = self._read(requests)
        small = [d.to_dict() for d in small]  # plain dicts: PyG's item access is slow in a loop
        counts = [int(d.pop("num_nodes")) for d in small]
        if len(self._head):  # the node-level keys of all frames as one Data for the row-wise transforms
            node_keys = [k for k, v in small[0].items() if k not in FRAME_KEYS and torch.is_tensor(v)]
            stacked = SwarmData(num_nodes=sum(counts), **nodes,
                                **{k: torch.cat([d.pop(k) for d in small]) for k in node_keys})
            nodes = {k: v for k, v in self._head(stacked).to_dict().items() if torch.is_tensor(v)}
        out, r0 = [], 0
        for d, n in zip(small, counts):
            d.update((k, v[r0:r0 + n]) for k, v in nodes.items())
            out.append(self._tail(SwarmData(num_nodes=n, **d)))
            r0 += n
        if len(out) > 1:
            self._check_sizes(out)
        return out

    @staticmethod
    def _check_counts(counts: list[int]) -> None:
        if len(set(counts)) > 1:
            raise ConfigError(f"frames of {' and '.join(map(str, sorted(set(counts))))} drones in one batch cannot "
                              "stack their (N, N) 'overlap' rows; batch runs of one drone count (campaign where=) "
                              "or drop 'overlap'")

    def _check_vehicles(self, requests: list[FrameRequest]) -> None:
        counts = sorted({self._served_vehicles(r.source) for r in requests})
        if len(counts) > 1:
            raise ConfigError(f"frames of scenes with {' and '.join(map(str, counts))} vehicles in one batch cannot "
                              f"stack their (N, V, 4) boxes; pass SwarmDataset(pad_vehicles=ds.max_vehicles) "
                              f"({self.max_vehicles}) or batch runs of one scene (campaign where=)")

    def _bev_shape(self, s: int) -> tuple[int, int]:
        lab = (self.manifests[s].config.get("render") or {}).get("labels") or {}
        return LabelConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in lab.items()}).bev_shape

    def _check_bev(self, requests: list[FrameRequest]) -> None:
        shapes = sorted({self._bev_shape(r.source) for r in requests})
        if len(shapes) > 1:
            raise ConfigError(f"frames with BEV maps of {' and '.join(f'{y}x{x}' for y, x in shapes)} cells in one "
                              "batch cannot stack; batch runs of one render.labels window (campaign where=)")

    def _check_sizes(self, data) -> None:
        frames = data if isinstance(data, list) else [data]
        sizes = {tuple(d[k].shape[-2:]) for d in frames for k in T.Resize.SIZE_KEYS if k in d}
        if len(sizes) > 1:
            raise ConfigError(f"frames of different resolutions {sorted(sizes)} in one batch; "
                              "resize them (T.Resize((H, W)) in the transform chain)")

    def _request(self, idx: int) -> FrameRequest:
        s, frame = self.index[idx]
        m = self.manifests[s]
        drones = self._drones_of(s)
        epoch = int(self._epoch[0])
        kind, level = self._assignment(len(drones), frame, epoch, int(m.seed))
        req = FrameRequest(frame=frame, source=s, drones=drones, corruption=kind, intensity=level, epoch=epoch)
        if self._comm is not None:
            traj = m.config["trajectory"]
            req.comm_frame = frame - self._comm.latency_frames(float(traj["duration"]) / int(traj["frames"]))
            req.comm_images = self._comm.reads_views()
        return req
