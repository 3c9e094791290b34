"""SwarmNet's fusion kinds: vector unchanged (with and without a context), map added to the skip at its
stride, late merged after the decoders, early with a wider encoder; the context required; the trainer's
forward builds it; the gate's loss reaches the total."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F
from torchvision.models import mobilenet_v2

from swarmgen.config import ModelConfig, TrainConfig
from swarmgen.models import SwarmNet, build_model, context_from_batch
from swarmgen.models.encoder import MobileNetV2Encoder
from swarmgen.models.graph_fusion import NoFusion
from tests.models._graphs import batch_graphs, complete, looking_down


def inputs(graphs, size=64, seed=0):
    ei, batch = batch_graphs(graphs)
    g = torch.Generator().manual_seed(seed)
    images = torch.randn(len(batch), 3, size, size, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    return images, ei, ea, batch


def reference_forward(net, images, ei, ea, batch, images_comm=None):
    """SwarmNet's vector data flow written out from its modules (the module docstring)."""
    m = images.shape[0]
    if images_comm is None:
        *skips, bott = net.encoder(images)
        fmap = net.project(bott)
        fused = net.fusion(fmap.mean(dim=(2, 3)), ei, ea, batch)
    else:
        *skips, bott = net.encoder(torch.cat([images, images_comm]))
        skips = [s[:m] for s in skips]
        both = net.project(bott)
        fmap = both[:m]
        fused = net.fusion(fmap.mean(dim=(2, 3)), ei, ea, batch, x_sent=both[m:].mean(dim=(2, 3)))
    combined = net.combine(torch.cat([fmap, fused[:, :, None, None].expand(-1, -1, *fmap.shape[2:])], dim=1))
    depth = net.depth_scale * F.softplus(net.depth_decoder(combined, skips)) + 1e-3
    return depth, net.seg_decoder(combined, skips)


@pytest.mark.parametrize("name", ["gat", "ca", "none"])
def test_vector_forward_is_unchanged_with_and_without_a_context(name):
    torch.manual_seed(0)
    net = build_model(name, 3, hidden=32, heads=4, out_dim=16).eval()
    images, ei, ea, batch = inputs([(3, complete(3)), (2, complete(2))])
    ctx = looking_down(ei, batch)
    comm = images + 0.5 * torch.randn_like(images)
    with torch.no_grad():
        for extra in ((), (comm,)):
            plain = net(images, ei, ea, batch, *extra)
            with_ctx = net(images, ei, ea, batch, *extra, context=ctx)
            ref = reference_forward(net, images, ei, ea, batch, *extra)
            assert torch.equal(plain.depth, with_ctx.depth) and torch.equal(plain.logits, with_ctx.logits)
            assert torch.equal(plain.depth, ref[0]) and torch.equal(plain.logits, ref[1])
            assert plain.aux is None


class ConstantMap(NoFusion):
    kind = "map"
    stride = 8
    communicates = True

    def __init__(self, *a, delta=0.0, **kw):
        super().__init__(*a, **kw)
        self.delta = delta
        self.calls = []

    def fuse_map(self, own, sent, ctx):
        self.calls.append((own.shape, sent, ctx))
        return torch.full_like(own, self.delta)


class DoubleLate(NoFusion):
    kind = "late"

    def merge(self, depth, logits, ctx):
        return depth * 2.0, logits + ctx.batch[:, None, None, None].to(logits.dtype)


class SentLate(NoFusion):
    kind = "late"
    communicates = True

    def merge(self, depth, logits, ctx, *, depth_sent=None, logits_sent=None):
        return depth + depth_sent, logits - logits_sent


class DepthEarly(NoFusion):
    kind = "early"
    oracle = True
    in_channels = 5

    def prepare(self, images, ctx):
        return torch.cat([images, ctx.depth_true / 30.0, ctx.depth_valid.float()], dim=1)


def twin(fusion_cls, **kw):
    """(net with ``fusion_cls``, net with ``none``) sharing every weight they both have."""
    torch.manual_seed(0)
    a = SwarmNet(fusion_cls(32, 32, 16, **kw), 3, hidden=32, out_dim=16).eval()
    torch.manual_seed(1)
    b = SwarmNet(NoFusion(32, 32, 16), 3, hidden=32, out_dim=16).eval()
    b.load_state_dict(a.state_dict(), strict=False)
    return a, b


