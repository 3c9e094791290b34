"""Registry of image corruptions and the seeding rule.

A corruption is a function ``fn(image, severity, rng) -> (corrupted, params)``:

- ``image``: (H, W, 3) uint8 RGB; ``severity``: 1..5 (ImageNet-C levels);
- ``rng``: the ``numpy.random.Generator`` of this one view (see :func:`view_rng`);
- returns (H, W, 3) uint8 (rounded, clipped) and a dict of the parameters actually
  drawn (float values, e.g. ``{"angle": 12.5}``), stored next to the images.

Rounding: every corruption rounds its float result to the nearest integer
(:func:`to_uint8`, or OpenCV's ``convertScaleAbs``, which rounds the same way), where
``imagecorruptions.corrupt`` truncates with ``np.uint8``; at equal float results ours
are therefore 0 or 1 higher, half a grey level on average (the reference's
truncation darkens every image by that much).

Registered names are what ``swarmgen corrupt --types`` accepts; composite names
(``mb+sn``) apply their parts in order with one generator.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..config import ConfigError

SEVERITIES = (1, 2, 3, 4, 5)
CorruptFn = Callable[[np.ndarray, int, np.random.Generator], tuple[np.ndarray, dict]]


@dataclass(frozen=True)
class Corruption:
    name: str
    help: str
    fn: CorruptFn
    params: tuple[str, ...] = ()  # names of the parameters ``fn`` returns
    needs_context: bool = False  # fn takes a 4th argument: dict(depth=, K=, poses_at=)


REGISTRY: dict[str, Corruption] = {}


def register(name: str, help: str, params: tuple[str, ...] = (), needs_context: bool = False):
    """Decorator adding ``fn`` to the registry under ``name``."""
    def deco(fn: CorruptFn) -> CorruptFn:
        if name in REGISTRY:
            raise ValueError(f"corruption {name!r} registered twice")
        REGISTRY[name] = Corruption(name, help, fn, params, needs_context)
        return fn
    return deco


def _load_all() -> None:
    from . import blur, noise, blur_defocus, photometric, weather, compression, ego_motion, blackout  # noqa: F401, I001


FIRST = ("mb", "sn", "mb+sn")  # the paper's corruptions lead every listing


def names() -> list[str]:
    """All registered corruption names: the paper's first, then alphabetical."""
    _load_all()
    return [n for n in FIRST if n in REGISTRY] + sorted(n for n in REGISTRY if n not in FIRST)


def get(name: str) -> Corruption:
    """The corruption ``name``; a one-line error listing the valid names otherwise."""
    _load_all()
    if name not in REGISTRY:
        raise ConfigError(f"unknown corruption {name!r}; valid: {', '.join(names())}")
    return REGISTRY[name]


def check_severity(severity: int) -> int:
    if isinstance(severity, bool) or not isinstance(severity, (int, np.integer)) or severity not in SEVERITIES:
        raise ConfigError(f"intensity {severity!r} out of range; use 1..5")
    return int(severity)


def view_rng(seed: int, frame: int, drone: int, name: str, severity: int) -> np.random.Generator:
    """The generator of one corrupted view: a pure function of
    (dataset seed, frame, drone, corruption name, severity)."""
    key = (zlib.crc32(b"corrupt"), zlib.crc32(name.encode()), int(severity), int(frame), int(drone))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=key)))


def apply(name: str, image: np.ndarray, severity: int, rng: np.random.Generator,
          context: dict | None = None) -> tuple[np.ndarray, dict]:
    """Corrupt one (H, W, 3) uint8 image with corruption ``name`` at ``severity``.

    ``context`` (depth, intrinsics, poses) is passed to corruptions that need it."""
    c = get(name)
    check_severity(severity)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}")
    if c.needs_context:
        return c.fn(image, int(severity), rng, context)
    return c.fn(image, int(severity), rng)


def corrupt_view(image: np.ndarray, name: str, severity: int, seed: int, frame: int,
                 drone: int, context: dict | None = None) -> tuple[np.ndarray, dict]:
    """Corrupt the view (frame, drone) of the dataset with ``seed``: the same call
    always returns the same bytes, so stored and on-the-fly variants are equal."""
    return apply(name, image, severity, view_rng(seed, frame, drone, name, severity), context)


def to_uint8(x: np.ndarray) -> np.ndarray:
    """Round and clip float pixel values (0..255 scale) to uint8."""
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)
