"""Leak-free train/val/test splits of a flight's frames.

Neighbouring frames are nearly identical, so frames are split in contiguous blocks;
``gap`` frames are dropped on each side of a boundary between blocks of different
splits, so no frame and none of its immediate neighbours is in two splits.
"""

from __future__ import annotations

import numpy as np

SPLITS = ("train", "val", "test")


def block_splits(n_frames: int, fractions=(0.75, 0.15, 0.10), block: int = 50, gap: int = 2,
                 seed: int = 0) -> dict[str, np.ndarray]:
    """Frame indices of each split.

    The frames are cut into blocks of ``block`` frames; blocks are assigned to splits
    in a seeded order so each split gets its fraction of blocks (largest remainder),
    then ``gap`` frames are removed on both sides of every boundary between blocks of
    different splits.  Deterministic for equal arguments.
    """
    if not np.isclose(sum(fractions), 1.0) or min(fractions) < 0:
        raise ValueError(f"split fractions must be >= 0 and sum to 1, got {fractions}")
    n_blocks = -(-n_frames // block)
    want = np.asarray(fractions) * n_blocks
    count = np.floor(want).astype(int)
    for k in np.argsort(-(want - count), kind="stable")[: n_blocks - count.sum()]:
        count[k] += 1
    labels = np.repeat(np.arange(len(fractions)), count)
    labels = np.random.default_rng(np.random.SeedSequence(seed)).permutation(labels)
    frame_label = np.repeat(labels, block)[:n_frames]
    keep = np.ones(n_frames, bool)
    boundaries = np.flatnonzero(frame_label[1:] != frame_label[:-1]) + 1
    for b in boundaries:
        keep[max(0, b - gap): b + gap] = False
    return {name: np.flatnonzero(keep & (frame_label == k)) for k, name in enumerate(SPLITS[:len(fractions)])}