@pytest.mark.parametrize("cls", [ConstantMap, DoubleLate, DepthEarly])
def test_non_vector_kinds_need_a_context(cls):
    net = SwarmNet(cls(32, 32, 16), 3, hidden=32, out_dim=16)
    images, ei, ea, batch = inputs([(3, complete(3))])
    with pytest.raises(ValueError, match="needs the swarm's geometry") as e:
        net(images, ei, ea, batch)
    assert "\n" not in str(e.value)


def test_sweep_needs_a_context_and_a_matching_one():
    net = build_model("sweep", 3, hidden=32, heads=4, out_dim=16)
    images, ei, ea, batch = inputs([(3, complete(3))])
    with pytest.raises(ValueError, match="needs the swarm's geometry"):
        net(images, ei, ea, batch)
    ctx = looking_down(ei, batch)
    with pytest.raises(ValueError, match="image_size"):
        net(images[..., :32, :32], ei, ea, batch, context=ctx)
    with pytest.raises(ValueError, match="edge_index differs"):
        net(images, ei.flip(1), ea, batch, context=ctx)
    with pytest.raises(ValueError, match="pose_sent must be"):
        net(images, ei, ea, batch, context=dataclasses.replace(ctx, pose_sent=ctx.pose_sent[:2]))


def test_map_output_is_added_to_the_skip_at_its_stride():
    a, b = twin(ConstantMap)
    images, ei, ea, batch = inputs([(3, complete(3))])
    ctx = looking_down(ei, batch)
    with torch.no_grad():
        zero = a(images, ei, ea, batch, context=ctx)
        none = b(images, ei, ea, batch)
    torch.testing.assert_close(zero.depth, none.depth, rtol=0, atol=1e-6)   # zero added: none's outputs
    (shape, sent, got), = a.fusion.calls
    assert shape == (3, 32, 8, 8) and got.edge_attr is ea                   # stride 8 skip, 32 channels
    seen = {}
    a.depth_decoder.register_forward_pre_hook(lambda mod, args: seen.setdefault("skips", args[1]) and None)
    a.fusion.delta = 0.25
    with torch.no_grad():
        *skips, _ = a.encoder(images)
        moved = a(images, ei, ea, batch, context=ctx)
    torch.testing.assert_close(seen["skips"][2], skips[2] + 0.25)
    for k in (0, 1, 3):
        torch.testing.assert_close(seen["skips"][k], skips[k])
    assert (moved.logits - zero.logits).abs().amax() > 1e-4
    # the sent views reach fuse_map as its second argument
    comm = torch.randn_like(images)
    a.fusion.calls.clear()
    with torch.no_grad():
        a(images, ei, ea, batch, comm, context=ctx)
        sent_skip = a.encoder(comm)[2]
    torch.testing.assert_close(a.fusion.calls[0][1], sent_skip, rtol=1e-4, atol=1e-4)


def test_late_merges_the_decoded_outputs():
    a, b = twin(DoubleLate)
    images, ei, ea, batch = inputs([(2, complete(2)), (2, complete(2))])
    ctx = looking_down(ei, batch)
    with torch.no_grad():
        got = a(images, ei, ea, batch, context=ctx)
        none = b(images, ei, ea, batch)
    torch.testing.assert_close(got.depth, 2 * none.depth)
    torch.testing.assert_close(got.logits, none.logits + batch[:, None, None, None].float())


