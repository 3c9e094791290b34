"""Depth and segmentation metrics (accumulated over a whole split), depth both ways the literature reports it.

Depth, on valid ground-truth pixels only (``depth_valid``: a rendered surface, and
within the depth cap if one is set), with d the prediction and d* the ground truth in
metres (predictions clamped to >= 1e-6 m):

    AbsRel   = mean(|d - d*| / d*)
    SqRel    = mean((d - d*)^2 / d*)
    RMSE     = sqrt(mean((d - d*)^2))
    RMSE log = sqrt(mean((ln d - ln d*)^2))
    log10    = mean(|log10 d - log10 d*|)
    delta_k  = mean(max(d / d*, d* / d) < 1.25^k),  k = 1, 2, 3  (delta1, delta2, delta3)

computed two ways, both returned and labelled:

- **pooled** (the top-level keys ``abs_rel`` ... ``delta3``, this project's historical
  numbers): every valid pixel of the split in one mean, so images with more valid
  pixels weigh more;
- **per-image** (``result["per_image"]``, the Eigen et al. 2014 / KITTI convention):
  each metric on each image (one drone's view; images without a valid pixel are
  skipped), then the mean over images; per-image RMSE and RMSE log are square roots
  per image before that mean.

Predicted class ids are range-checked like the ground truth (0..n_classes-1).

Segmentation from one confusion matrix C over the split (C[t, p] = pixels of true
class t predicted as p): IoU_k = C_kk / (sum_p C_kp + sum_t C_tk - C_kk), mIoU = the
mean over classes that occur in the ground truth or the prediction (the paper's seed
code averaged per sample, which over-weights easy frames), pixel accuracy =
trace(C) / sum(C).  Sums are float64 on the device; checked against torchmetrics and
hand-computed cases in tests/train/test_metrics.py.
"""

from __future__ import annotations

import numpy as np
import torch

DEPTH_KEYS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "delta1", "delta2", "delta3")


