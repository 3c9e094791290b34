"""Render-job configuration: backend, GL platform, shadows, sharding."""

from __future__ import annotations

from dataclasses import dataclass, field

from .base import require
from .labels import LabelConfig

BACKENDS = ("mujoco", "pyrender")
GL_PLATFORMS = ("auto", "egl", "osmesa")
SHADOW_MODES = ("baked", "map", "off")
BASE_MODALITIES = ("rgb", "depth", "segmentation", "instance")  # always rendered and stored
# optional truths (swarmgen.pipeline.truths registers one function per name)
TRUTH_MODALITIES = ("normals", "flow", "covisibility", "segmentation_fine", "boxes", "bev")
# the shard datasets each optional truth writes (swarmgen.store.EXTRA_SCHEMA names);
# covisibility's per-pixel bits are left out for swarms of more than 64 drones
TRUTH_DATASETS = {
    "normals": ("normals",),
    "flow": ("flow_forward", "flow_backward", "flow_valid"),
    "covisibility": ("covisibility", "overlap"),
    "segmentation_fine": ("segmentation_fine",),
    "boxes": ("box2d", "box2d_projected", "visible_pixels", "silhouette_pixels", "visible_fraction", "truncation"),
    "bev": ("bev_fine", "bev_vehicle", "bev_origin"),
}


@dataclass(frozen=True)
class RenderConfig:
    """How views are produced and stored.  Nothing here changes the geometry; only
    ``backend`` and ``shadows`` change RGB pixels (recorded in every shard).

    ``modalities``: what each shard stores; rgb, depth, segmentation and instance are
    always rendered, the optional truths (:data:`TRUTH_MODALITIES`: normals, flow,
    covisibility, segmentation_fine, boxes, bev; ``all`` = every one) are computed
    beside them (docs/format.md).  ``labels``: the BEV window of the ``bev`` truth.
    ``culling``: draw per view only the parts that can appear in it (MuJoCo backend;
    the same arrays either way, docs/render_speed.md; not part of a dataset's identity)."""

    backend: str = "mujoco"
    gl: str = "auto"
    shadows: str = "baked"
    frames_per_shard: int = 50
    compression: str = "blosc"
    msaa: int = 0
    modalities: tuple[str, ...] = BASE_MODALITIES
    labels: LabelConfig = field(default_factory=LabelConfig)
    culling: bool = True

    def __post_init__(self):
        mods = tuple(self.modalities)
        if "all" in mods:
            mods = BASE_MODALITIES + TRUTH_MODALITIES
        valid = BASE_MODALITIES + TRUTH_MODALITIES
        bad = [m for m in mods if m not in valid]
        require(not bad, f"modalities: unknown {bad[0] if bad else ''!r}; valid: {', '.join(valid)} or all")
        # canonical order, base modalities always included: equal choices give equal configs
        object.__setattr__(self, "modalities", tuple(m for m in valid if m in mods or m in BASE_MODALITIES))
        require(self.backend in BACKENDS, f"backend: unknown {self.backend!r}; valid: {', '.join(BACKENDS)}")
        require(self.gl in GL_PLATFORMS, f"gl: unknown {self.gl!r}; valid: {', '.join(GL_PLATFORMS)}")
        require(self.shadows in SHADOW_MODES, f"shadows: unknown {self.shadows!r}; valid: {', '.join(SHADOW_MODES)}")
        require(self.frames_per_shard >= 1, f"frames_per_shard: must be >= 1, got {self.frames_per_shard}")
        require(self.msaa in (0, 2, 4, 8), f"msaa: samples per pixel for RGB anti-aliasing must be 0, 2, 4 or 8, got {self.msaa}")
        require(isinstance(self.culling, bool), f"culling: must be true or false, got {self.culling!r}")
        require(self.compression in ("none", "lzf", "gzip", "blosc"),
                f"compression: unknown {self.compression!r}; valid: none, lzf, gzip, blosc")
