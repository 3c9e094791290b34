"""Every registered fusion on hand-made graphs: isolation, pose use, no cross-talk between frames."""

from __future__ import annotations

import pytest
import torch

from swarmgen.models import FUSIONS, IDENTITY_EDGE, fusion_class, fusion_names
from tests.models._graphs import batch_graphs, complete, sparse_with_isolated

IN, HIDDEN, OUT = 16, 32, 8
POSE_AWARE = {"gat", "gatv2", "ca"}


def make(name: str, seed: int = 0):
    torch.manual_seed(seed)
    return fusion_class(name)(IN, HIDDEN, OUT, heads=4, dropout=0.1, edge_dim=10).eval()


def test_registry_order_and_errors():
    assert fusion_names() == ("gat", "ca", "none", "gatv2", "gcn", "sage", "sweep")
    assert tuple(FUSIONS) == fusion_names()
    with pytest.raises(ValueError, match="unknown fusion 'gta': choose one of gat, ca, none, gatv2, gcn, sage, sweep"):
        fusion_class("gta")


@pytest.mark.parametrize("name", fusion_names())
def test_isolated_drone_ignores_the_others(name):
    n, ei = sparse_with_isolated()
    g = torch.Generator().manual_seed(1)
    x = torch.randn(n, IN, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    f = make(name)
    with torch.no_grad():
        out = f(x, ei, ea, torch.zeros(n, dtype=torch.long))
        x2 = x.clone()
        x2[:4] = torch.randn(4, IN, generator=g)
        out2 = f(x2, ei, torch.randn_like(ea), torch.zeros(n, dtype=torch.long))
        alone = f(x[4:], torch.zeros(2, 0, dtype=torch.long), torch.zeros(0, 10), torch.zeros(1, dtype=torch.long))
    assert out.shape == (n, OUT) and torch.isfinite(out).all()
    torch.testing.assert_close(out2[4], out[4], rtol=0, atol=1e-6)
    torch.testing.assert_close(out[4], alone[0], rtol=1e-5, atol=1e-6)   # same as a swarm of one
    assert (out2[:4] - out[:4]).abs().max() > 1e-3                       # the perturbation did reach the others


@pytest.mark.parametrize("name", fusion_names())
def test_pose_is_used_exactly_by_the_pose_aware_fusions(name):
    n = 4
    ei = complete(n)
    g = torch.Generator().manual_seed(2)
    x = torch.randn(n, IN, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    f = make(name)
    with torch.no_grad():
        a = f(x, ei, ea, torch.zeros(n, dtype=torch.long))
        b = f(x, ei, ea + torch.randn(ea.shape, generator=g), torch.zeros(n, dtype=torch.long))
    if name in POSE_AWARE:
        assert (a - b).abs().amax(dim=1).min() > 1e-4    # every receiving drone sees the new poses
    else:                                                # gcn, sage, none are pose-blind by construction
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("name", fusion_names())
def test_batch_of_frames_equals_frames_run_separately(name):
    g = torch.Generator().manual_seed(3)
    graphs = [(4, complete(4)), sparse_with_isolated(), (3, torch.tensor([[0, 2], [1, 1]]))]
    ei, batch = batch_graphs(graphs)
    x = torch.randn(len(batch), IN, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    f = make(name)
    with torch.no_grad():
        together = f(x, ei, ea, batch)
        parts, node0, edge0 = [], 0, 0
        for n, gi in graphs:
            e = gi.shape[1]
            parts.append(f(x[node0:node0 + n], gi, ea[edge0:edge0 + e], torch.zeros(n, dtype=torch.long)))
            node0, edge0 = node0 + n, edge0 + e
    torch.testing.assert_close(together, torch.cat(parts), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ["gat", "gatv2"])
def test_graph_attention_replaces_input_self_loops_by_identity_pose_loops(name):
    n, ei = sparse_with_isolated()
    g = torch.Generator().manual_seed(4)
    x = torch.randn(n, IN, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    loops = torch.arange(n).repeat(2, 1)
    f = make(name)
    batch = torch.zeros(n, dtype=torch.long)
    with torch.no_grad():
        plain = f(x, ei, ea, batch)
        junk = f(x, torch.cat([ei, loops], 1), torch.cat([ea, torch.randn(n, 10, generator=g)]), batch)
        # the first layer by hand: GATConv on the graph with explicit identity-pose self-loops
        ident = torch.tensor(IDENTITY_EDGE).repeat(n, 1)
        ref1 = f.conv1(x, torch.cat([ei, loops], 1), torch.cat([ea, ident]))
        ours1 = f.conv1(x, *f.loops(ei, ea, n))
    torch.testing.assert_close(junk, plain, rtol=1e-5, atol=1e-6)
    # same edges in another order: the sums match to rounding
    torch.testing.assert_close(ours1, ref1, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ["gat", "gatv2", "ca"])
def test_attention_dropout_is_active_only_in_training(name):
    n = 6
    ei = complete(n)
    x = torch.randn(n, IN)
    ea = torch.randn(ei.shape[1], 10)
    f = make(name)
    batch = torch.zeros(n, dtype=torch.long)
    f.train()
    torch.manual_seed(0)
    a = f(x, ei, ea, batch)
    b = f(x, ei, ea, batch)
    f.eval()
    assert not torch.allclose(a, b)
    torch.testing.assert_close(f(x, ei, ea, batch), f(x, ei, ea, batch), rtol=0, atol=0)
