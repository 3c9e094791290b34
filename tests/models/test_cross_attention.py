"""The dense cross-attention equals PyG's TransformerConv, handles drones without senders, has no loops."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch_geometric.nn import TransformerConv

from swarmgen.models import cross_attention
from swarmgen.models.cross_attention import CrossAttentionFusion, DenseCrossAttention
from tests.models._graphs import batch_graphs, complete, sparse_with_isolated


def pair(in_dim=12, channels=5, heads=3, seed=0):
    torch.manual_seed(seed)
    ours = DenseCrossAttention(in_dim, channels, heads, edge_dim=10).eval()
    ref = TransformerConv(in_dim, channels, heads, concat=True, edge_dim=10, root_weight=True).eval()
    ref.load_state_dict(ours.state_dict(), strict=True)   # same parameter names, both ways
    return ours, ref


GRAPHS = {
    "complete": [(5, complete(5))],
    "sparse": [sparse_with_isolated()],
    "batched": [(4, complete(4)), sparse_with_isolated(), (1, torch.zeros(2, 0, dtype=torch.long))],
}


@pytest.mark.parametrize("kind", GRAPHS)
def test_layer_equals_transformer_conv_values_and_gradients(kind):
    ei, batch = batch_graphs(GRAPHS[kind])
    g = torch.Generator().manual_seed(5)
    x = torch.randn(len(batch), 12, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    ours, ref = pair()
    xa, xb = x.clone().requires_grad_(), x.clone().requires_grad_()
    ya, yb = ours(xa, ei, ea, batch), ref(xb, ei, ea)
    torch.testing.assert_close(ya, yb, rtol=1e-5, atol=1e-5)
    w = torch.randn(ya.shape, generator=g)
    (ya * w).sum().backward()
    (yb * w).sum().backward()
    torch.testing.assert_close(xa.grad, xb.grad, rtol=1e-5, atol=1e-5)
    for (name, p), q in zip(ours.named_parameters(), ref.parameters()):
        torch.testing.assert_close(p.grad, q.grad, rtol=1e-4, atol=1e-5, msg=name)


def test_drone_without_senders_gets_only_its_skip_path_and_finite_gradients():
    n, ei = sparse_with_isolated()            # drone 4 receives nothing
    x = torch.randn(n, 12, requires_grad=True)
    ea = torch.randn(ei.shape[1], 10)
    ours, _ = pair()
    y = ours(x, ei, ea, torch.zeros(n, dtype=torch.long))
    torch.testing.assert_close(y[4], ours.lin_skip(x[4]), rtol=0, atol=1e-6)
    y.sum().backward()
    assert torch.isfinite(x.grad).all()
    assert all(torch.isfinite(p.grad).all() for p in ours.parameters())


class TwoTransformerConvs(nn.Module):
    """The ``ca`` fusion's layout written with PyG layers, as an independent reference."""

    def __init__(self, in_dim, hidden, out_dim, heads):
        super().__init__()
        self.layer1 = TransformerConv(in_dim, hidden // heads, heads, concat=True, edge_dim=10)
        self.layer2 = TransformerConv(hidden, out_dim, 1, concat=True, edge_dim=10)

    def forward(self, x, ei, ea):
        return self.layer2(nn.functional.elu(self.layer1(x, ei, ea)), ei, ea)


@pytest.mark.parametrize("kind", GRAPHS)
def test_fusion_equals_stacked_transformer_convs(kind):
    ei, batch = batch_graphs(GRAPHS[kind])
    x = torch.randn(len(batch), 16)
    ea = torch.randn(ei.shape[1], 10)
    torch.manual_seed(1)
    ours = CrossAttentionFusion(16, 32, 8, heads=4).eval()
    ref = TwoTransformerConvs(16, 32, 8, 4).eval()
    ref.load_state_dict(ours.state_dict(), strict=True)
    torch.testing.assert_close(ours(x, ei, ea, batch), ref(x, ei, ea), rtol=1e-5, atol=1e-5)


def test_one_batched_call_whatever_the_number_of_frames_and_drones(monkeypatch):
    """Same number of einsum calls for 1 frame of 3 drones and 3 frames of up to 7: no per-drone loop;
    and the batched result equals the per-frame results."""
    calls = []
    real = torch.einsum

    def counting(*args, **kwargs):
        calls.append(args[0])
        return real(*args, **kwargs)

    torch.manual_seed(2)
    f = CrossAttentionFusion(16, 32, 8, heads=4).eval()
    counts = {}
    for frames in ([3], [7, 2, 5], [1, 6]):
        graphs = [(n, complete(n)) for n in frames]
        ei, batch = batch_graphs(graphs)
        x = torch.randn(len(batch), 16)
        ea = torch.randn(ei.shape[1], 10)
        monkeypatch.setattr(cross_attention.torch, "einsum", counting)
        calls.clear()
        with torch.no_grad():
            together = f(x, ei, ea, batch)
        counts[tuple(frames)] = len(calls)
        monkeypatch.setattr(cross_attention.torch, "einsum", real)
        with torch.no_grad():
            parts = [f(x[batch == b], graphs[b][1], ea[batch[ei[1]] == b], torch.zeros(n, dtype=torch.long))
                     for b, n in enumerate(frames)]
        torch.testing.assert_close(together, torch.cat(parts), rtol=1e-5, atol=1e-6)
    assert len(set(counts.values())) == 1 and counts[(3,)] > 0, counts
