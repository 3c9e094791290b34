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
