"""YOLOv1 (Redmon et al. 2016) as the course teaches it: an S x S grid, B boxes per cell, one class
distribution per cell, fully connected prediction, and the sum-squared loss of the paper.

Per cell the network predicts B x (x, y, sqrt w, sqrt h, confidence) and C class probabilities: x, y the
box centre's offset in the cell, w, h relative to the image, each squashed by a sigmoid (the paper's
outputs are linear; the sigmoid keeps a CPU run stable and changes nothing else). A true box is the
responsibility of the cell holding its centre and, within it, of the predictor with the highest IoU.
Loss: lambda_coord (5) x squared error of x, y, sqrt w, sqrt h of responsible predictors; squared error
of their confidence to their IoU with the true box; lambda_noobj (0.5) x squared confidence of all other
predictors; squared error of the class probabilities of cells holding an object. Summed, over the batch.
Class scores at inference: confidence x class probability, the paper's class-specific confidence.
"""

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import box_iou

from cvnets.models.yolo import Conv


class YOLOv1(nn.Module):
    size_multiple = 32
    strides = (32,)

    def __init__(
        self,
        in_channels: int,
        num_classes: int,
        grid: int = 7,
        boxes: int = 2,
        width: int = 32,
        input_size: int | list[int] = 128,  # fixed: the fully connected head is sized for it
        lambda_coord: float = 5.0,
        lambda_noobj: float = 0.5,
        dropout: float = 0.5,  # after the first fully connected layer, as in the paper
    ) -> None:
        super().__init__()
        self.s, self.b, self.c = grid, boxes, num_classes
        self.lambda_coord, self.lambda_noobj = lambda_coord, lambda_noobj
        chans = [width, width * 2, width * 4, width * 8, width * 8]
        layers, c_in = [], in_channels
        for c_out in chans:  # five stride-2 stages: /32
            layers += [Conv(c_in, c_out, 3, 2), Conv(c_out, c_out, 3)]
            c_in = c_out
        h, w = (input_size, input_size) if isinstance(input_size, int) else input_size
        self.features = nn.Sequential(*layers, nn.Flatten())
        self.head = nn.Sequential(
            nn.Linear(c_in * (h // 32) * (w // 32), 512),
            nn.LeakyReLU(0.1, inplace=True),
            nn.Dropout(dropout),
            nn.Linear(512, grid * grid * (5 * boxes + num_classes)),
        )

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(per cell and box x, y, sqrt w, sqrt h, conf in [0, 1]: (N, S, S, B, 5); class probs (N, S, S, C)),
        with the input size (H, W) carried as the third tensor for decoding."""
        n = x.shape[0]
        out = self.head(self.features(x)).float().view(n, self.s, self.s, 5 * self.b + self.c)  # fp32 boxes
        boxes = out[..., : 5 * self.b].sigmoid().view(n, self.s, self.s, self.b, 5)
        probs = out[..., 5 * self.b :].softmax(-1)
        size = torch.tensor([float(x.shape[-2]), float(x.shape[-1])], device=x.device)  # fixed: the FC head
        return boxes, probs, size

    def _xyxy(self, boxes: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
        """(N, S, S, B, 4+) cell-relative predictions -> (N, S, S, B, 4) x1 y1 x2 y2 in input pixels."""
        s = self.s
        idx = torch.arange(s, dtype=boxes.dtype, device=boxes.device)
        cx = (boxes[..., 0] + idx.view(1, 1, s, 1)) / s * size[1]
        cy = (boxes[..., 1] + idx.view(1, s, 1, 1)) / s * size[0]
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
        n, s, b = boxes.shape[0], self.s, self.b
        h, w = float(size[0]), float(size[1])
        obj = torch.zeros(n, s, s, dtype=torch.bool, device=boxes.device)
        target = torch.zeros(n, s, s, 4, device=boxes.device)  # x, y (in cell), sqrt w, sqrt h
        gt_xyxy = torch.zeros(n, s, s, 4, device=boxes.device)
        cls = torch.zeros(n, s, s, self.c, device=boxes.device)
        for i, t in enumerate(targets):
            keep = ~t["crowd"]
            for (x1, y1, x2, y2), label in zip(
                t["boxes"][keep].tolist(), t["labels"][keep].tolist(), strict=True
            ):
                cx, cy = (x1 + x2) / 2 / w * s, (y1 + y2) / 2 / h * s
                col, row = min(int(cx), s - 1), min(int(cy), s - 1)
                obj[i, row, col] = True  # one box per cell: a later one replaces an earlier one
                target[i, row, col] = torch.tensor(
                    [cx - col, cy - row, ((x2 - x1) / w) ** 0.5, ((y2 - y1) / h) ** 0.5]
                )
                gt_xyxy[i, row, col] = torch.tensor([x1, y1, x2, y2])
                cls[i, row, col] = F.one_hot(torch.tensor(label), self.c).float()
        pred_xyxy = self._xyxy(boxes, size)  # (N, S, S, B, 4)
        with torch.no_grad():
            iou = torch.zeros(n, s, s, b, device=boxes.device)
            if obj.any():
                p, g = pred_xyxy[obj], gt_xyxy[obj]  # (K, B, 4), (K, 4)
                iou[obj] = torch.stack([box_iou(p[k], g[k : k + 1])[:, 0] for k in range(len(g))])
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
