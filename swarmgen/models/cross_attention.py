r"""The cross-attention baseline (``ca``): dense, batched multi-head attention between the drones of a frame.

Each drone (query) attends to the other drones of its frame (keys/values), masked by
the graph's adjacency: a complete graph gives classic all-to-all cross-attention, a
distance-threshold graph the paper's masked variant.  One layer is, per head h with
C channels (the formula of PyG's ``TransformerConv(in, C, heads, concat=True,
edge_dim=10, root_weight=True)``, which a test checks with copied weights)::

    q_i = W_q x_i + b_q,   k_j = W_k x_j + b_k,   v_j = W_v x_j + b_v,   p'_ij = W_e p_ij  (no bias)
    alpha_ij = softmax_{j in N(i)} ( q_i . (k_j + p'_ij) / sqrt(C) )
    x'_i     = concat_h  sum_{j in N(i)} alpha_ij (v_j + p'_ij)   +   W_skip x_i + b_skip

p_ij is the pose of j in i's frame.  A drone with no senders gets zero attention output
(not NaN) and keeps ``W_skip x_i``.  Unlike PyG's sparse gather/scatter, the frames are
padded to dense (B, M, M) tensors (``to_dense_batch`` / ``to_dense_adj``) and every
product is one batched einsum over all frames and drones: the cost is quadratic in the
swarm size whatever the graph's density, which is what ``bench/fusion.py`` measures.

Memory: ``W_e`` is linear, so ``q_i . W_e p_ij = (W_e^T q_i) . p_ij`` and
``sum_j alpha_ij W_e p_ij = W_e sum_j alpha_ij p_ij``; the pairwise tensors therefore hold
10 pose floats per pair, not heads x C channels.  Duplicate edges are summed by
``to_dense_adj``: graphs must be simple (the dataset's are).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .messages import Messaging
from .pose import EDGE_DIM
from .registry import register_fusion


def dense_graph(edge_index: torch.Tensor, edge_attr: torch.Tensor, batch: torch.Tensor | None, n: int):
    """Pad a block-diagonal batch of graphs to dense tensors.

    Returns ``(node_mask (B, M) bool, adj (B, M, M) bool, pose (B, M, M, D))`` with
    ``adj[b, i, j]`` True when drone j sends to drone i in frame b (the transpose of
    ``to_dense_adj``'s ``[b, source, target]``) and ``pose[b, i, j]`` that edge's feature.
    """
    from torch_geometric.utils import to_dense_adj, to_dense_batch

    if batch is None:
        batch = torch.zeros(n, dtype=torch.long, device=edge_index.device)
    ones = torch.ones(n, 1, device=edge_index.device)
    _, node_mask = to_dense_batch(ones, batch)
    m = node_mask.shape[1]
    adj = to_dense_adj(edge_index, batch, max_num_nodes=m).transpose(1, 2) > 0
    pose = to_dense_adj(edge_index, batch, edge_attr, max_num_nodes=m).transpose(1, 2)
    return node_mask, adj, pose


class DenseCrossAttention(nn.Module):
    """One multi-head cross-attention layer between drones (see the module docstring for the math).

    Parameters are named as in PyG's TransformerConv (``lin_query``, ``lin_key``,
    ``lin_value``, ``lin_edge``, ``lin_skip``) so state dicts transfer both ways.

    forward(x (N, in_dim), edge_index (2, E), edge_attr (E, edge_dim), batch (N,) or None,
            dense=None: the output of ``dense_graph`` when several layers share one graph,
            x_src=None: (N, in_dim) the vectors the drones sent; given, keys and values of
            j != i come from ``x_src[j]`` while queries, the skip path and a self-loop's
            key/value (if the graph has one) come from ``x`` (bipartite attention))
        -> (N, heads * channels)
    """

    def __init__(self, in_dim: int, channels: int, heads: int = 1, *, dropout: float = 0.0,
                 edge_dim: int = EDGE_DIM) -> None:
        super().__init__()
        self.heads, self.channels, self.dropout = heads, channels, dropout
        width = heads * channels
        self.lin_key = nn.Linear(in_dim, width)
        self.lin_query = nn.Linear(in_dim, width)
        self.lin_value = nn.Linear(in_dim, width)
        self.lin_edge = nn.Linear(edge_dim, width, bias=False)
        self.lin_skip = nn.Linear(in_dim, width)

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor,
                batch: torch.Tensor | None = None, dense=None, x_src: torch.Tensor | None = None) -> torch.Tensor:
        from torch_geometric.utils import to_dense_batch

        n, h, c = x.shape[0], self.heads, self.channels
        node_mask, adj, pose = dense if dense is not None else dense_graph(edge_index, edge_attr, batch, n)
        if batch is None:
            batch = torch.zeros(n, dtype=torch.long, device=x.device)
        m = node_mask.shape[1]
        q, _ = to_dense_batch(self.lin_query(x).view(n, h, c), batch, max_num_nodes=m)  # (B, M, H, C)
        src = x if x_src is None else x_src
        k, _ = to_dense_batch(self.lin_key(src).view(n, h, c), batch, max_num_nodes=m)
        v, _ = to_dense_batch(self.lin_value(src).view(n, h, c), batch, max_num_nodes=m)
        w_e = self.lin_edge.weight.view(h, c, -1)                          # (H, C, D)
        pose = pose.to(q.dtype)
        q_e = torch.einsum("bihc,hcd->bihd", q, w_e.to(q.dtype))           # W_e^T q_i, (B, M, H, D)
        qk = torch.einsum("bihc,bjhc->bhij", q, k)
        if x_src is not None:  # a self-loop attends to the drone's own key, not the one it sent
            k_own, _ = to_dense_batch(self.lin_key(x).view(n, h, c), batch, max_num_nodes=m)
            v_own, _ = to_dense_batch(self.lin_value(x).view(n, h, c), batch, max_num_nodes=m)
            eye = torch.eye(m, dtype=torch.bool, device=x.device)
            own = torch.einsum("bihc,bihc->bhi", q, k_own)[..., None].expand(-1, -1, -1, m)
            qk = torch.where(eye, own, qk)
        scores = (qk + torch.einsum("bihd,bijd->bhij", q_e, pose)) / math.sqrt(c)  # (B, H, M, M)
        allowed = adj[:, None]                                             # (B, 1, M, M)
        scores = scores.masked_fill(~allowed, float("-inf"))
        # a drone with no senders: a finite row keeps softmax NaN-free; its weights are zeroed next
        scores = scores.masked_fill(~allowed.any(-1, keepdim=True), 0.0)
        alpha = torch.softmax(scores, dim=-1).masked_fill(~allowed, 0.0)
        alpha = F.dropout(alpha, p=self.dropout, training=self.training)
        alpha = alpha.to(v.dtype)
        out = (torch.einsum("bhij,bjhc->bihc", alpha, v)
               + torch.einsum("bihd,hcd->bihc", torch.einsum("bhij,bijd->bihd", alpha, pose.to(v.dtype)),
                              w_e.to(v.dtype)))                             # (B, M, H, C)
        if x_src is not None:
            a_ii = torch.diagonal(alpha, dim1=-2, dim2=-1).permute(0, 2, 1)[..., None]  # (B, M, H, 1)
            out = out + a_ii * (v_own - v)
        out = out.reshape(out.shape[0], m, h * c)[node_mask]                # (N, H*C), node order
        return out + self.lin_skip(x)


@register_fusion("ca", rank=1)
class CrossAttentionFusion(Messaging, nn.Module):
    """Cross-attention baseline: two ``DenseCrossAttention`` layers in the ``gat`` fusion's layout.

    Layer 1: ``heads`` heads x ``hidden // heads`` channels concatenated (N, hidden), ELU;
    layer 2: one head (N, out_dim).  Attention dropout ``dropout`` while training.  The
    graph is padded to dense tensors once per call and shared by both layers; there is
    no Python loop over drones or frames.  Pass a complete graph for all-to-all
    cross-attention or a thresholded one for masked attention.

    ``x_sent`` (N, in_dim): the vectors the drones sent (see ``graph_fusion``'s module
    docstring: layer 1 attends to the neighbours' sent vectors, layer 2 to the senders'
    first-layer states computed from them).  Each layer is one round; a message is the
    layer's input vector (``swarmgen.models.messages``).
    """

    def __init__(self, in_dim: int, hidden: int, out_dim: int, *, heads: int = 8, dropout: float = 0.1,
                 edge_dim: int = EDGE_DIM) -> None:
        super().__init__()
        self.layer1 = DenseCrossAttention(in_dim, hidden // heads, heads, dropout=dropout, edge_dim=edge_dim)
        self.layer2 = DenseCrossAttention(hidden, out_dim, 1, dropout=dropout, edge_dim=edge_dim)
        self.act = nn.ELU()

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor,
                batch: torch.Tensor | None = None, x_sent: torch.Tensor | None = None) -> torch.Tensor:
        log = self.log
        log.clear()
        dense = dense_graph(edge_index, edge_attr, batch, x.shape[0])
        if x_sent is None and self.compression == "none":
            log.note(x)
            x = self.act(self.layer1(x, edge_index, edge_attr, batch, dense))
            log.note(x)
            return self.layer2(x, edge_index, edge_attr, batch, dense)
        s = x if x_sent is None else x_sent
        s1 = log.send(s, self.compression)
        h_own = self.act(self.layer1(x, edge_index, edge_attr, batch, dense, x_src=s1))
        h_sent = h_own if x_sent is None else self.act(self.layer1(s, edge_index, edge_attr, batch, dense, x_src=s1))
        return self.layer2(h_own, edge_index, edge_attr, batch, dense, x_src=log.send(h_sent, self.compression))
