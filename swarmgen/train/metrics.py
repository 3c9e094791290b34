"""Dataset-level depth and segmentation metrics (accumulated over a whole split).

Depth, on valid ground-truth pixels only (``depth_valid``: a rendered surface, and
within the depth cap if one is set), pooled over every valid pixel of the split (not
averaged per image), with d the prediction and d* the ground truth in metres:

    AbsRel   = mean(|d - d*| / d*)
    SqRel    = mean((d - d*)^2 / d*)
    RMSE     = sqrt(mean((d - d*)^2))
    RMSE log = sqrt(mean((ln d - ln d*)^2))
    delta1   = mean(max(d / d*, d* / d) < 1.25)

Segmentation from one confusion matrix C over the split (C[t, p] = pixels of true
class t predicted as p): IoU_k = C_kk / (sum_p C_kp + sum_t C_tk - C_kk), mIoU = the
mean over classes that occur in the ground truth or the prediction (the paper's seed
code averaged per sample, which over-weights easy frames), pixel accuracy =
trace(C) / sum(C).  Sums are float64 on the device; checked against torchmetrics and
hand-computed cases in tests/train/test_metrics.py.
"""

from __future__ import annotations

import torch

DEPTH_KEYS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "delta1")


class Metrics:
    """Accumulates depth sums and a confusion matrix batch by batch."""

    def __init__(self, n_classes: int, device="cpu"):
        self.n_classes = n_classes
        self.confusion = torch.zeros(n_classes, n_classes, dtype=torch.int64, device=device)
        self.sums = torch.zeros(6, dtype=torch.float64, device=device)  # n, abs, sq, se, selog, delta1

    @torch.no_grad()
    def update(self, pred_depth: torch.Tensor, gt_depth: torch.Tensor, valid: torch.Tensor,
               pred_class: torch.Tensor, gt_class: torch.Tensor) -> None:
        """pred_depth, gt_depth : (..., H, W) metres; valid : (..., H, W) bool;
        pred_class, gt_class : (..., H, W) integer class ids."""
        d = pred_depth[valid].double().clamp_min(1e-6)
        g = gt_depth[valid].double()
        if d.numel():
            err = d - g
            ratio = torch.maximum(d / g, g / d)
            self.sums += torch.stack([
                torch.tensor(float(d.numel()), dtype=torch.float64, device=d.device),
                (err.abs() / g).sum(), (err * err / g).sum(), (err * err).sum(),
                ((d.log() - g.log()) ** 2).sum(), (ratio < 1.25).double().sum()])
        k = self.n_classes
        t, p = gt_class.reshape(-1).long(), pred_class.reshape(-1).long()
        if t.numel() and (int(t.min()) < 0 or int(t.max()) >= k):
            raise ValueError(f"ground-truth class ids outside 0..{k - 1}")
        self.confusion += torch.bincount(t * k + p, minlength=k * k).reshape(k, k)

    def merge(self, other_sums: torch.Tensor, other_confusion: torch.Tensor) -> None:
        self.sums += other_sums
        self.confusion += other_confusion

    def compute(self) -> dict:
        """{abs_rel, sq_rel, rmse, rmse_log, delta1, miou, pixel_acc, iou: [per class or None],
        valid_pixels}."""
        n, a, sq, se, sl, d1 = self.sums.tolist()
        out = {"valid_pixels": int(n)}
        if n > 0:
            out.update(abs_rel=a / n, sq_rel=sq / n, rmse=(se / n) ** 0.5, rmse_log=(sl / n) ** 0.5, delta1=d1 / n)
        else:
            out.update({k: float("nan") for k in DEPTH_KEYS})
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
