"""What fusions send: bytes against hand-computed sizes, compression, and the sent views (x_sent / images_comm)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swarmgen.models import POSE_BYTES, build_model, fusion_class, fusion_names, message_edges
from swarmgen.models.messages import encode, feature_bytes
from tests.models._graphs import batch_graphs, complete

IN, HIDDEN, OUT = 16, 32, 8
#: fusions whose messages are node vectors (a feature-map fusion's bytes: tests/models/test_sweep.py)
VECTOR = tuple(n for n in fusion_names() if fusion_class(n).kind == "vector")


def make(name: str, compression: str = "none"):
    torch.manual_seed(0)
    f = fusion_class(name)(IN, HIDDEN, OUT, heads=4, dropout=0.1, edge_dim=10).eval()
    f.set_compression(compression)
    return f


# bytes of one directed message, written out by hand: round 1 sends the 16-wide input,
# round 2 the 32-wide first-layer state; + 28 bytes of pose (3 + 4 float32) for the pose-aware
# fusions, + 4 bytes of degree for gcn; none sends nothing.
HAND = {
    ("gat", "none"): 16 * 4 + 32 * 4 + 28, ("gat", "fp16"): 16 * 2 + 32 * 2 + 28, ("gat", "int8"): (16 + 4) + (32 + 4) + 28,
    ("ca", "none"): 220, ("ca", "fp16"): 124, ("ca", "int8"): 84,
    ("gatv2", "none"): 220, ("gatv2", "fp16"): 124, ("gatv2", "int8"): 84,
    ("gcn", "none"): 64 + 128 + 4, ("gcn", "fp16"): 32 + 64 + 4, ("gcn", "int8"): 20 + 36 + 4,
    ("sage", "none"): 64 + 128, ("sage", "fp16"): 32 + 64, ("sage", "int8"): 20 + 36,
    ("none", "none"): 0, ("none", "fp16"): 0, ("none", "int8"): 0,
}


@pytest.mark.parametrize("compression", ["none", "fp16", "int8"])
@pytest.mark.parametrize("name", VECTOR)
def test_bytes_per_message_equal_hand_computed_sizes(name, compression):
    n = 5
    ei = complete(n)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(n, IN, generator=g)
    f = make(name, compression)
    with torch.no_grad():
        f(x, ei, torch.randn(ei.shape[1], 10, generator=g), torch.zeros(n, dtype=torch.long))
    assert f.message_bytes() == HAND[(name, compression)]
    assert POSE_BYTES == 28


def test_feature_bytes_formula():
    assert [feature_bytes(128, m) for m in ("none", "fp16", "int8")] == [512, 256, 132]
    with pytest.raises(ValueError, match="unknown message compression 'int4'"):
        feature_bytes(8, "int4")


def test_int8_and_fp16_decode_like_an_independent_quantiser():
    g = torch.Generator().manual_seed(3)
    x = torch.randn(7, 50, generator=g) * torch.logspace(-2, 2, 7)[:, None]
    dec, nbytes = encode(x, "int8")
    xn = x.numpy().astype(np.float64)
    scale = np.abs(xn).max(axis=1, keepdims=True) / 127.0
    want = np.clip(np.round(xn / scale), -127, 127) * scale
    np.testing.assert_allclose(dec.numpy(), want, rtol=1e-5, atol=1e-6)
    assert nbytes == 50 + 4
    assert (np.abs(dec.numpy() - xn) <= scale / 2 + 1e-6).all()
    dec16, nbytes16 = encode(x, "fp16")
    np.testing.assert_array_equal(dec16.numpy(), x.numpy().astype(np.float16).astype(np.float32))
    assert nbytes16 == 100
    x.requires_grad_(True)
    encode(x, "int8")[0].sum().backward()                 # straight-through: identity gradient
    torch.testing.assert_close(x.grad, torch.ones_like(x))


@pytest.mark.parametrize("name", VECTOR)
def test_compression_changes_outputs_a_little(name):
    n = 6
    ei = complete(n)
    g = torch.Generator().manual_seed(1)
    x, ea, b = torch.randn(n, IN, generator=g), torch.randn(ei.shape[1], 10, generator=g), torch.zeros(n, dtype=torch.long)
    with torch.no_grad():
        ref = make(name)(x, ei, ea, b)
        q = make(name, "int8")(x, ei, ea, b)
    if name == "none":
        torch.testing.assert_close(q, ref, rtol=0, atol=0)
    else:
        err = (q - ref).abs().max()
        assert 0 < err < 0.05 * ref.abs().max()


@pytest.mark.parametrize("name", VECTOR)
def test_sent_vectors_equal_to_own_give_the_plain_outputs(name):
    n = 5
    ei, batch = batch_graphs([(n, complete(n)), (3, complete(3))])
    g = torch.Generator().manual_seed(2)
    x = torch.randn(8, IN, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    f = make(name)
    with torch.no_grad():
        torch.testing.assert_close(f(x, ei, ea, batch, x_sent=x.clone()), f(x, ei, ea, batch), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", VECTOR)
def test_receivers_use_the_sent_vector_the_sender_keeps_its_own(name):
    # 0 -> 1 and 0 -> 2 only (drone 0 receives nothing, so nothing can echo back to it); 3 isolated
    n = 4
    ei = torch.tensor([[0, 0], [1, 2]])
    g = torch.Generator().manual_seed(4)
    x = torch.randn(n, IN, generator=g)
    ea = torch.randn(2, 10, generator=g)
    b = torch.zeros(n, dtype=torch.long)
    sent = torch.randn(n, IN, generator=g)
    sent2 = sent.clone()
    sent2[0] = torch.randn(IN, generator=g)
    f = make(name)
    with torch.no_grad():
        a = f(x, ei, ea, b, x_sent=sent)
        c = f(x, ei, ea, b, x_sent=sent2)
        plain = f(x, ei, ea, b)
    torch.testing.assert_close(c[0], a[0], rtol=0, atol=0)    # the sender's own output: unchanged
    torch.testing.assert_close(a[3], plain[3], rtol=0, atol=1e-6)
    torch.testing.assert_close(a[0], plain[0], rtol=1e-5, atol=1e-6)   # own features, not the sent ones
    if name == "none":
        torch.testing.assert_close(c, a, rtol=0, atol=0)
    else:
        assert (c[1:3] - a[1:3]).abs().amax(dim=1).min() > 1e-4        # both receivers see the new message
        torch.testing.assert_close(c[3], a[3], rtol=0, atol=0)


class _PoolEncoder(torch.nn.Module):
    """Stand-in for the encoder: per image, average pooling at each stride and a fixed 1x1
    projection to the MobileNetV2 channel counts (so features are O(1) and image-dependent)."""

    def __init__(self):
        super().__init__()
        from swarmgen.models.encoder import SKIP_CHANNELS, STRIDES

        self.strides = STRIDES
        self.proj = torch.nn.ModuleList(torch.nn.Conv2d(3, c, 1) for c in SKIP_CHANNELS)

    def forward(self, images):
        return [p(torch.nn.functional.avg_pool2d(images, s)) for p, s in zip(self.proj, self.strides)]


@pytest.mark.parametrize("name", ["gat", "ca", "none"])
def test_swarmnet_encodes_the_sent_views_for_the_receivers(name):
    torch.manual_seed(0)
    net = build_model(name, 3, hidden=16, heads=2, out_dim=8)
    g = torch.Generator().manual_seed(5)
    imgs = torch.randn(3, 3, 64, 64, generator=g)
    comm = torch.randn(3, 3, 64, 64, generator=g)
    net.encoder = _PoolEncoder()   # a randomly initialised MobileNetV2 in eval mode outputs ~1e-9 everywhere
    net.eval()
    comm2 = comm.clone()
    comm2[0] = torch.randn(3, 64, 64, generator=g)
    ei = torch.tensor([[0], [1]])                    # 0 sends to 1; 2 alone
    ea = torch.randn(1, 10, generator=g)
    b = torch.zeros(3, dtype=torch.long)
    with torch.no_grad():
        a = net(imgs, ei, ea, b, comm)
        c = net(imgs, ei, ea, b, comm2)
        plain = net(imgs, ei, ea, b)
    torch.testing.assert_close(c.depth[0], a.depth[0], rtol=0, atol=0)
    torch.testing.assert_close(c.logits[2], a.logits[2], rtol=0, atol=0)
    torch.testing.assert_close(a.depth[0], plain.depth[0], rtol=1e-4, atol=1e-4)
    if name == "none":
        torch.testing.assert_close(c.logits, a.logits, rtol=0, atol=0)
    else:
        assert (c.logits[1] - a.logits[1]).abs().max() > 1e-6


def test_message_edges_count_directed_non_self_edges_per_frame():
    ei, batch = batch_graphs([(3, complete(3)), (2, torch.tensor([[0, 1], [0, 0]]))])   # frame 1: a loop + 1 edge
    assert message_edges(ei, batch, 2).tolist() == [6, 1]
