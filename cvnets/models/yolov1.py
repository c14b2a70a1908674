"""YOLOv1 (Redmon et al. 2016) as the course teaches it: an S x S grid, B boxes per cell, one class
distribution per cell, and the sum-squared loss of the paper.

Per cell the network predicts B x (x, y, sqrt w, sqrt h, confidence) and C class probabilities: x, y the
box centre's offset in the cell, w, h relative to the image, each squashed by a sigmoid (the paper's
outputs are linear; the sigmoid keeps a CPU run stable and changes nothing else). A true box is the
responsibility of the cell holding its centre and, within it, of the predictor with the highest IoU.
Loss: lambda_coord (5) x squared error of x, y, sqrt w, sqrt h of responsible predictors; squared error
of their confidence to their IoU with the true box; lambda_noobj (0.5) x squared confidence of all other
predictors; squared error of the class probabilities of cells holding an object. Summed, over the batch.
Class scores at inference: confidence x class probability, the paper's class-specific confidence.

Two heads produce that grid. `head=fc` is the paper's: the last feature map (stride 32) flattened into
fully connected layers that output all S x S cells at once, so the input size is fixed. Trained from
scratch on a CPU budget it does not learn where things are (the default detection run: mAP 0.001; the
paper starts from ImageNet-pretrained convolutions and trains 135 epochs). `head=conv` (default) predicts
each cell from the features at that cell with a 1x1 convolution on the stride-16 map (S x S = 8 x 8 at
128 px, as YOLOv2 reformulated it): the same grid, assignment and loss, trainable from scratch, and any
input size.
"""

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import box_iou

from cvnets.models.yolo import Conv


