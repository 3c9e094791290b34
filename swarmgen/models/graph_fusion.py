"""Message-passing fusions from PyTorch Geometric: ``gat`` (the paper's), ``gatv2``, ``gcn``, ``sage``,
and ``none`` (no communication, the lower bound).

All share one layout so that they differ only in how a drone weighs its neighbours:
two layers, ``in_dim -> hidden -> out_dim`` with ELU between them; the attention
fusions use ``heads`` heads of ``hidden // heads`` channels concatenated in the first
layer and one head in the second (the published model's 8-heads-then-1 layout, at the
paper's hidden width of 128).

Shapes (every fusion)::

    x          (N, in_dim)   node vector of each drone (N = drones of all frames in the batch)
    edge_index (2, E) int64  column (j, i) = message from drone j to drone i
    edge_attr  (E, 10)       pose of j in i's camera frame (see ``swarmgen.models.pose``)
    batch      (N,) int64    frame of each drone; graphs are block-diagonal, so no fusion
                             here mixes frames (none of them reads ``batch`` except ``ca``)
    x_sent     (N, in_dim) or None: what each drone *sent* (its node vector from the view
                             it broadcast, ``rgb_comm`` under latency).  Given, a receiver's
                             neighbours contribute their sent vectors and its own features
                             stay its own (bipartite message passing, x_src = sent,
                             x_dst = own; the self-loop uses the own features).  Layer 2's
                             sources are the senders' first-layer states computed from their
                             sent vectors.  None (and no compression) = the plain graph path,
                             bit-identical to the fusion without this argument.
    returns    (N, out_dim)

Each layer is one communication round; what is sent and how it is counted and
compressed is in ``swarmgen.models.messages``.  Two rounds relay information: with a
symmetric graph a drone's output depends on its own sent vector through its
neighbours' first-layer states (an echo), never directly.
"""

from __future__ import annotations

import torch
from torch import nn

from .messages import Messaging
from .pose import EDGE_DIM, IDENTITY_EDGE
from .registry import register_fusion


class _IdentityLoops(nn.Module):
    """Replace the input's self-loops by one loop per drone whose edge feature is IDENTITY_EDGE.

    So attention always includes the drone itself (an isolated drone attends to itself
    only) with the pose it has relative to itself, whatever the caller's graph holds.
    """

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("identity_edge", torch.tensor(IDENTITY_EDGE), persistent=False)

    def forward(self, edge_index: torch.Tensor, edge_attr: torch.Tensor, n: int):
        from torch_geometric.utils import add_self_loops, remove_self_loops

        edge_index, edge_attr = remove_self_loops(edge_index, edge_attr)
        return add_self_loops(edge_index, edge_attr, fill_value=self.identity_edge.to(edge_attr.dtype),
                              num_nodes=n)

    def bipartite(self, edge_index: torch.Tensor, edge_attr: torch.Tensor, n: int):
        """The same edges for sources ``cat([sent, own])`` (2n rows): neighbour edges keep
        source j (its sent vector), the appended self-loops take source n + i (own)."""
        ei, ea = self(edge_index, edge_attr, n)
        loop = ei[0] == ei[1]
        return torch.stack([torch.where(loop, ei[0] + n, ei[0]), ei[1]]), ea


def _first_state(layer, act, sent, own_prev, ei_bi, ea=None):
    """act(layer((cat([sent, own_prev]), own_prev))): the first-layer state of drones whose own
    features are ``own_prev`` and whose neighbours' messages are ``sent``."""
    src = torch.cat([sent, own_prev])
    if ea is None:
        return act(layer((src, own_prev), ei_bi))
    return act(layer((src, own_prev), ei_bi, ea))


