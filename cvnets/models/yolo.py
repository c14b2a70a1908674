"""A YOLO-style anchor-free single-stage detector sized for CPUs: CSP backbone, PAN neck, decoupled head.

The layout follows YOLOv8 (Jocher et al. 2023): Conv-BN-SiLU blocks, C2f stages, SPPF, a top-down and
bottom-up path aggregation neck over strides 8, 16 and 32, and per level a box branch predicting the
distances from the cell centre to the box's four sides as distributions over `reg_max` bins (Distribution
Focal Loss, Li et al. 2020) and a class branch of sigmoid logits. `width` and `depth` scale channels and
block counts as YOLOv8's n/s/m scales do (n: 0.25/0.33, s: 0.5/0.33, on base channels 64..1024).

Assignment is task-aligned (TOOD, Feng et al. 2021), as in YOLOv8: for each true box, among the cell
centres inside it, the `topk` with the largest alignment t = score^alpha * IoU^beta (score: the predicted
probability of the true class; alpha 0.5, beta 6) are positives; a cell claimed by several boxes keeps
the one it overlaps most. The class target of a positive is t rescaled so each box's best cell gets its
IoU; the loss is BCE over all cells and classes, CIoU and DFL over positives, weighted by those targets,
all divided by the targets' sum, with YOLOv8's gains (box 7.5, cls 0.5, dfl 1.5).
"""

import math

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import box_iou, complete_box_iou_loss

BASE_CHANNELS = (64, 128, 256, 512, 1024)
BASE_DEPTHS = (3, 6, 6, 3)  # C2f blocks of the backbone stages at depth 1.0


class Conv(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, k: int = 3, s: int = 1) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False), nn.BatchNorm2d(c_out), nn.SiLU(inplace=True)
        )