class Metrics:
    """Accumulates depth sums and a confusion matrix batch by batch."""

    def __init__(self, n_classes: int, device="cpu"):
        self.n_classes = n_classes
        self.confusion = torch.zeros(n_classes, n_classes, dtype=torch.int64, device=device)
        # pooled sums: n, abs, sq, se, selog, log10, delta1, delta2, delta3
        self.sums = torch.zeros(9, dtype=torch.float64, device=device)
        # per-image sums of each image's metric: images, abs, sq, rmse, rmse_log, log10, delta1..3
        self.image_sums = torch.zeros(9, dtype=torch.float64, device=device)

    @torch.no_grad()
    def update(self, pred_depth: torch.Tensor, gt_depth: torch.Tensor, valid: torch.Tensor,
               pred_class: torch.Tensor, gt_class: torch.Tensor, region: torch.Tensor | None = None) -> None:
        """pred_depth, gt_depth : (..., H, W) metres; valid : (..., H, W) bool;
        pred_class, gt_class : (..., H, W) integer class ids.  Each (H, W) slice is one image.
        ``region`` (..., H, W) bool or None: count only these pixels, for depth (with
        ``valid``) and for segmentation (None: depth on ``valid``, segmentation on every pixel)."""
        k = self.n_classes
        t, p = gt_class.reshape(-1).long(), pred_class.reshape(-1).long()
        if t.numel() and (int(t.min()) < 0 or int(t.max()) >= k):
            raise ValueError(f"ground-truth class ids outside 0..{k - 1}")
        if p.numel() and (int(p.min()) < 0 or int(p.max()) >= k):
            raise ValueError(f"predicted class ids outside 0..{k - 1} (a model with another class count?)")
        if region is not None:
            keep = region.reshape(-1)
            t, p = t[keep], p[keep]
            valid = valid & region
        h, w = valid.shape[-2:]
        v = valid.reshape(-1, h, w)
        g = gt_depth.reshape(-1, h, w).double()
        d = pred_depth.reshape(-1, h, w).double().clamp_min(1e-6)
        g = torch.where(v, g, torch.ones_like(g))           # masked out below; keeps logs finite
        d = torch.where(v, d, torch.ones_like(d))
        vf = v.double()
        err = d - g
        ratio = torch.maximum(d / g, g / d)
        sq = err * err
        per = torch.stack([(t * vf).sum(dim=(1, 2)) for t in (          # (9, I) per-image sums
            vf, err.abs() / g, sq / g, sq, (d.log() - g.log()) ** 2, (d.log10() - g.log10()).abs(),
            (ratio < 1.25).double(), (ratio < 1.25 ** 2).double(), (ratio < 1.25 ** 3).double())])
        self.sums += per.sum(1)
        n_img = per[0]
        has = n_img > 0
        if bool(has.any()):
            mean = per[:, has] / n_img[has]                              # (9, I') per-image means
            mean[3] = mean[3].sqrt()                                     # RMSE per image
            mean[4] = mean[4].sqrt()                                     # RMSE log per image
            mean[0] = 1.0                                                # one image each
            self.image_sums += mean.sum(1)
        self.confusion += torch.bincount(t * k + p, minlength=k * k).reshape(k, k)

    def merge(self, other_sums: torch.Tensor, other_confusion: torch.Tensor,
              other_image_sums: torch.Tensor | None = None) -> None:
        self.sums += other_sums
        self.confusion += other_confusion
        if other_image_sums is not None:
            self.image_sums += other_image_sums

    def compute(self) -> dict:
        """{abs_rel, sq_rel, rmse, rmse_log, log10, delta1, delta2, delta3 (pooled), per_image:
        {the same keys, images}, depth_protocol, miou, pixel_acc, iou: [per class or None],
        valid_pixels}."""
        n, a, sq, se, sl, l10, d1, d2, d3 = self.sums.tolist()
        out = {"valid_pixels": int(n), "depth_protocol": "pooled over valid pixels (top level); per image "
               "then averaged (per_image, Eigen/KITTI)"}
        if n > 0:
            out.update(abs_rel=a / n, sq_rel=sq / n, rmse=(se / n) ** 0.5, rmse_log=(sl / n) ** 0.5, log10=l10 / n,
                       delta1=d1 / n, delta2=d2 / n, delta3=d3 / n)
        else:
            out.update({k: float("nan") for k in DEPTH_KEYS})
        images, *rest = self.image_sums.tolist()
        per = {"images": int(images)}
        per.update({k: (v / images if images > 0 else float("nan")) for k, v in zip(DEPTH_KEYS, rest)})
        out["per_image"] = per
        c = self.confusion.double()
        tp = c.diag()
        union = c.sum(0) + c.sum(1) - tp
        present = union > 0
        iou = torch.where(present, tp / union.clamp_min(1), torch.full_like(tp, float("nan")))
        out["iou"] = [None if not bool(pr) else float(v) for v, pr in zip(iou, present)]
        out["miou"] = float(iou[present].mean()) if bool(present.any()) else float("nan")
        total = c.sum()
        out["pixel_acc"] = float(tp.sum() / total) if total > 0 else float("nan")
        return out


def covisible_pixels(covisibility: torch.Tensor, edge_index: torch.Tensor, batch: torch.Tensor) -> torch.Tensor:
    """(M, H, W) bool: pixels of each receiver that some neighbour of the graph sees.

    covisibility : (M, H, W) int64, bit k = node k of the pixel's own frame sees the
                   pixel's surface point (the loader's ``covisibility``)
    edge_index   : (2, E) int64, column (j, i) = j sends to i (block-diagonal over frames)
    batch        : (M,) int64, frame of each node (nodes of a frame contiguous, as PyG
                   batches them)

    Pixel (i, r, c) is True when bit ``j - first(frame of j)`` is set for some edge
    j -> i with j != i.  CPU tensors."""
    M = covisibility.shape[0]
    src, dst = edge_index.cpu()
    keep = src != dst
    src, dst = src[keep], dst[keep]
    batch = batch.cpu()
    counts = torch.bincount(batch, minlength=int(batch.max()) + 1 if M else 0)
    first = torch.cumsum(counts, 0) - counts
    local = (src - first[batch[src]]).numpy()
    if local.size and (local.min() < 0 or local.max() >= 64):
        raise ValueError("covisibility bits cover at most 64 drones per frame; a sender's index lies outside them")
    words = np.zeros(M, np.uint64)
    np.bitwise_or.at(words, dst.numpy(), np.left_shift(np.uint64(1), local.astype(np.uint64)))
    heard = torch.from_numpy(words.view(np.int64))
    return (covisibility.cpu() & heard[:, None, None]) != 0
