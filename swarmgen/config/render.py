"""Render-job configuration: backend, GL platform, shadows, sharding."""

from __future__ import annotations

from dataclasses import dataclass

from .base import require

BACKENDS = ("mujoco", "pyrender")
GL_PLATFORMS = ("auto", "egl", "osmesa")
SHADOW_MODES = ("baked", "map", "off")


@dataclass(frozen=True)
class RenderConfig:
    """How views are produced and stored.  Nothing here changes the geometry; only
    ``backend`` and ``shadows`` change RGB pixels (recorded in every shard)."""

    backend: str = "mujoco"
    gl: str = "auto"
    shadows: str = "baked"
    frames_per_shard: int = 50
    compression: str = "blosc"
    msaa: int = 0

    def __post_init__(self):
        require(self.backend in BACKENDS, f"backend: unknown {self.backend!r}; valid: {', '.join(BACKENDS)}")
        require(self.gl in GL_PLATFORMS, f"gl: unknown {self.gl!r}; valid: {', '.join(GL_PLATFORMS)}")
        require(self.shadows in SHADOW_MODES, f"shadows: unknown {self.shadows!r}; valid: {', '.join(SHADOW_MODES)}")
        require(self.frames_per_shard >= 1, f"frames_per_shard: must be >= 1, got {self.frames_per_shard}")
        require(self.msaa in (0, 2, 4, 8), f"msaa: samples per pixel for RGB anti-aliasing must be 0, 2, 4 or 8, got {self.msaa}")
        require(self.compression in ("none", "lzf", "gzip", "blosc"),
                f"compression: unknown {self.compression!r}; valid: none, lzf, gzip, blosc")