class _AttentionFusion(Messaging, nn.Module):
    """Two PyG attention layers with identity self-loops and a residual linear path each."""

    conv_name = ""

    def __init__(self, in_dim: int, hidden: int, out_dim: int, *, heads: int = 8, dropout: float = 0.1,
                 edge_dim: int = EDGE_DIM) -> None:
        super().__init__()
        import torch_geometric.nn as gnn

        conv = getattr(gnn, self.conv_name)
        self.loops = _IdentityLoops()
        self.conv1 = conv(in_dim, hidden // heads, heads=heads, concat=True, dropout=dropout,
                          edge_dim=edge_dim, add_self_loops=False, residual=True)
        self.conv2 = conv(hidden, out_dim, heads=1, concat=False, dropout=dropout,
                          edge_dim=edge_dim, add_self_loops=False, residual=True)
        self.act = nn.ELU()

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor,
                batch: torch.Tensor | None = None, x_sent: torch.Tensor | None = None) -> torch.Tensor:
        log, n = self.log, x.shape[0]
        log.clear()
        if x_sent is None and self.compression == "none":
            edge_index, edge_attr = self.loops(edge_index, edge_attr, n)
            log.note(x)
            x = self.act(self.conv1(x, edge_index, edge_attr))
            log.note(x)
            return self.conv2(x, edge_index, edge_attr)
        s = x if x_sent is None else x_sent
        ei, ea = self.loops.bipartite(edge_index, edge_attr, n)
        s1 = log.send(s, self.compression)
        h_own = _first_state(self.conv1, self.act, s1, x, ei, ea)
        h_sent = h_own if x_sent is None else _first_state(self.conv1, self.act, s1, s, ei, ea)
        h2 = log.send(h_sent, self.compression)
        return self.conv2((torch.cat([h2, h_own]), h_own), ei, ea)


@register_fusion("gat", rank=0)
class GATFusion(_AttentionFusion):
    r"""Graph attention (Velickovic et al. 2018) with the relative pose in the attention: PyG ``GATConv``.

    Each layer, per head (weights :math:`\Theta`, :math:`\Theta_e`, attention vectors
    :math:`a_s, a_t, a_e`)::

        e_ij     = LeakyReLU_0.2( a_s . Theta x_j  +  a_t . Theta x_i  +  a_e . Theta_e p_ij )
        alpha_ij = exp(e_ij) / sum_{k in N(i) u {i}} exp(e_ik)          (softmax over i's senders)
        x'_i     = sum_{j in N(i) u {i}} alpha_ij Theta x_j  +  W_res x_i  +  b

    where :math:`p_{ij}` is the pose of j in i's frame (10 floats) and the self term uses
    :math:`p_{ii}` = IDENTITY_EDGE; dropout (0.1) acts on alpha while training.  Layer 1:
    ``heads`` heads x ``hidden // heads`` channels, concatenated (N, hidden), ELU;
    layer 2: one head, (N, out_dim).  The drone keeps its own features twice over: the
    self-loop in the softmax and the residual path ``W_res x_i`` (the published code's
    bug, overwriting a node with its last edge's message, cannot happen: messages are
    summed with softmax weights by PyG).
    """

    conv_name = "GATConv"


@register_fusion("gatv2", rank=3)
class GATv2Fusion(_AttentionFusion):
    r"""GATv2 (Brody et al. 2022), the "dynamic" attention: PyG ``GATv2Conv`` with the pose as edge feature.

    Per head::

        e_ij     = a . LeakyReLU_0.2( Theta_s x_j + Theta_t x_i + Theta_e p_ij )
        alpha_ij = softmax over j in N(i) u {i} of e_ij
        x'_i     = sum_j alpha_ij Theta_s x_j  +  W_res x_i  +  b

    Same layout, identity self-loops and residual path as ``gat``.
    """

    conv_name = "GATv2Conv"


