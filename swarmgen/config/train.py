"""Training configuration: model, data protocol, optimiser (the paper's defaults).

Saved in every checkpoint; ``swarmgen train --config FILE`` loads it from YAML and
flags override single values.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .base import ConfigError, require

SCENARIOS = ("none", "partial", "full")
COMPRESSIONS = ("none", "fp16", "int8")   # swarmgen.models.messages (restated: no torch import here)
SPLIT_BY = ("frames", "runs")
SWEEP_STRIDES = (2, 4, 8, 16)             # the encoder skips (swarmgen.models.encoder.STRIDES without 32)
GRAPHS = ("radius", "overlap")      # data.graph


@dataclass(frozen=True)
class CommConfig:
    """The communication model of a run (``swarmgen.data.CommModel`` arguments, same units):
    pose error (metres, degrees), latency (frames or milliseconds), message loss.  All
    zero (the default) = no communication model: exact poses, no delay, no loss."""

    xyz_std: float = 0.0               # metres, white position error per axis
    rpy_std: float = 0.0               # degrees, attitude error per rotation-vector component
    xyz_bias: float = 0.0              # metres, std of the slowly drifting position bias
    bias_period: float = 20.0          # seconds
    latency: int = 0                   # frames
    latency_ms: float | None = None    # or milliseconds (rounded to frames); not both
    drop: float = 0.0                  # probability a directed message is lost
    burst: int | None = None           # frames per loss block (None: independent per frame)
    range_loss: tuple[float, float] | None = None  # (d50 metres, width metres)
    seed: int = 0
    position_error: str = "gaussian"   # or "gnss": the stored GNSS error of quadrotor datasets
    shuffle_poses: bool = False        # a control: every sent pose replaced by another drone's of the frame
                                       # (swarmgen.data.transforms.ShufflePoses, seeded by ``seed``)

    def __post_init__(self):
        for name in ("xyz_std", "rpy_std", "xyz_bias"):
            require(getattr(self, name) >= 0, f"data.comm.{name}: must be >= 0, got {getattr(self, name)}")
        require(self.bias_period > 0, f"data.comm.bias_period: must be > 0 seconds, got {self.bias_period}")
        require(self.latency >= 0, f"data.comm.latency: must be >= 0 frames, got {self.latency}")
        require(self.latency_ms is None or self.latency_ms >= 0,
                f"data.comm.latency_ms: must be >= 0 or null, got {self.latency_ms}")
        require(self.latency_ms is None or self.latency == 0, "data.comm: give latency (frames) or latency_ms, not both")
        require(0.0 <= self.drop <= 1.0, f"data.comm.drop: must be a probability in [0, 1], got {self.drop}")
        require(self.burst is None or self.burst >= 1, f"data.comm.burst: must be >= 1 frames or null, got {self.burst}")
        require(self.range_loss is None or self.range_loss[1] > 0,
                f"data.comm.range_loss: must be [d50, width > 0] metres or null, got {self.range_loss}")
        require(self.seed >= 0, f"data.comm.seed: must be >= 0, got {self.seed}")
        require(self.position_error in ("gaussian", "gnss"),
                f"data.comm.position_error: must be gaussian or gnss, got {self.position_error!r}")
        require(isinstance(self.shuffle_poses, bool),
                f"data.comm.shuffle_poses: must be true or false, got {self.shuffle_poses!r}")
        require(self.position_error != "gnss" or (self.xyz_std == 0 and self.xyz_bias == 0),
                "data.comm.position_error: gnss takes the position error from the stored GNSS fixes; "
                "set xyz_std and xyz_bias to 0 (or use gaussian)")

    @property
    def active(self) -> bool:
        """Whether any effect of the CommModel is configured (else the loader runs without
        one); ``shuffle_poses`` is a transform of its own and does not count."""
        return bool(self.xyz_std or self.rpy_std or self.xyz_bias or self.latency or self.latency_ms
                    or self.drop or self.range_loss is not None or self.position_error != "gaussian")


@dataclass(frozen=True)
class ModelConfig:
    """Encoder + fusion + decoders (swarmgen.models.build_model arguments)."""

    fusion: str = "gat"          # a name of swarmgen.models.fusion_names()
    hidden: int = 128            # width of the first attention layer: heads x hidden/heads channels (the
                                 # paper: hidden 128; the published code used 8 x 128, i.e. hidden 1024)
    heads: int = 8
    out_dim: int = 64            # fused message size
    dropout: float = 0.1
    depth_scale: float | None = None  # metres, depth = depth_scale * softplus(raw), so the net starts at
                                      # it; null = the mean valid depth of the training split (measured)
    backbone_weights: str | None = None  # a torchvision MobileNetV2 state dict (no download, ever)
    compression: str = "none"    # quantisation of the sent features: none | fp16 | int8 (swarmgen.models.messages)
    # feature-map fusion (sweep, swarmgen.models.sweep); ignored by the other fusions
    sweep_planes: int = 16       # depth hypotheses, uniform in inverse depth from sweep_near to sweep_far
    sweep_near: float = 10.0     # metres, nearest plane
    sweep_far: float = 400.0     # metres, farthest plane
    sweep_stride: int = 8        # encoder skip fused: 2, 4, 8 or 16
    sweep_channels: int = 16     # channels of the sent map (C_msg; bytes = C_msg x H/s x W/s x element size)
    gate: bool = False           # learned per-neighbour gate (sweep): messages it scores < 0.5 are not sent at eval
    gate_weight: float = 0.1     # weight of the gate's BCE against the stored overlap (when the data has it)

    def __post_init__(self):
        for name in ("hidden", "heads", "out_dim"):
            require(getattr(self, name) >= 1, f"model.{name}: must be >= 1, got {getattr(self, name)}")
        require(0.0 <= self.dropout < 1.0, f"model.dropout: must be in [0, 1), got {self.dropout}")
        require(self.depth_scale is None or self.depth_scale > 0,
                f"model.depth_scale: must be > 0 metres or null, got {self.depth_scale}")
        require(self.compression in COMPRESSIONS,
                f"model.compression: must be one of {', '.join(COMPRESSIONS)}, got {self.compression!r}")
        require(self.sweep_planes >= 2, f"model.sweep_planes: must be >= 2, got {self.sweep_planes}")
        require(0 < self.sweep_near < self.sweep_far < float("inf"),
                f"model.sweep_near, sweep_far: must be metres with 0 < near < far, got {self.sweep_near}, "
                f"{self.sweep_far}")
        require(self.sweep_stride in SWEEP_STRIDES,
                f"model.sweep_stride: must be one of {', '.join(map(str, SWEEP_STRIDES))}, got {self.sweep_stride}")
        require(self.sweep_channels >= 1, f"model.sweep_channels: must be >= 1, got {self.sweep_channels}")
        require(isinstance(self.gate, bool), f"model.gate: must be true or false, got {self.gate!r}")
        require(self.gate_weight >= 0 and self.gate_weight != float("inf"),
                f"model.gate_weight: must be >= 0 (finite), got {self.gate_weight}")


@dataclass(frozen=True)
class DataConfig:
    """How training samples are made from a swarmgen dataset."""

    threshold: float | None = 25.0     # communication radius in metres; null = complete graph
    graph: str = "radius"              # radius: drones within ``threshold``; overlap: j -> i when j sees at least
                                       # ``overlap_threshold`` of i's view (the stored overlap matrix, an oracle;
                                       # needs datasets rendered with --modalities covisibility)
    overlap_threshold: float = 0.05    # graph overlap: the fraction of the receiver's valid pixels, in [0, 1]
    edge_overlap: bool = False         # read the stored overlap and give every edge its weight (edge_weight =
                                       # overlap[i, j], a gate's supervision); always on with graph overlap
    eval_cap_m: float = 200.0          # metres: the split metrics (all / covisible / rest) count valid pixels
                                       # with true depth <= this (swarmgen.train.loop.evaluate_loader)
    pose_scale: float | None = None    # metres that divide the edge features' translations (rotation entries are
                                       # unit-scale); null = the threshold (50 m for a complete graph)
    size: tuple[int, int] | None = None  # (H, W) resize, multiples of 32; null = as stored (224 x 224)
    depth_cap: float | None = None     # metres; beyond it depth is invalid (null: only the sky is invalid)
    corruption_types: tuple[str, ...] = ("mb", "mb+sn")
    corruption_levels: tuple[int, ...] = (1, 3, 5)
    max_corrupt_fraction: float = 0.5  # the paper: 0..8 of 16 drones per training sample
    variants: str = "auto"             # auto (stored if present, else computed: equal pixels) | stored | on_the_fly
    fractions: tuple[float, float, float] = (0.75, 0.15, 0.10)
    block: int = 50                    # frames per split block (see swarmgen.data.splits)
    gap: int = 2
    workers: int = 0                   # DataLoader worker processes
    split_by: str = "frames"           # frames: within-scene frame blocks of every run (train/val/test);
                                       # runs: scene-held-out (swarmgen.train.loop.build_datasets): the
                                       # test split is whole unseen runs, train/val are frame blocks of the others
    test_runs: int = 1                 # split_by=runs: how many runs are held out for the test split
    comm: CommConfig = field(default_factory=CommConfig)  # pose error / latency / loss (all splits)
    classes: str = "coarse"            # coarse: the paper's 5 classes; fine: the 17 of segmentation_fine
                                       # (needs datasets rendered with --modalities segmentation_fine)

    def __post_init__(self):
        require(self.classes in ("coarse", "fine"), f"data.classes: 'coarse' or 'fine', got {self.classes!r}")
        require(self.threshold is None or self.threshold > 0,
                f"data.threshold: must be > 0 metres or null (complete graph), got {self.threshold}")
        require(self.graph in GRAPHS, f"data.graph: must be radius or overlap, got {self.graph!r}")
        require(not isinstance(self.overlap_threshold, bool) and isinstance(self.overlap_threshold, (int, float))
                and 0.0 <= self.overlap_threshold <= 1.0,
                f"data.overlap_threshold: must be a fraction of a view in [0, 1], got {self.overlap_threshold!r}")
        require(isinstance(self.edge_overlap, bool), f"data.edge_overlap: must be true or false, got {self.edge_overlap!r}")
        require(not isinstance(self.eval_cap_m, bool) and isinstance(self.eval_cap_m, (int, float))
                and 0 < self.eval_cap_m < float("inf"),
                f"data.eval_cap_m: must be a finite number of metres > 0, got {self.eval_cap_m!r}")
        require(self.pose_scale is None or (self.pose_scale > 0 and self.pose_scale != float("inf")),
                f"data.pose_scale: must be > 0 metres (finite) or null (the threshold), got {self.pose_scale}")
        if self.size is not None:
            require(all(s >= 32 and s % 32 == 0 for s in self.size),
                    f"data.size: H and W must be multiples of 32 (MobileNetV2 strides), got {list(self.size)}")
        require(self.depth_cap is None or self.depth_cap > 0, f"data.depth_cap: must be > 0, got {self.depth_cap}")
        require(len(self.corruption_types) >= 1, "data.corruption_types: give at least one corruption name")
        require(all(1 <= lv <= 5 for lv in self.corruption_levels) and self.corruption_levels,
                f"data.corruption_levels: intensities must be in 1..5, got {list(self.corruption_levels)}")
        require(0.0 <= self.max_corrupt_fraction <= 1.0,
                f"data.max_corrupt_fraction: must be in [0, 1], got {self.max_corrupt_fraction}")
        require(self.variants in ("auto", "stored", "on_the_fly"),
                f"data.variants: must be auto, stored or on_the_fly, got {self.variants!r}")
        require(abs(sum(self.fractions) - 1.0) < 1e-6 and min(self.fractions) >= 0,
                f"data.fractions: train/val/test fractions must be >= 0 and sum to 1, got {list(self.fractions)}")
        require(self.block >= 1 and self.gap >= 0, "data.block must be >= 1 and data.gap >= 0")
        require(self.workers >= 0, f"data.workers: must be >= 0, got {self.workers}")
        require(self.split_by in SPLIT_BY, f"data.split_by: must be frames or runs, got {self.split_by!r}")
        require(self.test_runs >= 1, f"data.test_runs: must be >= 1, got {self.test_runs}")


@dataclass(frozen=True)
class TrainConfig:
    """One training run: the paper's protocol by default (Adam 1e-3, wd 1e-5, batch 4,
    30 epochs, L1 depth + cross-entropy, corruption-robust training, clean validation)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    epochs: int = 30
    batch_size: int = 4
    lr: float = 1e-3
    weight_decay: float = 1e-5
    depth_weight: float = 1.0          # L1 (metres) on valid depth pixels
    seg_weight: float = 1.0            # cross-entropy on classes (no x1000 hack)
    seed: int = 0
    device: str = "cpu"                # cpu | cuda | cuda:N
    amp: bool = False                  # mixed precision (fp16 on CUDA with a grad scaler, bf16 on CPU)
    max_steps_per_epoch: int | None = None  # cap (quick runs); null = the whole split
    max_val_batches: int | None = None
    select: str = "val_loss"           # best checkpoint by: val_loss | miou | abs_rel
    timing: bool = False               # CUDA-synchronise every step and around the fusion module, so the
                                       # compute / fusion figures are wall time (slower); off: launch time on CUDA

    def __post_init__(self):
        require(self.epochs >= 1, f"epochs: must be >= 1, got {self.epochs}")
        require(self.batch_size >= 1, f"batch_size: must be >= 1, got {self.batch_size}")
        require(self.lr > 0, f"lr: must be > 0, got {self.lr}")
        require(self.weight_decay >= 0, f"weight_decay: must be >= 0, got {self.weight_decay}")
        require(self.depth_weight >= 0 and self.seg_weight >= 0 and self.depth_weight + self.seg_weight > 0,
                "depth_weight and seg_weight: must be >= 0 and not both 0")
        require(self.seed >= 0, f"seed: must be >= 0, got {self.seed}")
        require(self.device == "cpu" or self.device == "cuda" or self.device.startswith("cuda:"),
                f"device: must be cpu, cuda or cuda:N, got {self.device!r}")
        require(self.max_steps_per_epoch is None or self.max_steps_per_epoch >= 1,
                "max_steps_per_epoch: must be >= 1 or null")
        require(self.max_val_batches is None or self.max_val_batches >= 1, "max_val_batches: must be >= 1 or null")
        require(self.select in ("val_loss", "miou", "abs_rel"),
                f"select: must be val_loss, miou or abs_rel, got {self.select!r}")