class Bottleneck(nn.Module):
    def __init__(self, c: int, shortcut: bool = True) -> None:
        super().__init__()
        self.cv1, self.cv2, self.add = Conv(c, c), Conv(c, c), shortcut

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C2f(nn.Module):
    """Split in two, run n bottlenecks on one half keeping every intermediate, concatenate, fuse."""

    def __init__(self, c_in: int, c_out: int, n: int = 1, shortcut: bool = True) -> None:
        super().__init__()
        self.c = c_out // 2
        self.cv1 = Conv(c_in, 2 * self.c, 1)
        self.blocks = nn.ModuleList(Bottleneck(self.c, shortcut) for _ in range(n))
        self.cv2 = Conv((2 + n) * self.c, c_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        ys = list(self.cv1(x).chunk(2, 1))
        for block in self.blocks:
            ys.append(block(ys[-1]))
        return self.cv2(torch.cat(ys, 1))


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast: three chained 5x5 max pools, concatenated."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.cv1, self.cv2 = Conv(c_in, c_in // 2, 1), Conv(c_in * 2, c_out, 1)
        self.pool = nn.MaxPool2d(5, 1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = [self.cv1(x)]
        for _ in range(3):
            y.append(self.pool(y[-1]))
        return self.cv2(torch.cat(y, 1))


def make_anchors(features: list[torch.Tensor], strides: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
    """Cell centres (A, 2) in input pixels and each one's stride (A, 1), level by level, row-major."""
    points, stride_of = [], []
    for f, s in zip(features, strides, strict=True):
        h, w = f.shape[-2:]
        ys = (torch.arange(h, dtype=torch.float32, device=f.device) + 0.5) * s
        xs = (torch.arange(w, dtype=torch.float32, device=f.device) + 0.5) * s
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        points.append(torch.stack([xx, yy], -1).reshape(-1, 2))
        stride_of.append(torch.full_like(points[-1][:, :1], s))
    return torch.cat(points), torch.cat(stride_of)


class YOLO(nn.Module):
    """`forward(x)` -> (boxes (N, A, 4) x1 y1 x2 y2 in input pixels, class logits (N, A, C), side-distance
    logits (N, A, 4, reg_max), anchors (A, 2), strides (A, 1)); `decode` and `loss` read that tuple."""

    size_multiple = 32
    strides = (8, 16, 32)

    def __init__(
        self,
        in_channels: int,
        num_classes: int,
        width: float = 0.25,
        depth: float = 0.33,
        reg_max: int = 16,
        topk: int = 10,
        alpha: float = 0.5,
        beta: float = 6.0,
        gains: tuple[float, float, float] = (7.5, 0.5, 1.5),  # box (CIoU), cls (BCE), dfl
        prior_size: int = 128,  # input side used to initialise the class bias (YOLOv8's rule)
    ) -> None:
        super().__init__()
        if not (0 < width <= 2 and 0 < depth <= 2):
            raise ValueError(f"width and depth multipliers must be in (0, 2], got {width}, {depth}")
        c = [max(8, round(b * width / 8) * 8) for b in BASE_CHANNELS]
        n = [max(1, round(d * depth)) for d in BASE_DEPTHS]
        self.num_classes, self.reg_max = num_classes, reg_max
        self.topk, self.alpha, self.beta, self.gains = topk, alpha, beta, tuple(gains)
        self.stem = nn.Sequential(
            Conv(in_channels, c[0], 3, 2), Conv(c[0], c[1], 3, 2), C2f(c[1], c[1], n[0])
        )
        self.stage3 = nn.Sequential(Conv(c[1], c[2], 3, 2), C2f(c[2], c[2], n[1]))
        self.stage4 = nn.Sequential(Conv(c[2], c[3], 3, 2), C2f(c[3], c[3], n[2]))
        self.stage5 = nn.Sequential(Conv(c[3], c[4], 3, 2), C2f(c[4], c[4], n[3]), SPPF(c[4], c[4]))
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.top4 = C2f(c[4] + c[3], c[3], n[3], shortcut=False)
        self.top3 = C2f(c[3] + c[2], c[2], n[3], shortcut=False)
        self.down3 = Conv(c[2], c[2], 3, 2)
        self.out4 = C2f(c[2] + c[3], c[3], n[3], shortcut=False)
        self.down4 = Conv(c[3], c[3], 3, 2)
        self.out5 = C2f(c[3] + c[4], c[4], n[3], shortcut=False)
        levels = (c[2], c[3], c[4])
        cb, cc = max(16, levels[0] // 4, 4 * reg_max), max(levels[0], min(num_classes, 100))
        self.box_heads = nn.ModuleList(
            nn.Sequential(Conv(ch, cb), Conv(cb, cb), nn.Conv2d(cb, 4 * reg_max, 1)) for ch in levels
        )
        self.cls_heads = nn.ModuleList(
            nn.Sequential(Conv(ch, cc), Conv(cc, cc), nn.Conv2d(cc, num_classes, 1)) for ch in levels
        )
        for box, cls, s in zip(self.box_heads, self.cls_heads, self.strides, strict=True):
            nn.init.constant_(box[-1].bias, 1.0)
            nn.init.constant_(cls[-1].bias, math.log(5 / num_classes / (prior_size / s) ** 2))
        self.register_buffer("bins", torch.arange(reg_max, dtype=torch.float32), persistent=False)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        p3 = self.stage3(self.stem(x))
        p4 = self.stage4(p3)
        p5 = self.stage5(p4)
        t4 = self.top4(torch.cat([self.up(p5), p4], 1))
        t3 = self.top3(torch.cat([self.up(t4), p3], 1))
        o4 = self.out4(torch.cat([self.down3(t3), t4], 1))
        o5 = self.out5(torch.cat([self.down4(o4), p5], 1))
        features = [t3, o4, o5]
        n = x.shape[0]
        dist = torch.cat([h(f).flatten(2) for h, f in zip(self.box_heads, features, strict=True)], 2)
        logits = torch.cat([h(f).flatten(2) for h, f in zip(self.cls_heads, features, strict=True)], 2)
        # Boxes and losses in fp32 under mixed precision: bf16 would round a 128 px coordinate by 0.5 px.
        dist = dist.float().transpose(1, 2).reshape(n, -1, 4, self.reg_max)
        logits = logits.float()
        anchors, strides = make_anchors(features, self.strides)
        sides = (dist.softmax(-1) * self.bins).sum(-1) * strides  # l, t, r, b in pixels
        boxes = torch.cat([anchors - sides[..., :2], anchors + sides[..., 2:]], -1)
        return boxes, logits.transpose(1, 2), dist, anchors, strides

    @staticmethod
    def decode(out: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        """(boxes (N, A, 4) x1 y1 x2 y2 in input pixels, class probabilities (N, A, C))."""
        return out[0], out[1].sigmoid()

    def loss(self, out: tuple[torch.Tensor, ...], targets: list[dict]) -> tuple[torch.Tensor, dict]:
        boxes, logits, dist, anchors, strides = out
        gt_boxes, gt_labels, gt_mask = pad_targets(targets, boxes.device)
        with torch.no_grad():
            fg, target_boxes, target_scores = self.assign(
                logits.detach().sigmoid(), boxes.detach(), anchors, gt_boxes, gt_labels, gt_mask
            )
        total = target_scores.sum().clamp_min(1.0)
        cls = F.binary_cross_entropy_with_logits(logits, target_scores, reduction="sum") / total
        if fg.any():
            weight = target_scores.sum(-1)[fg]
            ciou = ciou_loss(boxes[fg], target_boxes[fg])
            box = (ciou * weight).sum() / total
            a, s = anchors.expand(fg.shape[0], -1, -1)[fg], strides.expand(fg.shape[0], -1, -1)[fg]
            t = target_boxes[fg]
            sides = torch.cat([a - t[:, :2], t[:, 2:] - a], -1) / s
            dfl = (dfl_loss(dist[fg], sides.clamp(0, self.reg_max - 1.01)) * weight).sum() / total
        else:
            box = dfl = boxes.sum() * 0
        g = self.gains
        loss = g[0] * box + g[1] * cls + g[2] * dfl
        return loss, {"box": box.detach(), "cls": cls.detach(), "dfl": dfl.detach()}

    def assign(self, scores, boxes, anchors, gt_boxes, gt_labels, gt_mask):
        """Task-aligned assignment: fg (N, A) bool, target boxes (N, A, 4), target scores (N, A, C)."""
        return task_aligned_assign(
            scores, boxes, anchors, gt_boxes, gt_labels, gt_mask, self.topk, self.alpha, self.beta
        )


def ciou_loss(pred: torch.Tensor, target: torch.Tensor, min_side: float = 1e-3) -> torch.Tensor:
    """1 - CIoU (Zheng et al. 2020) per pair of (P, 4) pixel boxes: torchvision's, with each predicted
    side kept at least `min_side` px. Its aspect term divides by the predicted height unguarded, so a
    prediction whose height reaches 0 (both side distances at bin 0) gives a NaN gradient; YOLOv8 clamps
    the same height."""
    pred = torch.cat([pred[:, :2], torch.maximum(pred[:, 2:], pred[:, :2] + min_side)], 1)
    return complete_box_iou_loss(pred, target, reduction="none")


def dfl_loss(dist: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Distribution focal loss: cross-entropy to the two bins around each real-valued side distance,
    weighted by closeness; dist (P, 4, R) logits, target (P, 4) in bins -> (P,) mean over the sides."""
    left = target.long()
    w_right = target - left
    logp = dist.log_softmax(-1)
    ce = -(logp.gather(-1, left[..., None])[..., 0] * (1 - w_right))
    ce = ce - logp.gather(-1, (left + 1)[..., None])[..., 0] * w_right
    return ce.mean(-1)


def pad_targets(targets: list[dict], device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-image boxes and labels padded to the batch's largest count, with a mask of the real ones.

    Crowd regions are left out: they are neither positives nor (by the metric) misses.
    """
    keep = [~t["crowd"] for t in targets]
    m = max([int(k.sum()) for k in keep], default=0)
    n = len(targets)
    boxes = torch.zeros(n, m, 4, device=device)
    labels = torch.zeros(n, m, dtype=torch.long, device=device)
    mask = torch.zeros(n, m, dtype=torch.bool, device=device)
    for i, (t, k) in enumerate(zip(targets, keep, strict=True)):
        c = int(k.sum())
        boxes[i, :c], labels[i, :c], mask[i, :c] = t["boxes"][k], t["labels"][k], True
    return boxes, labels, mask


def task_aligned_assign(scores, boxes, anchors, gt_boxes, gt_labels, gt_mask, topk=10, alpha=0.5, beta=6.0):
    """TOOD's task-aligned assignment over a padded batch (see the module docstring).

    scores (N, A, C) probabilities, boxes (N, A, 4) predictions, anchors (A, 2); gt_boxes (N, M, 4),
    gt_labels (N, M), gt_mask (N, M). Returns fg (N, A), target boxes (N, A, 4), target scores (N, A, C).
    """
    n, a, c = scores.shape
    m = gt_boxes.shape[1]
    if m == 0:
        return (
            torch.zeros(n, a, dtype=torch.bool, device=scores.device),
            torch.zeros(n, a, 4, device=scores.device),
            torch.zeros_like(scores),
        )
    x, y = anchors[:, 0], anchors[:, 1]
    g = gt_boxes[..., None, :]  # (N, M, 1, 4)
    inside = (x > g[..., 0]) & (y > g[..., 1]) & (x < g[..., 2]) & (y < g[..., 3]) & gt_mask[..., None]
    # a padded (all-zero) true box against a predicted box of zero area is 0/0 in box_iou: NaN, which the
    # mask would not remove (NaN * 0) and which turned a whole batch's loss NaN; such pairs overlap 0
    iou = (
        torch.stack([box_iou(gt_boxes[i], boxes[i]) for i in range(n)]).nan_to_num(0.0).clamp_min(0) * inside
    )
    score = scores.transpose(1, 2).gather(1, gt_labels[..., None].expand(-1, -1, a))  # (N, M, A)
    align = score.pow(alpha) * iou.pow(beta) * inside
    top = align.topk(min(topk, a), dim=-1).indices
    chosen = torch.zeros_like(inside).scatter_(-1, top, True) & inside & (align > 0)
    # A cell claimed by several true boxes keeps the one it overlaps most.
    multi = chosen.sum(1, keepdim=True) > 1
    best = F.one_hot((iou * chosen).argmax(1), m).transpose(1, 2).bool()
    chosen = torch.where(multi, best & chosen, chosen)
    fg = chosen.any(1)  # (N, A)
    gt_index = chosen.float().argmax(1)  # (N, A)
    target_boxes = gt_boxes.gather(1, gt_index[..., None].expand(-1, -1, 4))
    target_labels = gt_labels.gather(1, gt_index)
    align = align * chosen
    norm = align / align.amax(-1, keepdim=True).clamp_min(1e-9) * (iou * chosen).amax(-1, keepdim=True)
    strength = norm.amax(1)  # (N, A)
    target_scores = F.one_hot(target_labels, c).float() * (strength * fg)[..., None]
    return fg, target_boxes, target_scores