@register_fusion("gcn", rank=4)
class GCNFusion(Messaging, nn.Module):
    r"""Graph convolution (Kipf & Welling 2017), PyG ``GCNConv``: fixed degree-normalised averaging.

    ``x'_i = sum_{j in N(i) u {i}} Theta x_j / sqrt(d_i d_j) + b`` (d = degree with the
    self-loop).  POSE-BLIND: PyG's GCNConv takes no edge features (only scalar edge
    weights), so ``edge_attr`` is ignored; the drone's own features enter through the
    self-loop GCNConv adds.  Two layers (in_dim -> hidden -> out_dim), ELU between.
    A message carries no pose but the sender's degree (one float32, ``extra_bytes``).
    """

    sends_pose = False
    extra_bytes = 4

    def __init__(self, in_dim: int, hidden: int, out_dim: int, **_: object) -> None:
        super().__init__()
        from torch_geometric.nn import GCNConv

        self.conv1 = GCNConv(in_dim, hidden)
        self.conv2 = GCNConv(hidden, out_dim)
        self.act = nn.ELU()

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor | None = None,
                batch: torch.Tensor | None = None, x_sent: torch.Tensor | None = None) -> torch.Tensor:
        log, n = self.log, x.shape[0]
        log.clear()
        if x_sent is None and self.compression == "none":
            log.note(x)
            h = self.act(self.conv1(x, edge_index))
            log.note(h)
            return self.conv2(h, edge_index)
        from torch_geometric.nn.conv.gcn_conv import gcn_norm

        ei, w = gcn_norm(edge_index, None, n, add_self_loops=True)   # degrees of the real graph
        loop = ei[0] == ei[1]
        ei = torch.stack([torch.where(loop, ei[0] + n, ei[0]), ei[1]])

        def layer(conv, sent, own):  # GCNConv's formula with sources cat([sent, own])
            src = conv.lin(torch.cat([sent, own]))
            out = conv.propagate(ei, x=(src, src[n:]), edge_weight=w.to(src.dtype), size=(2 * n, n))
            return out + conv.bias if conv.bias is not None else out

        s = x if x_sent is None else x_sent
        s1 = log.send(s, self.compression)
        h_own = self.act(layer(self.conv1, s1, x))
        h_sent = h_own if x_sent is None else self.act(layer(self.conv1, s1, s))
        return layer(self.conv2, log.send(h_sent, self.compression), h_own)


@register_fusion("sage", rank=5)
class SAGEFusion(Messaging, nn.Module):
    r"""GraphSAGE (Hamilton et al. 2017), PyG ``SAGEConv`` with mean aggregation.

    ``x'_i = W_root x_i + W_nbr mean_{j in N(i)} x_j`` (an isolated drone gets
    ``W_root x_i``).  POSE-BLIND: SAGEConv takes no edge features, ``edge_attr`` is
    ignored; input self-loops are dropped (the root weight already carries the drone's
    own features).  Two layers (in_dim -> hidden -> out_dim), ELU between.  A message
    carries no pose.
    """

    sends_pose = False

    def __init__(self, in_dim: int, hidden: int, out_dim: int, **_: object) -> None:
        super().__init__()
        from torch_geometric.nn import SAGEConv

        self.conv1 = SAGEConv(in_dim, hidden, aggr="mean")
        self.conv2 = SAGEConv(hidden, out_dim, aggr="mean")
        self.act = nn.ELU()

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor | None = None,
                batch: torch.Tensor | None = None, x_sent: torch.Tensor | None = None) -> torch.Tensor:
        from torch_geometric.utils import remove_self_loops

        log = self.log
        log.clear()
        edge_index, _ = remove_self_loops(edge_index)
        if x_sent is None and self.compression == "none":
            log.note(x)
            h = self.act(self.conv1(x, edge_index))
            log.note(h)
            return self.conv2(h, edge_index)
        s = x if x_sent is None else x_sent
        s1 = log.send(s, self.compression)
        h_own = self.act(self.conv1((s1, x), edge_index))
        h_sent = h_own if x_sent is None else self.act(self.conv1((s1, s), edge_index))
        return self.conv2((log.send(h_sent, self.compression), h_own), edge_index)


@register_fusion("none", rank=2)
class NoFusion(Messaging, nn.Module):
    """No communication (the lower bound): the same two-layer width, applied to each drone alone.

    ``x'_i = W_2 ELU(W_1 x_i + b_1) + b_2``; ``edge_index``, ``edge_attr``, ``batch`` and
    ``x_sent`` are ignored; it sends nothing (0 bytes).
    """

    communicates = False
    sends_pose = False

    def __init__(self, in_dim: int, hidden: int, out_dim: int, **_: object) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(in_dim, hidden), nn.ELU(), nn.Linear(hidden, out_dim))

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor | None = None,
                edge_attr: torch.Tensor | None = None, batch: torch.Tensor | None = None,
                x_sent: torch.Tensor | None = None) -> torch.Tensor:
        self.log.clear()
        return self.mlp(x)
