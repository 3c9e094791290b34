"""Composable transforms of swarm samples, in the style of ``torch_geometric.transforms``.

    from swarmgen.data import SwarmDataset, transforms as T
    ds = SwarmDataset("data/nh16", split="train", transform=T.Compose([
        T.Corrupt(TrainPolicy()),        # which views are read corrupted (stored or on the fly)
        T.Resize((112, 112)),            # RGB area, labels and depth nearest, K rescaled
        T.Normalize(),                   # uint8 RGB -> float32, ImageNet mean/std
        T.LongLabels(),                  # segmentation uint8 -> int64 (cross-entropy targets)
        T.RadiusGraph(25.0),             # edges j -> i within 25 m
        T.PoseFeatures(scale=25.0),      # edge_attr: pose of j in i's frame, metres / 25
    ]))
    # or edges where views share content (needs the stored "overlap", read automatically):
    #   T.OverlapGraph(0.2)              # j -> i where j sees >= 20 % of i's view, edge_weight = that share
    # a control, after a CommModel and before PoseFeatures: every sent pose another drone's
    #   T.ShufflePoses(seed=0)

A transform is a callable ``t(data) -> data`` on one frame (a :class:`SwarmData`, keys
in swarmgen/data/sample.py), as in PyG; what is *read* (files, frames, drones,
modalities, corrupted views) is decided by :class:`SwarmDataset
<swarmgen.data.SwarmDataset>`'s arguments before any transform runs.

``rowwise = True`` marks a transform whose result on the rows of several frames
stacked as one ``Data`` is the stack of its results per frame (it touches node-level
keys only, row by row: ``Normalize``, ``LongLabels``, ``DepthCap``, ``Resize``).  The
loader applies the leading row-wise transforms of a chain once to the stacked rows of
a batch (one allocation per key instead of one per frame), the rest frame by frame.
``requires`` names modalities the transform reads (the dataset reads them even when
``modalities=`` does not name them).
"""

from __future__ import annotations

import math
import zlib
from typing import Callable, Sequence

import cv2
import numpy as np
import torch

from ..config import ConfigError
from .batching import empty, in_worker
from .graph import EDGE_DIM, edge_features, knn_graph, overlap_graph, overlap_weights, radius_graph

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class BaseTransform:
    """Base class: implement ``forward(data) -> data`` on one frame.

    ``requires``: modalities the transform reads (SwarmDataset reads them even when
    ``modalities=`` does not name them, e.g. ``"overlap"`` for :class:`OverlapGraph`);
    ``rowwise``: see the module docstring."""

    rowwise = False
    requires: tuple[str, ...] = ()

    def __call__(self, data):
        return self.forward(data)

    def forward(self, data):
        raise NotImplementedError

    def _args(self) -> str:
        return ""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._args()})"


class Compose(BaseTransform):
    """Applies ``transforms`` in order."""

    def __init__(self, transforms: Sequence[Callable]):
        self.transforms = [t for t in transforms if t is not None]
        for t in self.transforms:
            if not callable(t):
                raise ConfigError(f"transform {t!r} is not callable; pass transforms such as T.Resize((112, 112))")

    @property
    def rowwise(self) -> bool:
        return all(getattr(t, "rowwise", False) for t in self.transforms)

    @property
    def requires(self) -> tuple[str, ...]:
        out: list[str] = []
        for t in self.transforms:
            out += [m for m in getattr(t, "requires", ()) if m not in out]
        return tuple(out)

    def forward(self, data):
        for t in self.transforms:
            data = t(data)
        return data

    def __iter__(self):
        return iter(self.transforms)

    def __len__(self) -> int:
        return len(self.transforms)

    def __repr__(self) -> str:
        if not self.transforms:
            return "Compose([])"
        inner = ",\n".join(f"  {t!r}" for t in self.transforms)
        return f"Compose([\n{inner}\n])"


def _alloc(shape, dtype: torch.dtype) -> torch.Tensor:
    """A new buffer, in shared memory inside a DataLoader worker (no hand-over copy)."""
    return empty(tuple(shape), dtype, in_worker())


# --- depth -------------------------------------------------------------------------------

