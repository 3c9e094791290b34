"""Metrics against hand-computed cases and torchmetrics; dataset-level pooling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from swarmgen.train.metrics import Metrics


def test_depth_metrics_by_hand():
    gt = torch.tensor([[[10.0, 20.0], [40.0, 0.0]]])     # last pixel invalid (sky)
    pred = torch.tensor([[[12.0, 15.0], [40.0, 99.0]]])
    valid = gt > 0
    m = Metrics(2)
    m.update(pred, gt, valid, torch.zeros(1, 2, 2, dtype=torch.long), torch.zeros(1, 2, 2, dtype=torch.long))
    r = m.compute()
    d, g = np.array([12.0, 15.0, 40.0]), np.array([10.0, 20.0, 40.0])
    assert r["valid_pixels"] == 3
    assert r["abs_rel"] == pytest.approx(np.mean(np.abs(d - g) / g))          # (0.2 + 0.25 + 0) / 3
    assert r["abs_rel"] == pytest.approx(0.15)
    assert r["sq_rel"] == pytest.approx(np.mean((d - g) ** 2 / g))            # (0.4 + 1.25 + 0) / 3
    assert r["rmse"] == pytest.approx(math.sqrt((4 + 25 + 0) / 3))
    assert r["rmse_log"] == pytest.approx(np.sqrt(np.mean((np.log(d) - np.log(g)) ** 2)))
    assert r["delta1"] == pytest.approx(2 / 3)    # 12/10 = 1.2 and 1 pass, 20/15 = 1.33 fails


def test_segmentation_matches_torchmetrics():
    from torchmetrics.classification import MulticlassAccuracy, MulticlassJaccardIndex

    g = torch.Generator().manual_seed(0)
    k = 5
    gts = [torch.randint(0, k, (3, 16, 16), generator=g) for _ in range(4)]
    preds = [torch.where(torch.rand(t.shape, generator=g) < 0.6, t, torch.randint(0, k, t.shape, generator=g))
             for t in gts]
    m = Metrics(k)
    jac = MulticlassJaccardIndex(k, average="none")
    acc = MulticlassAccuracy(k, average="micro")
    for t, p in zip(gts, preds):
        depth = torch.ones(t.shape)
        m.update(depth, depth, depth > 0, p, t)
        jac.update(p, t)
        acc.update(p, t)
    r = m.compute()
    want = jac.compute()
    np.testing.assert_allclose(r["iou"], want.numpy(), rtol=1e-6)
    assert r["miou"] == pytest.approx(float(want.mean()))
    assert r["pixel_acc"] == pytest.approx(float(acc.compute()))


def test_miou_pools_the_dataset_and_skips_absent_classes():
    # frame A: 1 pixel of class 2, wrong; frame B: 99 pixels of class 2, right.
    a_t = torch.tensor([[2, 0, 0, 0]])
    a_p = torch.tensor([[1, 0, 0, 0]])
    b_t = torch.full((1, 99), 2)
    m = Metrics(4)
    one = torch.ones(1, 4)
    m.update(one, one, one > 0, a_p, a_t)
    m.update(torch.ones(1, 99), torch.ones(1, 99), torch.ones(1, 99) > 0, b_t.clone(), b_t)
    r = m.compute()
    # confusion: class 0: 3/3; class 1: predicted once, never true -> IoU 0; class 2: 99 / 100; class 3 absent
    assert r["iou"][0] == pytest.approx(1.0)
    assert r["iou"][1] == pytest.approx(0.0)
    assert r["iou"][2] == pytest.approx(0.99)
    assert r["iou"][3] is None
    assert r["miou"] == pytest.approx((1.0 + 0.0 + 0.99) / 3)
    assert r["pixel_acc"] == pytest.approx(102 / 103)


def test_out_of_range_class_ids_are_refused():
    m = Metrics(3)
    one = torch.ones(1, 2)
    with pytest.raises(ValueError, match="outside 0..2"):
        m.update(one, one, one > 0, torch.zeros(1, 2, dtype=torch.long), torch.tensor([[0, 3]]))


def _image_metrics(d, g):
    """One image's metrics, written out with numpy (the Eigen et al. formulas)."""
    d, g = np.asarray(d, np.float64), np.asarray(g, np.float64)
    r = np.maximum(d / g, g / d)
    return {"abs_rel": np.mean(np.abs(d - g) / g), "sq_rel": np.mean((d - g) ** 2 / g),
            "rmse": np.sqrt(np.mean((d - g) ** 2)), "rmse_log": np.sqrt(np.mean((np.log(d) - np.log(g)) ** 2)),
            "log10": np.mean(np.abs(np.log10(d) - np.log10(g))), "delta1": np.mean(r < 1.25),
            "delta2": np.mean(r < 1.25 ** 2), "delta3": np.mean(r < 1.25 ** 3)}


