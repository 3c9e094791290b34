"""Which drones of a sample are corrupted, and how (the paper's protocols).

An assignment is a pair of (N,) int arrays: ``kind`` (index into the policy's
``types``, -1 = clean) and ``level`` (intensity 1..5, 0 = clean).

- :class:`TrainPolicy`: every sample corrupts a uniformly drawn 0..floor(max_fraction*N)
  drones, each with a type and an intensity drawn uniformly from the given sets; a
  pure function of (seed, epoch, frame): new each epoch, equal across reruns and
  DataLoader worker counts.
- :class:`EvalPolicy`: ``none``, ``partial`` (round(fraction*N) drones, 33 % by default)
  or ``full`` (all), with a fixed seeded choice per frame (epoch-independent), so every
  model is tested on identical inputs; ``blind`` (one blind drone in 8): max(1,
  round(N/8)) drones of each frame (halves rounded up) lose their image, ``blackout`` at
  intensity 5, whatever types and levels the policy was given, so every model is tested
  on the same blind drones and must predict them from their neighbours' messages.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError

SCENARIOS = ("none", "partial", "full", "blind")
BLIND = ("blackout", 5)  # the blind scenario's corruption and intensity: the image lost


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


@dataclass(frozen=True)
class TrainPolicy:
    types: tuple[str, ...] = ("mb", "mb+sn")
    levels: tuple[int, ...] = (1, 3, 5)
    max_fraction: float = 0.5
    seed: int = 0

    def assign(self, n: int, frame: int, epoch: int, stream: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``stream`` separates datasets (SwarmDataset passes each dataset's seed)."""
        rng = _rng(self.seed, zlib.crc32(b"train"), epoch, frame, stream)
        m = int(rng.integers(0, int(np.floor(self.max_fraction * n)) + 1))
        kind = np.full(n, -1, np.int64)
        level = np.zeros(n, np.int64)
        who = rng.choice(n, m, replace=False)
        kind[who] = rng.integers(0, len(self.types), m)
        level[who] = np.asarray(self.levels)[rng.integers(0, len(self.levels), m)]
        return kind, level


@dataclass(frozen=True)
class EvalPolicy:
    scenario: str = "none"
    types: tuple[str, ...] = ("mb", "mb+sn")
    levels: tuple[int, ...] = (1, 3, 5)
    fraction: float = 1 / 3
    seed: int = 0

    def __post_init__(self):
        if self.scenario not in SCENARIOS:
            raise ConfigError(f"unknown scenario {self.scenario!r}; valid: {', '.join(SCENARIOS)}")
        if self.scenario == "blind":  # independent of the run's corruptions (module docstring)
            object.__setattr__(self, "types", (BLIND[0],))
            object.__setattr__(self, "levels", (BLIND[1],))

    @staticmethod
    def blind_count(n: int) -> int:
        """Blind drones of an ``n``-drone frame: max(1, round(n / 8)), halves rounded up."""
        return max(1, int(np.floor(n / 8 + 0.5))) if n > 0 else 0

    def assign(self, n: int, frame: int, epoch: int = 0, stream: int = 0) -> tuple[np.ndarray, np.ndarray]:
        kind = np.full(n, -1, np.int64)
        level = np.zeros(n, np.int64)
        if self.scenario == "none":
            return kind, level
        rng = _rng(self.seed, zlib.crc32(b"eval"), zlib.crc32(self.scenario.encode()), frame, stream)
        m = (n if self.scenario == "full" else self.blind_count(n) if self.scenario == "blind"
             else int(round(self.fraction * n)))
        who = np.sort(rng.choice(n, m, replace=False))
        kind[who] = rng.integers(0, len(self.types), m)
        level[who] = np.asarray(self.levels)[rng.integers(0, len(self.levels), m)]
        return kind, level