class DepthCap(BaseTransform):
    """Depth beyond ``max_depth`` metres becomes invalid (0, ``depth_valid`` False)."""

    rowwise = True

    def __init__(self, max_depth: float):
        if not max_depth > 0:
            raise ConfigError(f"depth_cap must be > 0 metres, got {max_depth}")
        self.max_depth = float(max_depth)

    def forward(self, data):
        if "depth" in data:
            far = data.depth > self.max_depth
            data.depth = data.depth.masked_fill(far, 0.0)
            if "depth_valid" in data:
                data.depth_valid = data.depth_valid & ~far
        return data

    def _args(self) -> str:
        return f"{self.max_depth:g}"


# --- resizing ----------------------------------------------------------------------------

DEPTH_RULES = ("nearest", "min")


def _nearest_index(n_in: int, n_out: int) -> np.ndarray:
    """Source index under each output pixel's centre: floor((i + 0.5) * n_in / n_out)
    (what OpenCV's INTER_NEAREST_EXACT samples)."""
    return np.minimum(np.floor((np.arange(n_out) + 0.5) * n_in / n_out).astype(np.int64), n_in - 1)


def _min_valid(depth: np.ndarray, h: int, w: int) -> np.ndarray:
    """(R, H, W) depth (0 = invalid) -> (R, h, w): the nearest valid surface in each
    output pixel's footprint (source rows floor(i H / h) .. floor((i + 1) H / h) - 1, the
    same for columns); an axis that is enlarged samples the nearest source pixel."""
    R, H, W = depth.shape
    d = np.where(depth > 0, depth, np.inf)
    if h <= H:
        d = np.minimum.reduceat(d, np.floor(np.arange(h) * H / h).astype(np.int64), axis=1)
    else:
        d = d[:, _nearest_index(H, h)]
    if w <= W:
        d = np.minimum.reduceat(d, np.floor(np.arange(w) * W / w).astype(np.int64), axis=2)
    else:
        d = d[:, :, _nearest_index(W, w)]
    return np.where(np.isfinite(d), d, 0).astype(np.float32)