def test_per_image_and_pooled_depth_metrics_by_hand():
    # image A: 3 valid pixels; image B: 1 valid pixel (3 invalid); image C: nothing valid (skipped per image)
    gt = torch.tensor([[[10.0, 20.0], [40.0, 0.0]], [[5.0, 0.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]])
    pred = torch.tensor([[[12.0, 15.0], [40.0, 99.0]], [[9.0, 1.0], [2.0, 3.0]], [[7.0, 7.0], [7.0, 7.0]]])
    valid = gt > 0
    m = Metrics(2)
    z = torch.zeros(3, 2, 2, dtype=torch.long)
    m.update(pred[:2], gt[:2], valid[:2], z[:2], z[:2])     # two batches: accumulation across updates
    m.update(pred[2:], gt[2:], valid[2:], z[2:], z[2:])
    r = m.compute()
    a = _image_metrics([12, 15, 40], [10, 20, 40])
    b = _image_metrics([9], [5])
    pooled = _image_metrics([12, 15, 40, 9], [10, 20, 40, 5])
    assert r["per_image"]["images"] == 2
    for k in ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "delta1", "delta2", "delta3"):
        assert r["per_image"][k] == pytest.approx((a[k] + b[k]) / 2), k
        assert r[k] == pytest.approx(pooled[k]), k
    # the two conventions differ: per image, B's single bad pixel weighs as much as A's three
    assert r["per_image"]["abs_rel"] == pytest.approx((0.15 + 0.8) / 2)
    assert r["abs_rel"] == pytest.approx((0.2 + 0.25 + 0 + 0.8) / 4)
    assert r["per_image"]["rmse"] == pytest.approx((math.sqrt(29 / 3) + 4.0) / 2)
    # 9/5 = 1.8: fails delta1 (1.25) and delta2 (1.5625), passes delta3 (1.953)
    assert r["delta2"] == pytest.approx(3 / 4) and r["delta3"] == pytest.approx(1.0)
    assert "pooled" in r["depth_protocol"] and "per image" in r["depth_protocol"]


def test_depth_metrics_match_torchmetrics_where_it_has_them():
    from torchmetrics.regression import MeanAbsoluteError, MeanSquaredError

    g = torch.Generator().manual_seed(7)
    gt = torch.rand(4, 8, 8, generator=g) * 50 + 1
    pred = gt * (1 + 0.3 * torch.randn(4, 8, 8, generator=g)).clamp_min(0.1)
    valid = torch.rand(4, 8, 8, generator=g) > 0.3
    m = Metrics(2)
    z = torch.zeros(4, 8, 8, dtype=torch.long)
    m.update(pred, gt, valid, z, z)
    r = m.compute()
    rmse_img, lmae_img = [], []
    for i in range(4):
        v = valid[i]
        rmse_img.append(float(MeanSquaredError(squared=False)(pred[i][v], gt[i][v])))
        lmae_img.append(float(MeanAbsoluteError()(pred[i][v].log10(), gt[i][v].log10())))
    assert r["rmse"] == pytest.approx(float(MeanSquaredError(squared=False)(pred[valid], gt[valid])), rel=1e-5)
    assert r["log10"] == pytest.approx(float(MeanAbsoluteError()(pred[valid].log10(), gt[valid].log10())), rel=1e-5)
    assert r["per_image"]["rmse"] == pytest.approx(np.mean(rmse_img), rel=1e-5)
    assert r["per_image"]["log10"] == pytest.approx(np.mean(lmae_img), rel=1e-5)


def test_out_of_range_predicted_class_ids_are_refused():
    m = Metrics(3)
    one = torch.ones(1, 2)
    with pytest.raises(ValueError, match="predicted class ids outside 0..2"):
        m.update(one, one, one > 0, torch.tensor([[0, 5]]), torch.zeros(1, 2, dtype=torch.long))
