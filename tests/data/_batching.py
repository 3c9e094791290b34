"""Shared assertion: a PyG batch is the block-diagonal union of its samples."""

from __future__ import annotations

import numpy as np
import torch

from swarmgen.data import attention_mask, dense_mask


def assert_block_diagonal(batch, samples, n: int, keys=("edge_attr",)) -> None:
    """Edges of sample b are offset by b*n, per-sample tensors are concatenated in order,
    and the dense attention mask of each sample equals its own dense mask."""
    np.testing.assert_array_equal(batch.frame.numpy(), [int(s.frame) for s in samples])
    want = torch.cat([s.edge_index + b * n for b, s in enumerate(samples)], 1)
    torch.testing.assert_close(batch.edge_index, want)
    for k in keys:
        torch.testing.assert_close(batch[k], torch.cat([s[k] for s in samples]))
    mask = attention_mask(batch)
    assert mask.shape == (len(samples), n, n) and mask.dtype == torch.bool
    for b, s in enumerate(samples):
        np.testing.assert_array_equal(mask[b].numpy(), dense_mask(s.edge_index.numpy(), n), err_msg=str(b))