class Resize(BaseTransform):
    """Resize every image-like key to ``size = (h, w)`` and rescale ``intrinsics``.

    - ``rgb``: area averaging when both axes shrink, else bilinear (it is a picture).
    - ``segmentation``, ``instance``: the source pixel under the output pixel's centre
      (OpenCV INTER_NEAREST_EXACT; plain NEAREST takes the top-left one and shifts
      labels against K).
    - ``depth`` + ``depth_valid``: never averaged (an average across an occlusion edge is
      a depth no surface has).  ``depth="nearest"`` (default) samples the same source
      pixel as the labels, so every output pixel's depth, class and instance describe
      one surface point; ``depth="min"`` keeps the nearest valid surface of the pixel's
      footprint (conservative for obstacles; disagrees with the labels at edges).
      ``bench/depth_resize.py`` measures both against a native render at the output
      size (docs/benchmarks.md).
    - the optional truths follow the labels' rule (the same source pixel, so they describe
      the same surface point as depth, class and instance): ``normals`` (stay unit
      vectors), ``flow_valid`` and ``covisibility`` (bit flags are never mixed) sampled
      as they are; ``flow_forward`` / ``flow_backward`` sampled and their vectors scaled
      to the new pixel size per axis, ``du * w / W``, ``dv * h / H`` (a displacement in
      output pixels; exact under the ``intrinsics`` rule below).  ``overlap`` is a
      property of the stored views (fractions of their pixels) and stays as it is.
    - ``intrinsics``: pixel centres at integer coordinates, u' + 0.5 = (u + 0.5) * w / W.
    - the 2-D boxes ``box2d``, ``box2d_projected`` (x0, y0, x1, y1) are in those image
      coordinates (the image spans -0.5 .. W - 0.5), so they follow the same rule per
      axis: x' = (x + 0.5) * w / W - 0.5, y' = (y + 0.5) * h / H - 0.5 (the pixel-edge
      distance from the image's left edge scales by w / W; NaN stays NaN).  A projected
      box is then exactly the projection through the rescaled K; a tight box is the
      scaled box of the stored pixels, not recomputed from resized masks.  The pixel
      counts, fractions and the BEV maps are properties of the stored views / the
      scene and stay as they are.
    """

    rowwise = True

    IMAGE_KEYS = ("rgb", "rgb_comm")
    LABEL_KEYS = ("segmentation", "instance", "covisibility")
    # (R, C, H, W) truths sampled like the labels; the flows' (du, dv) are also rescaled
    VECTOR_KEYS = ("normals", "flow_valid", "flow_forward", "flow_backward")
    FLOW_KEYS = ("flow_forward", "flow_backward")
    BOX_KEYS = ("box2d", "box2d_projected")

    def __init__(self, size: tuple[int, int], depth: str = "nearest"):
        if len(size) != 2 or not all(int(s) >= 1 for s in size):
            raise ConfigError(f"size must be (height, width) in pixels >= 1, got {size!r}")
        if depth not in DEPTH_RULES:
            raise ConfigError(f"Resize depth rule must be one of {', '.join(DEPTH_RULES)}, got {depth!r}")
        self.size = (int(size[0]), int(size[1]))
        self.depth = depth

    def forward(self, data):
        h, w = self.size
        src = self._source_size(data)
        if src is None or src == (h, w):
            return data
        H, W = src
        for key in self.IMAGE_KEYS:
            if key in data:
                data[key] = self._image(data[key], h, w)
        for key in self.LABEL_KEYS:
            if key in data:
                data[key] = self._label(data[key], h, w)
        for key in self.VECTOR_KEYS:
            if key in data:
                data[key] = self._vector(data[key], h, w, (w / W, h / H) if key in self.FLOW_KEYS else None)
        if "depth" in data:
            dep = data.depth[:, 0].numpy()
            if self.depth == "nearest":
                out = dep[:, _nearest_index(H, h)[:, None], _nearest_index(W, w)[None, :]]
            else:
                out = _min_valid(dep, h, w)
            t = _alloc((len(dep), 1, h, w), torch.float32)
            np.copyto(t.numpy()[:, 0], out)
            data.depth = t
            if "depth_valid" in data:
                v = _alloc((len(dep), 1, h, w), torch.bool)
                np.greater(out, 0, out=v.numpy()[:, 0])
                data.depth_valid = v
        for key in self.BOX_KEYS:
            if key in data:
                data[key] = self._boxes(data[key], w / W, h / H)
        if "intrinsics" in data:
            K = data.intrinsics.clone()
            sx, sy = w / W, h / H
            K[:, 0, 0] *= sx
            K[:, 1, 1] *= sy
            K[:, 0, 2] = (K[:, 0, 2] + 0.5) * sx - 0.5
            K[:, 1, 2] = (K[:, 1, 2] + 0.5) * sy - 0.5
            data.intrinsics = K
        return data

    SIZE_KEYS = ("rgb", "depth", "segmentation", "instance", "normals", "flow_forward", "flow_backward",
                 "flow_valid", "covisibility")

    @classmethod
    def _source_size(cls, data):
        for key in cls.SIZE_KEYS:
            if key in data:
                return tuple(data[key].shape[-2:])
        return None

    def _image(self, x: torch.Tensor, h: int, w: int) -> torch.Tensor:
        """(R, 3, H, W) (channels-last memory) -> (R, 3, h, w), channels-last."""
        hwc = x.permute(0, 2, 3, 1).contiguous().numpy()  # a view for the reader's channels-last buffers
        H, W = hwc.shape[1:3]
        interp = cv2.INTER_AREA if h < H and w < W else cv2.INTER_LINEAR
        out = _alloc((len(hwc), h, w, hwc.shape[3]), x.dtype)
        o = out.numpy()
        for i in range(len(hwc)):
            cv2.resize(hwc[i], (w, h), dst=o[i], interpolation=interp)
        return out.permute(0, 3, 1, 2)

    @staticmethod
    def _label(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
        H, W = x.shape[-2:]
        a = x.numpy()[:, _nearest_index(H, h)[:, None], _nearest_index(W, w)[None, :]]  # one gather
        out = _alloc(a.shape, x.dtype)
        np.copyto(out.numpy(), a)
        return out

    @staticmethod
    def _vector(x: torch.Tensor, h: int, w: int, scale: tuple[float, float] | None) -> torch.Tensor:
        """(R, C, H, W) (any memory layout) -> (R, C, h, w) channels-last: the source
        pixel under each output pixel's centre; ``scale`` = (sx, sy) multiplies channels
        0 and 1 (flow vectors, in the tensor's dtype)."""
        H, W = x.shape[-2:]
        hwc = x.permute(0, 2, 3, 1).numpy()
        out = _alloc((len(hwc), h, w, hwc.shape[3]), x.dtype)
        o = out.numpy()
        np.copyto(o, hwc[:, _nearest_index(H, h)[:, None], _nearest_index(W, w)[None, :]])
        if scale is not None:
            o[..., 0] *= o.dtype.type(scale[0])
            o[..., 1] *= o.dtype.type(scale[1])
        return out.permute(0, 3, 1, 2)

    @staticmethod
    def _boxes(x: torch.Tensor, sx: float, sy: float) -> torch.Tensor:
        """(..., 4) (x0, y0, x1, y1) in K's image coordinates -> the same box in the
        resized image: (c + 0.5) * s - 0.5 per axis, computed in float64."""
        b = x.numpy().astype(np.float64)
        b[..., 0::2] = (b[..., 0::2] + 0.5) * sx - 0.5
        b[..., 1::2] = (b[..., 1::2] + 0.5) * sy - 0.5
        out = _alloc(x.shape, x.dtype)
        np.copyto(out.numpy(), b, casting="same_kind")
        return out

    def _args(self) -> str:
        return f"size={self.size}" + (f", depth={self.depth!r}" if self.depth != "nearest" else "")


# --- dtypes --------------------------------------------------------------------------------

class Normalize(BaseTransform):
    """``rgb`` uint8 -> float32 ``(x / 255 - mean) / std`` per channel (ImageNet's by
    default), keeping the channels-last memory layout.  To normalise on the GPU instead,
    leave it out and call :func:`swarmgen.data.normalize` on the device."""

    rowwise = True

    def __init__(self, mean=IMAGENET_MEAN, std=IMAGENET_STD):
        self.mean, self.std = tuple(float(m) for m in mean), tuple(float(s) for s in std)
        self._mean = torch.tensor(self.mean, dtype=torch.float32) * 255.0
        self._inv_std = 1.0 / (torch.tensor(self.std, dtype=torch.float32) * 255.0)

    KEYS = ("rgb", "rgb_comm")

    def forward(self, data):
        for key in self.KEYS:
            if key not in data or data[key].dtype != torch.uint8:
                continue
            hwc = data[key].permute(0, 2, 3, 1)  # the stored bytes' layout
            img = _alloc(hwc.shape, torch.float32).copy_(hwc)
            # cast, then in place: 2.5x faster than one type-promoting torch.sub(out=)
            img.sub_(self._mean).mul_(self._inv_std)
            data[key] = img.permute(0, 3, 1, 2)
        return data

    def _args(self) -> str:
        if (self.mean, self.std) == (IMAGENET_MEAN, IMAGENET_STD):
            return ""
        return f"mean={self.mean}, std={self.std}"


class LongLabels(BaseTransform):
    """Class ids as int64 (what ``cross_entropy`` takes); ``keys`` default segmentation."""

    rowwise = True

    def __init__(self, keys: Sequence[str] = ("segmentation",)):
        self.keys = tuple(keys)

    def forward(self, data):
        for key in self.keys:
            if key in data and data[key].dtype != torch.int64:
                data[key] = _alloc(data[key].shape, torch.int64).copy_(data[key])
        return data

    def _args(self) -> str:
        return "" if self.keys == ("segmentation",) else f"keys={self.keys}"


# --- graphs ---------------------------------------------------------------------------------

class _Graph(BaseTransform):
    """Builds ``edge_index`` per frame from a node-level input, ``position`` by default
    (flow j -> i, see graph.py); removes the features of a previous graph."""

    def node_input(self, data) -> np.ndarray:
        """(N, ...) per-node input of :meth:`edges`."""
        return data.position.double().numpy()

    def edges(self, x: np.ndarray) -> np.ndarray:
        """edge_index (2, E) of one frame from its rows of :meth:`node_input`."""
        raise NotImplementedError

    def forward(self, data):
        for key in ("edge_attr", "edge_weight"):  # stale features of a previous graph
            if key in data:
                del data[key]
        data.edge_index = torch.from_numpy(self.edges(self.node_input(data)))
        return data


class RadiusGraph(_Graph):
    """Directed edges j -> i for every pair of drones within ``r`` metres
    (``math.inf`` = every pair); ``loop`` adds i -> i.  Like ``T.RadiusGraph``."""

    def __init__(self, r: float, loop: bool = False):
        if not r > 0:
            raise ConfigError(f"graph radius must be > 0 metres (inf = complete), got {r}")
        self.r, self.loop = float(r), bool(loop)

    def edges(self, position):
        return radius_graph(position, self.r, self.loop)

    def _args(self) -> str:
        return f"r={self.r:g}" + (", loop=True" if self.loop else "")


class CompleteGraph(RadiusGraph):
    """Every drone receives from every other (``loop`` adds i -> i)."""

    def __init__(self, loop: bool = False):
        super().__init__(math.inf, loop)

    def _args(self) -> str:
        return "loop=True" if self.loop else ""


class KNNGraph(_Graph):
    """Each drone receives from its ``k`` nearest others (ties broken by index)."""

    def __init__(self, k: int, loop: bool = False):
        if int(k) < 1:
            raise ConfigError(f"k must be >= 1, got {k}")
        self.k, self.loop = int(k), bool(loop)

    def edges(self, position):
        return knn_graph(position, self.k, self.loop)

    def _args(self) -> str:
        return f"k={self.k}" + (", loop=True" if self.loop else "")


def _need_overlap(data, who: str) -> np.ndarray:
    if "overlap" not in data:
        raise ConfigError(f"{who} needs the 'overlap' key: read it with SwarmDataset(modalities=(..., 'overlap')) "
                          "from a dataset rendered with `swarmgen render --modalities covisibility`")
    return data.overlap.numpy()


def _set_overlap_weights(data) -> None:
    """``edge_weight`` (E,) float32 = overlap[i, j] of each edge j -> i."""
    ov = _need_overlap(data, "an overlap edge weight")
    data.edge_weight = torch.from_numpy(overlap_weights(ov, data.edge_index.numpy()))


class OverlapGraph(_Graph):
    """Edges where views share content: j -> i when drone j sees at least ``threshold``
    (a fraction in [0, 1]) of drone i's valid pixels, ``overlap[i, j] >= threshold`` (the
    stored per-frame matrix, see graph.overlap_graph), so a message goes to the drone it
    can tell something about.  ``edge_weight`` (E,) float32 = ``overlap[i, j]``; ``loop``
    adds i -> i (weight 1).  Needs the ``overlap`` modality (read automatically)."""

    requires = ("overlap",)

    def __init__(self, threshold: float, loop: bool = False):
        if not isinstance(threshold, (int, float)) or not 0.0 <= threshold <= 1.0:
            raise ConfigError(f"overlap graph threshold is a fraction of a view in [0, 1], got {threshold}")
        self.threshold, self.loop = float(threshold), bool(loop)

    def node_input(self, data) -> np.ndarray:
        return _need_overlap(data, "OverlapGraph")

    def edges(self, overlap):
        return overlap_graph(overlap, self.threshold, self.loop)

    def forward(self, data):
        data = super().forward(data)
        _set_overlap_weights(data)
        return data

    def _args(self) -> str:
        return f"threshold={self.threshold:g}" + (", loop=True" if self.loop else "")


class OverlapWeight(BaseTransform):
    """``edge_weight`` (E,) float32 of any graph: ``overlap[i, j]`` for edge j -> i, the
    fraction of i's valid pixels that j sees (1 on self loops; for ``GCNConv(...,
    edge_weight)`` and the like).  Put it after a transform that removes edges
    (``CommModel``).  Needs the ``overlap`` modality (read automatically)."""

    requires = ("overlap",)

    def forward(self, data):
        if "edge_index" not in data:
            raise ConfigError("OverlapWeight weighs edges: put a graph transform (T.RadiusGraph, T.KNNGraph, "
                              "T.CompleteGraph, T.OverlapGraph) before it")
        _set_overlap_weights(data)
        return data


def derangement(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) int64 permutation with no fixed point (perm[j] != j for every j), uniform
    over such permutations (rejection: a uniform permutation is one with probability
    ~1/e); n = 1 -> [0] (a lone drone has no other pose to take), n = 0 -> []."""
    if n < 2:
        return np.arange(n, dtype=np.int64)
    while True:
        perm = rng.permutation(n)
        if not np.any(perm == np.arange(n)):
            return perm.astype(np.int64)


class ShufflePoses(BaseTransform):
    """A control: every drone's *sent* pose replaced by another drone's of the same frame.

    ``pose_comm[j]`` (what drone j sent, :class:`CommModel <swarmgen.data.CommModel>`)
    becomes ``pose_comm[perm[j]]`` for a seeded derangement ``perm`` of the frame's
    drones (no drone keeps its own; a pure function of ``seed``, the dataset index
    ``source`` and the frame, the same for every model and epoch).  The receiver's own
    estimate ``pose_est`` is untouched, and so are the images: each message arrives
    with a wrong but plausible pose, which is what a fusion that uses geometry must be
    hurt by.  Without a CommModel the exact poses are what was sent: ``pose_est`` and
    ``pose_comm`` are created from ``pose`` (then ``PoseFeatures`` and
    ``swarmgen.models.context_from_batch`` read them).  A frame of one drone is
    unchanged.  Put it after the CommModel and before ``PoseFeatures``."""

    def __init__(self, seed: int = 0):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"ShufflePoses seed must be an integer >= 0, got {seed!r}")
        self.seed = int(seed)

    def permutation(self, n: int, frame: int, source: int = 0) -> np.ndarray:
        """(n,) the derangement of frame ``frame`` of dataset ``source``."""
        key = (zlib.crc32(b"shuffle-poses"), int(source), int(frame))
        return derangement(n, np.random.Generator(np.random.PCG64(np.random.SeedSequence(self.seed, spawn_key=key))))

    def forward(self, data):
        if "pose_est" not in data:
            data.pose_est = data.pose.clone()
        sent = data.pose_comm if "pose_comm" in data else data.pose_est
        source = int(data.source[0]) if "source" in data else 0
        perm = torch.from_numpy(self.permutation(len(sent), int(data.frame[0]), source))
        data.pose_comm = sent[perm].clone()
        return data

    def _args(self) -> str:
        return f"seed={self.seed}"


class PoseFeatures(BaseTransform):
    """``edge_attr`` (E, 10): the pose of source j in target i's camera frame,
    ``[t / scale (3), r1 (3), r2 (3), |t| / scale (1)]`` (see graph.py).

    The rotation entries are unit-scale; translations are metres, tens of them apart in
    a swarm.  ``scale`` (metres) brings them to the same order: the graph's radius is
    the natural choice (every edge then has |t| / scale <= 1), and the trainer uses it
    (``data.pose_scale``).  ``scale=None`` keeps metres."""

    def __init__(self, scale: float | None = None):
        if scale is not None and not (scale > 0 and math.isfinite(scale)):
            raise ConfigError(f"pose feature scale must be a finite number of metres > 0 or None, got {scale}")
        self.scale = None if scale is None else float(scale)

    def forward(self, data):
        if "edge_index" not in data:
            raise ConfigError("PoseFeatures needs edge_index: put a graph transform (T.RadiusGraph, T.KNNGraph, "
                              "T.CompleteGraph) before it")
        if "pose_comm" in data:  # what the drones know (CommModel): sender's message in receiver's estimate
            feats = edge_features(data.pose_est.double().numpy(), data.edge_index.numpy(),
                                  data.pose_comm.double().numpy())
        else:
            feats = edge_features(data.pose.double().numpy(), data.edge_index.numpy())
        if self.scale is not None:
            feats[:, :3] /= self.scale
            feats[:, 9] /= self.scale
        data.edge_attr = torch.from_numpy(feats)
        return data

    def _args(self) -> str:
        return "" if self.scale is None else f"scale={self.scale:g}"


__all__ = ["BaseTransform", "Compose", "CompleteGraph", "DEPTH_RULES", "DepthCap", "EDGE_DIM", "KNNGraph",
           "LongLabels", "Normalize", "OverlapGraph", "OverlapWeight", "PoseFeatures", "RadiusGraph", "Resize",
           "ShufflePoses", "derangement"]