#: ``swarmgen eval --sweep`` axes: each replaces fields of the run's data.comm (one axis at a time)
SWEEP_AXES = {
    "pose_noise": "metres and degrees: xyz_std = v m and rpy_std = v deg",
    "drop": "probability a directed message is lost, in [0, 1]",
    "latency": "frames of delay of every message, an integer >= 0",
    "shuffle": "0 or 1: 1 replaces every sent pose by another drone's of the frame (no drone keeps its own)",
}


def parse_sweep(text: str) -> tuple[str, tuple[float, ...]]:
    """``AXIS=V,V,...`` -> (axis, values); ConfigError (one line) naming what is wrong."""
    import math

    axis, sep, rest = str(text).partition("=")
    axis = axis.strip()
    if not sep or axis not in SWEEP_AXES:
        raise ConfigError(f"--sweep {text!r}: expected AXIS=V,V,... with AXIS one of {', '.join(SWEEP_AXES)}, "
                          "e.g. --sweep drop=0,0.25,0.5")
    values = []
    for part in rest.split(","):
        try:
            v = float(part)
        except ValueError:
            raise ConfigError(f"--sweep {text!r}: {part.strip()!r} is not a number; give comma-separated "
                              f"values ({SWEEP_AXES[axis]})") from None
        if not math.isfinite(v) or v < 0:
            raise ConfigError(f"--sweep {text!r}: {part.strip()} must be finite and >= 0 ({SWEEP_AXES[axis]})")
        if axis == "drop" and v > 1:
            raise ConfigError(f"--sweep {text!r}: {part.strip()} is not a probability in [0, 1]")
        if axis == "latency" and v != int(v):
            raise ConfigError(f"--sweep {text!r}: {part.strip()} is not a whole number of frames")
        if axis == "shuffle" and v not in (0, 1):
            raise ConfigError(f"--sweep {text!r}: {part.strip()} is not 0 or 1 (1 = shuffled poses)")
        values.append(int(v) if axis in ("latency", "shuffle") else v)
    if len(set(values)) != len(values):
        raise ConfigError(f"--sweep {text!r}: a value is repeated; give each once")
    return axis, tuple(values)


def sweep_comm(base: CommConfig, axis: str, value: float) -> CommConfig:
    """``base`` with the sweep ``axis`` set to ``value`` (pose_noise sets xyz_std and rpy_std,
    shuffle 0 / 1 sets shuffle_poses)."""
    import dataclasses

    if axis == "pose_noise":
        return dataclasses.replace(base, xyz_std=float(value), rpy_std=float(value))
    if axis == "drop":
        return dataclasses.replace(base, drop=float(value))
    if axis == "latency":
        return dataclasses.replace(base, latency=int(value), latency_ms=None)
    if axis == "shuffle":
        if value not in (0, 1):
            raise ValueError(f"sweep axis shuffle takes 0 or 1, got {value!r}")
        return dataclasses.replace(base, shuffle_poses=bool(value))
    raise ValueError(f"unknown sweep axis {axis!r}")
