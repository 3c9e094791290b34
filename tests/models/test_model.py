"""SwarmNet end to end: shapes, positive depth, per-drone isolation, channels-last, autocast, learning,
backbone weights, argument errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torchvision.models import mobilenet_v2

from swarmgen.models import IDENTITY_EDGE, ModelOutput, build_model, fusion_names
from tests.models._graphs import batch_graphs, complete, looking_down, sparse_with_isolated
from tests.support import requires


def inputs(graphs, size=64, seed=0):
    ei, batch = batch_graphs(graphs)
    g = torch.Generator().manual_seed(seed)
    images = torch.randn(len(batch), 3, size, size, generator=g)
    ea = torch.randn(ei.shape[1], 10, generator=g)
    return images, ei, ea, batch


def test_identity_edge_is_the_datasets_self_pose():
    from swarmgen.data.graph import EDGE_DIM, edge_features

    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pose = np.eye(4)
    pose[:3, :3] = q * np.sign(np.linalg.det(q))
    pose[:3, 3] = rng.normal(size=3) * 30
    feat = edge_features(np.stack([pose, pose]), np.array([[0, 1], [1, 0]]))
    assert EDGE_DIM == len(IDENTITY_EDGE)
    np.testing.assert_allclose(feat, np.tile(IDENTITY_EDGE, (2, 1)), atol=1e-6)


@pytest.mark.parametrize("name", fusion_names())
def test_shapes_and_positive_depth(name):
    torch.manual_seed(0)
    net = build_model(name, n_classes=4, hidden=32, heads=4, out_dim=16)
    images, ei, ea, batch = inputs([(3, complete(3)), (2, complete(2))])
    out = net(images, ei, ea, batch, context=looking_down(ei, batch))   # vector fusions ignore it
    assert isinstance(out, ModelOutput)
    assert out.depth.shape == (5, 1, 64, 64) and out.depth.dtype == torch.float32
    assert out.logits.shape == (5, 4, 64, 64)
    assert (out.depth > 0).all() and torch.isfinite(out.logits).all()
    assert net.backbone_source == "random initialisation"
    assert net.fusion is net.get_submodule("fusion") and net.fusion.fusion_name == name
    # starts at depth_scale (late: a neighbour's depth arrives as float16, 50.0)
    torch.testing.assert_close(out.depth, torch.full_like(out.depth, 50.0 + 1e-3), rtol=0,
                               atol=2e-3 if name == "late" else 1e-5)


def test_isolated_drone_prediction_ignores_the_other_drones_images():
    torch.manual_seed(0)
    net = build_model("gat", n_classes=3, hidden=32, heads=4, out_dim=16).eval()
    for p in net.depth_decoder.head.parameters():      # a non-constant depth head for this check
        torch.nn.init.normal_(p, std=0.1)
    images, ei, ea, batch = inputs([sparse_with_isolated()])
    with torch.no_grad():
        a = net(images, ei, ea, batch)
        other = images.clone()
        other[:4] = torch.randn_like(other[:4])
        b = net(other, ei, ea, batch)
    torch.testing.assert_close(b.depth[4], a.depth[4], rtol=0, atol=1e-5)
    torch.testing.assert_close(b.logits[4], a.logits[4], rtol=0, atol=1e-5)
    # drone 3 receives from drones 1 and 2, whose images changed: it is influenced
    assert (b.logits[3] - a.logits[3]).abs().max() > 1e-4


def test_channels_last_input_gives_the_same_output():
    torch.manual_seed(0)
    net = build_model("ca", n_classes=3, hidden=32, heads=4, out_dim=16).eval()
    images, ei, ea, batch = inputs([(3, complete(3))])
    with torch.no_grad():
        a = net(images, ei, ea, batch)
        b = net(images.contiguous(memory_format=torch.channels_last), ei, ea, batch)
    torch.testing.assert_close(b.depth, a.depth, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(b.logits, a.logits, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name", ["gat", "ca", "gcn"])
def test_cpu_bf16_autocast_forward_and_backward(name):
    torch.manual_seed(0)
    net = build_model(name, n_classes=3, hidden=32, heads=4, out_dim=16)
    images, ei, ea, batch = inputs([(3, complete(3)), sparse_with_isolated()])
    images = images.contiguous(memory_format=torch.channels_last)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = net(images, ei, ea, batch, context=looking_down(ei, batch))
        loss = out.depth.mean() + F.cross_entropy(out.logits, torch.zeros(8, 64, 64, dtype=torch.long))
    loss.backward()
    assert out.depth.dtype == torch.float32 and (out.depth > 0).all()
    assert out.logits.dtype == torch.bfloat16 and torch.isfinite(out.logits).all()
    grads = [p.grad for p in net.parameters() if p.grad is not None]
    assert len(grads) == sum(1 for _ in net.parameters()) and all(torch.isfinite(g).all() for g in grads)


@pytest.mark.gpu
@requires(torch.cuda.is_available(), "a CUDA device", "none is visible to torch on this machine")
@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
@pytest.mark.parametrize("name", fusion_names())
def test_cuda_autocast_forward_and_backward(name, dtype):
    torch.manual_seed(0)
    net = build_model(name, n_classes=3, hidden=32, heads=4, out_dim=16).cuda().eval()
    images, ei, ea, batch = (t.cuda() for t in inputs([(3, complete(3)), sparse_with_isolated()]))
    ctx = looking_down(ei, batch).to("cuda")
    with torch.no_grad():
        ref = net(images, ei, ea, batch, context=ctx)
        with torch.autocast("cuda", dtype=dtype):
            low = net(images.contiguous(memory_format=torch.channels_last), ei, ea, batch, context=ctx)
    torch.testing.assert_close(low.logits.float(), ref.logits, rtol=0.05, atol=0.1)
    net.train()
    with torch.autocast("cuda", dtype=dtype):
        out = net(images.contiguous(memory_format=torch.channels_last), ei, ea, batch, context=ctx)
        loss = out.depth.mean() + F.cross_entropy(out.logits, torch.zeros(8, 64, 64, dtype=torch.long).cuda())
    loss.backward()
    assert out.depth.dtype == torch.float32 and (out.depth > 0).all() and torch.isfinite(out.logits).all()
    grads = [p.grad for p in net.parameters() if p.grad is not None]
    assert len(grads) == sum(1 for _ in net.parameters()) and all(torch.isfinite(g).all() for g in grads)


@pytest.mark.parametrize("name", ["gat", "ca"])
def test_adam_steps_reduce_depth_l1_plus_cross_entropy(name):
    torch.manual_seed(0)
    net = build_model(name, n_classes=3, hidden=32, heads=4, out_dim=16)
    images, ei, ea, batch = inputs([(3, complete(3))], size=32)
    g = torch.Generator().manual_seed(1)
    depth = 20 + 40 * torch.rand(3, 1, 32, 32, generator=g)
    labels = torch.randint(0, 3, (3, 32, 32), generator=g)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-5)
    l1s, ces = [], []
    for _ in range(6):
        out = net(images, ei, ea, batch)
        l1, ce = F.l1_loss(out.depth, depth), F.cross_entropy(out.logits, labels)
        opt.zero_grad()
        (l1 + ce).backward()
        opt.step()
        l1s.append(l1.item())
        ces.append(ce.item())
    # both terms fall at every step (train-mode BN: the same batch, so the same statistics)
    assert all(b < a for a, b in itertools.pairwise(l1s)), l1s
    assert all(b < a for a, b in itertools.pairwise(ces)), ces
    assert l1s[-1] < l1s[0] - 0.5 and ces[-1] < ces[0] - 0.05, (l1s, ces)


def test_backbone_weights_round_trip(tmp_path):
    torch.manual_seed(7)
    ref = mobilenet_v2(weights=None)
    full, feats = tmp_path / "mnv2.pt", tmp_path / "features.pt"
    torch.save(ref.state_dict(), full)
    torch.save(ref.features.state_dict(), feats)
    for path in (full, feats):
        torch.manual_seed(8)
        net = build_model("none", n_classes=2, backbone_weights=str(path))
        assert net.backbone_source == str(path)
        got = net.encoder.features.state_dict()
        want = ref.features.state_dict()
        assert got.keys() == want.keys()
        for k in want:
            assert torch.equal(got[k], want[k]), k


def test_bad_backbone_files_are_value_errors(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(ValueError, match="not found"):
        build_model("gat", backbone_weights=str(missing))
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable torch state dict"):
        build_model("gat", backbone_weights=str(garbage))
    tensor = tmp_path / "tensor.pt"
    torch.save(torch.zeros(3), tensor)
    with pytest.raises(ValueError, match="hold a Tensor, not a state dict"):
        build_model("gat", backbone_weights=str(tensor))
    state = mobilenet_v2(weights=None).state_dict()
    partial = tmp_path / "partial.pt"
    torch.save({**{k: v for k, v in state.items() if not k.startswith("features.18.")}, "extra.w": torch.zeros(1)},
               partial)
    with pytest.raises(ValueError, match=r"missing 6 keys: 0\.0\.weight|missing \d+ keys: 18\.") as err:
        build_model("gat", backbone_weights=str(partial))
    assert "unexpected 1 keys: extra.w" in str(err.value) and "\n" not in str(err.value)
    shaped = tmp_path / "shaped.pt"
    state["features.0.0.weight"] = torch.zeros(8, 3, 3, 3)
    torch.save(state, shaped)
    with pytest.raises(ValueError, match=r"wrong shape: 0\.0\.weight \(8, 3, 3, 3\) != \(32, 3, 3, 3\)"):
        build_model("gat", backbone_weights=str(shaped))


@pytest.mark.parametrize("kwargs, message", [
    ({"fusion": "transformer"}, "unknown fusion 'transformer': choose one of gat, ca, none, gatv2, gcn, sage"),
    ({"n_classes": 0}, "n_classes must be a positive integer"),
    ({"hidden": 100}, r"hidden \(100\) must be a multiple of heads \(8\)"),
    ({"dropout": 1.0}, r"dropout must be in \[0, 1\)"),
    ({"edge_dim": 7}, "edge_dim must be 10"),
    ({"depth_scale": -1.0}, "depth_scale must be a positive number"),
])
def test_bad_arguments_are_one_line_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        build_model(**kwargs)


def test_bad_input_shapes_are_value_errors():
    net = build_model("none", n_classes=2, hidden=32, heads=4, out_dim=16)
    images, ei, ea, batch = inputs([(2, complete(2))])
    with pytest.raises(ValueError, match="multiples of 32"):
        net(images[:, :, :40], ei, ea, batch)
    with pytest.raises(ValueError, match=r"edge_attr must be \(E, 10\)"):
        net(images, ei, ea[:, :9], batch)
    with pytest.raises(ValueError, match="one frame index per image"):
        net(images, ei, ea, batch[:1])


def test_channels_last_sets_what_module_to_sets_and_keeps_3d_convolutions():
    torch.manual_seed(0)
    a = build_model("gat", n_classes=4).to(memory_format=torch.channels_last)
    torch.manual_seed(0)
    b = build_model("gat", n_classes=4).channels_last()
    for p, q in zip(list(a.parameters()) + list(a.buffers()), list(b.parameters()) + list(b.buffers())):
        assert p.stride() == q.stride() and torch.equal(p, q)   # the default model's numbers stay bit-identical
    s = build_model("sweep", n_classes=4).channels_last()        # Module.to(memory_format=...) refuses its Conv3d
    assert all(p.is_contiguous(memory_format=torch.channels_last) for p in s.parameters() if p.dim() == 4)