def test_late_merges_the_predictions_of_the_sent_views_under_latency():
    a, b = twin(SentLate)
    images, ei, ea, batch = inputs([(3, complete(3))])
    comm = torch.randn_like(images)
    ctx = looking_down(ei, batch)
    with torch.no_grad():
        got = a(images, ei, ea, batch, comm, context=ctx)
        own, sent = b(images, ei, ea, batch), b(comm, ei, ea, batch)
    torch.testing.assert_close(got.depth, own.depth + sent.depth, rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(got.logits, own.logits - sent.logits, rtol=1e-5, atol=1e-4)


def test_early_widens_the_encoder_and_prepares_the_images():
    torch.manual_seed(0)
    net = SwarmNet(DepthEarly(32, 32, 16), 3, hidden=32, out_dim=16).eval()
    first = net.encoder.features[0][0]
    assert first.in_channels == 5 and first.weight.shape == (32, 5, 3, 3)
    images, ei, ea, batch = inputs([(3, complete(3))])
    ctx = looking_down(ei, batch)
    with torch.no_grad():
        out = net(images, ei, ea, batch, context=ctx)
        ctx2 = dataclasses.replace(ctx, depth_true=ctx.depth_true * 2)
        out2 = net(images, ei, ea, batch, context=ctx2)
    assert out.depth.shape == (3, 1, 64, 64)
    assert (out2.logits - out.logits).abs().amax() > 1e-5                   # the prepared planes are read


def test_encoder_with_three_channels_is_torchvisions():
    torch.manual_seed(7)
    ours = MobileNetV2Encoder()
    torch.manual_seed(7)
    ref = mobilenet_v2(weights=None).features
    assert ours.features[0][0].in_channels == 3
    for (k, v), (k2, v2) in zip(ours.features.state_dict().items(), ref.state_dict().items()):
        assert k == k2 and torch.equal(v, v2)
    with pytest.raises(ValueError, match="in_channels must be a positive integer"):
        MobileNetV2Encoder(0)


def test_widened_encoder_loads_rgb_backbone_weights(tmp_path):
    torch.manual_seed(0)
    src = mobilenet_v2(weights=None)
    path = tmp_path / "mnv2.pt"
    torch.save(src.state_dict(), path)
    from swarmgen.models.encoder import load_backbone

    enc = MobileNetV2Encoder(5)
    before = enc.features[0][0].weight.detach().clone()
    load_backbone(enc, path)
    w = enc.features[0][0].weight
    assert torch.equal(w[:, :3], src.features[0][0].weight) and torch.equal(w[:, 3:], before[:, 3:])


def calibrate(net, *args, **kw):
    """Batch-norm running statistics of one forward over these inputs (a fresh network's are 0 / 1,
    which shrink its stride-8 skips to ~1e-3), then eval mode."""
    for mod in net.modules():
        if isinstance(mod, torch.nn.modules.batchnorm._BatchNorm):
            mod.momentum = 1.0
    net.train()
    with torch.no_grad():
        net(*args, **kw)
    return net.eval()


def test_sweep_in_swarmnet_reads_only_its_neighbours():
    torch.manual_seed(0)
    net = build_model("sweep", 3, hidden=32, heads=4, out_dim=16)
    for p in net.depth_decoder.head.parameters():
        torch.nn.init.normal_(p, std=0.1)
    # drones 0 <-> 1 are neighbours, drone 2 is alone
    ei = torch.tensor([[0, 1], [1, 0]])
    batch = torch.zeros(3, dtype=torch.long)
    g = torch.Generator().manual_seed(0)
    images, ea = torch.randn(3, 3, 64, 64, generator=g), torch.randn(2, 10, generator=g)
    ctx = looking_down(ei, batch)
    calibrate(net, images, ei, ea, batch, context=ctx)
    with torch.no_grad():
        a = net(images, ei, ea, batch, context=ctx)
        other = images.clone()
        other[1] = torch.randn(3, 64, 64, generator=g)
        b = net(other, ei, ea, batch, context=ctx)
    torch.testing.assert_close(b.depth[2], a.depth[2], rtol=0, atol=0)
    assert (b.logits[0] - a.logits[0]).abs().amax() > 1e-4                  # 0 hears 1
    # the same with 1's message ignored (a NaN sent pose): 0 is then as if alone
    bad = dataclasses.replace(ctx, pose_sent=ctx.pose_sent.clone())
    bad.pose_sent[1, 0, 0] = float("nan")
    with torch.no_grad():
        c = net(images, ei, ea, batch, context=bad)
        d = net(other, ei, ea, batch, context=bad)
    assert torch.isfinite(c.depth).all() and torch.isfinite(c.logits).all()
    torch.testing.assert_close(d.depth[0], c.depth[0], rtol=0, atol=0)
    assert net.fusion.message_bytes() == 16 * 8 * 8 * 4 + 28


def fake_batch(n=3, frames=2, size=64, seed=0, overlap=False):
    """A PyG batch with the keys the trainer reads (swarmgen/data/sample.py), made up."""
    from torch_geometric.data import Batch, Data

    g = torch.Generator().manual_seed(seed)
    out = []
    for f in range(frames):
        ei = complete(n)
        ctx = looking_down(ei, torch.zeros(n, dtype=torch.long), size, seed + f)
        d = Data(rgb=torch.randint(0, 256, (n, 3, size, size), dtype=torch.uint8, generator=g),
                 depth=torch.rand(n, 1, size, size, generator=g) * 50 + 5,
                 depth_valid=torch.ones(n, 1, size, size, dtype=torch.bool),
                 segmentation=torch.randint(0, 3, (n, size, size), generator=g),
                 pose=ctx.pose_own, intrinsics=ctx.intrinsics, edge_index=ei,
                 edge_attr=torch.randn(ei.shape[1], 10, generator=g), num_nodes=n)
        if overlap:
            d.edge_weight = torch.rand(ei.shape[1], generator=g)
        out.append(d)
    return Batch.from_data_list(out)


def test_trainer_forward_builds_the_context_and_the_gate_loss_enters_the_total():
    from swarmgen.train.loop import build_net, forward, loss_terms

    for gate, overlap in ((False, False), (True, False), (True, True)):
        cfg = TrainConfig(model=ModelConfig(fusion="sweep", hidden=16, heads=2, out_dim=16, gate=gate,
                                            gate_weight=0.5, sweep_planes=6))
        torch.manual_seed(0)
        net = build_net(cfg, 3, 30.0)
        assert net.fusion.planes == 6 and (net.fusion.gate is not None) == gate
        batch = fake_batch(overlap=overlap)
        out, depth, valid, seg = forward(net, batch, torch.device("cpu"), False)
        total, l1, ce = loss_terms(out, depth, valid, seg, cfg)
        ctx = context_from_batch(batch)
        assert net.fusion.message_bytes() == 16 * 8 * 8 * 4 + 28
        if gate and overlap:
            assert out.aux is not None
            torch.testing.assert_close(total, l1 + ce + 0.5 * out.aux)
            total.backward()
            assert net.fusion.gate[0].weight.grad.abs().sum() > 0
        else:
            assert out.aux is None and ctx.overlap is None
            torch.testing.assert_close(total, l1 + ce)
    # DDP-style wrapper: the fusion is found through .module
    wrapped = torch.nn.Module()
    wrapped.module = net
    wrapped.forward = net.forward
    forward(wrapped, fake_batch(), torch.device("cpu"), False)


@pytest.mark.parametrize("kw, message", [
    ({"sweep_planes": 1}, "model.sweep_planes"), ({"sweep_near": 0.0}, "model.sweep_near"),
    ({"sweep_near": 500.0}, "model.sweep_near"), ({"sweep_stride": 32}, "model.sweep_stride"),
    ({"sweep_channels": 0}, "model.sweep_channels"), ({"gate_weight": -1.0}, "model.gate_weight"),
])
def test_model_config_checks_the_sweep_fields(kw, message):
    from swarmgen.config import ConfigError

    with pytest.raises(ConfigError, match=message) as e:
        ModelConfig(**kw)
    assert "\n" not in str(e.value)


def test_a_gate_on_gat_is_a_config_error():
    from swarmgen.config import ConfigError
    from swarmgen.train.loop import build_net

    with pytest.raises(ConfigError, match="has no learned gate"):
        build_net(TrainConfig(model=ModelConfig(fusion="gat", gate=True)), 3, 30.0)


def test_encoder_upto_a_stride_gives_the_same_maps_without_the_later_blocks():
    torch.manual_seed(0)
    enc = MobileNetV2Encoder().eval()
    x = torch.randn(2, 3, 64, 64)
    calls = []
    enc.features[7].register_forward_hook(lambda *a: calls.append(1))
    with torch.no_grad():
        full = enc(x)
        part = enc(x, upto=8)
    assert len(part) == 3 and len(calls) == 1                                # block 7 ran for the full pass only
    for a, b in zip(part, full):
        assert torch.equal(a, b)


def test_trainer_forward_gives_an_oracle_fusion_the_true_depth_and_others_not():
    from swarmgen.train.loop import forward

    batch = fake_batch()
    seen = {}

    class Spy(DepthEarly):
        def prepare(self, images, ctx):
            seen["depth"] = ctx.depth_true
            return torch.cat([images, images[:, :2]], dim=1)

    net = SwarmNet(Spy(32, 32, 16), 3, hidden=32, out_dim=16)
    out = forward(net, batch, torch.device("cpu"), False)[0]
    assert out.depth.shape == (6, 1, 64, 64) and torch.equal(seen["depth"], batch.depth)
    Spy.oracle = False                      # not an oracle: no true depth in its context
    forward(net, batch, torch.device("cpu"), False)
    assert seen["depth"] is None