class YOLOv1(nn.Module):
    def __init__(
        self,
        in_channels: int,
        num_classes: int,
        grid: int = 7,
        boxes: int = 2,
        width: int = 32,
        input_size: int | list[int] = 128,  # head=fc: fixed, the fully connected layers are sized for it
        lambda_coord: float = 5.0,
        lambda_noobj: float = 0.5,
        dropout: float = 0.5,  # head=fc: after the first fully connected layer, as in the paper
        head: str = "conv",
    ) -> None:
        super().__init__()
        if head not in ("conv", "fc"):
            raise ValueError(f"model.head must be 'conv' or 'fc', got {head!r}")
        self.head_kind, self.s, self.b, self.c = head, grid, boxes, num_classes
        self.lambda_coord, self.lambda_noobj = lambda_coord, lambda_noobj
        out = 5 * boxes + num_classes
        chans = [width, width * 2, width * 4, width * 8] + ([width * 8] if head == "fc" else [])
        layers, c_in = [], in_channels
        for c_out in chans:  # stride-2 stages: /32 (fc) or /16 (conv: one cell per feature)
            layers += [Conv(c_in, c_out, 3, 2), Conv(c_out, c_out, 3)]
            c_in = c_out
        stride = 2 ** len(chans)
        self.strides = (stride,)  # export metadata
        if head == "fc":
            h, w = (input_size, input_size) if isinstance(input_size, int) else input_size
            self.features = nn.Sequential(*layers, nn.Flatten())
            self.head = nn.Sequential(
                nn.Linear(c_in * (h // stride) * (w // stride), 512),
                nn.LeakyReLU(0.1, inplace=True),
                nn.Dropout(dropout),
                nn.Linear(512, grid * grid * out),
            )
        else:
            self.features = nn.Sequential(*layers, Conv(c_in, c_in, 3), Conv(c_in, c_in, 3))
            self.head = nn.Conv2d(c_in, out, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(per cell and box x, y, sqrt w, sqrt h, conf in [0, 1]: (N, S, S, B, 5); class probs (N, S, S, C)),
        with the input size (H, W) carried as the third tensor for decoding."""
        n = x.shape[0]
        out = self.head(self.features(x)).float()  # fp32 boxes
        # fc: (N, S * S * (5B + C)); conv: (N, 5B + C, H/16, W/16), the grid is the feature map
        out = out.view(n, self.s, self.s, -1) if self.head_kind == "fc" else out.permute(0, 2, 3, 1)
        sy, sx = out.shape[1], out.shape[2]
        boxes = out[..., : 5 * self.b].sigmoid().reshape(n, sy, sx, self.b, 5)
        probs = out[..., 5 * self.b :].softmax(-1)
        size = torch.tensor([float(x.shape[-2]), float(x.shape[-1])], device=x.device)
        return boxes, probs, size

    def _xyxy(self, boxes: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
        """(N, S, S, B, 4+) cell-relative predictions -> (N, S, S, B, 4) x1 y1 x2 y2 in input pixels."""
        sy, sx = boxes.shape[1], boxes.shape[2]
        ix = torch.arange(sx, dtype=boxes.dtype, device=boxes.device).view(1, 1, sx, 1)
        iy = torch.arange(sy, dtype=boxes.dtype, device=boxes.device).view(1, sy, 1, 1)
        cx = (boxes[..., 0] + ix) / sx * size[1]
        cy = (boxes[..., 1] + iy) / sy * size[0]
        w, h = boxes[..., 2].square() * size[1], boxes[..., 3].square() * size[0]
        return torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], -1)

    def decode(self, out: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        """(boxes (N, S*S*B, 4) in input pixels, class-specific confidences (N, S*S*B, C))."""
        boxes, probs, size = out
        n = boxes.shape[0]
        xyxy = self._xyxy(boxes, size).reshape(n, -1, 4)
        scores = boxes[..., 4:5] * probs[:, :, :, None, :]
        return xyxy, scores.reshape(n, -1, self.c)

    def loss(self, out: tuple[torch.Tensor, ...], targets: list[dict]) -> tuple[torch.Tensor, dict]:
        boxes, probs, size = out
        n, sy, sx, b = boxes.shape[:4]
        h, w = float(size[0]), float(size[1])
        obj = torch.zeros(n, sy, sx, dtype=torch.bool, device=boxes.device)
        target = torch.zeros(n, sy, sx, 4, device=boxes.device)  # x, y (in cell), sqrt w, sqrt h
        gt_xyxy = torch.zeros(n, sy, sx, 4, device=boxes.device)
        cls = torch.zeros(n, sy, sx, self.c, device=boxes.device)
        for i, t in enumerate(targets):
            keep = ~t["crowd"]
            for (x1, y1, x2, y2), label in zip(
                t["boxes"][keep].tolist(), t["labels"][keep].tolist(), strict=True
            ):
                cx, cy = (x1 + x2) / 2 / w * sx, (y1 + y2) / 2 / h * sy
                col, row = min(int(cx), sx - 1), min(int(cy), sy - 1)
                obj[i, row, col] = True  # one box per cell: a later one replaces an earlier one
                target[i, row, col] = torch.tensor(
                    [cx - col, cy - row, ((x2 - x1) / w) ** 0.5, ((y2 - y1) / h) ** 0.5]
                )
                gt_xyxy[i, row, col] = torch.tensor([x1, y1, x2, y2])
                cls[i, row, col] = F.one_hot(torch.tensor(label), self.c).float()
        pred_xyxy = self._xyxy(boxes, size)  # (N, S, S, B, 4)
        with torch.no_grad():
            iou = torch.zeros(n, sy, sx, b, device=boxes.device)
            if obj.any():
                p, g = pred_xyxy[obj], gt_xyxy[obj]  # (K, B, 4), (K, 4)
                k = torch.arange(len(g), device=g.device)  # each object against its own cell's B boxes
                iou[obj] = box_iou(p.reshape(-1, 4), g).view(len(g), b, len(g))[k, :, k]
            responsible = F.one_hot(iou.argmax(-1), b).bool() & obj[..., None]
        r = boxes[responsible]  # (P, 5)
        coord = ((r[:, :4] - target[obj]) ** 2).sum()  # one responsible predictor per object cell
        conf_obj = ((r[:, 4] - iou[responsible]) ** 2).sum()
        conf_noobj = (boxes[..., 4][~responsible] ** 2).sum()
        class_err = ((probs[obj] - cls[obj]) ** 2).sum()
        parts = {
            "coord": self.lambda_coord * coord / n,
            "obj": conf_obj / n,
            "noobj": self.lambda_noobj * conf_noobj / n,
            "class": class_err / n,
        }
        return sum(parts.values()), {k: v.detach() for k, v in parts.items()}
