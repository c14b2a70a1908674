"""Optical flow metrics over the pixels with ground truth, per image and then averaged over images.

`epe`: mean end-point error |pred - gt| (pixels, lower is better); `px1`, `px3`, `px5`: the fraction of
pixels whose EPE is below 1, 3, 5 px (accuracies: higher is better), as PTLFlow and torchvision report
them; `fl_all`: KITTI 2015's outlier rate, EPE > 3 px and > 5% of |gt| (lower is better); `epe_occ` and
`epe_noc`: the EPE over the occluded and the non-occluded pixels, averaged over the images that have an
occlusion mask (and pixels of that kind).
"""

import torch
from torch import Tensor
from torchmetrics import Metric

PER_IMAGE = ("epe", "px1", "px3", "px5", "fl_all")
BY_OCCLUSION = ("epe_occ", "epe_noc")


def per_image(pred: Tensor, target: Tensor, valid: Tensor) -> dict[str, Tensor]:
    """(N,) values of PER_IMAGE for flows (N, 2, H, W) over `valid` (N, H, W); NaN for an image without
    valid pixels."""
    return _per_image(_epe(pred, target), length(target.double()), valid)


def length(flow: Tensor) -> Tensor:
    """(N, 2, H, W) -> (N, H, W) Euclidean length of each vector. The hypot of the two planes: on CPU,
    torch.linalg.vector_norm over dim 1 of an NCHW tensor is 20-40x slower (a strided reduction of two)."""
    return torch.hypot(flow[:, 0], flow[:, 1])


def _epe(pred: Tensor, target: Tensor) -> Tensor:
    return length(pred.double() - target.double())


def _per_image(epe: Tensor, magnitude: Tensor, valid: Tensor) -> dict[str, Tensor]:
    mean = _masked_mean(valid)
    return {
        "epe": mean(epe),
        "px1": mean(epe < 1),
        "px3": mean(epe < 3),
        "px5": mean(epe < 5),
        "fl_all": mean((epe > 3) & (epe > 0.05 * magnitude)),
    }


def _masked_mean(mask: Tensor):
    """x (N, H, W) -> (N,) mean of x over each image's `mask` pixels."""
    m = mask.double()
    count = m.sum((1, 2))
    return lambda x: (x.double() * m).sum((1, 2)) / count


class FlowMetrics(Metric):
    """Sums of per-image values and image counts (summed across processes: exact under DDP)."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name in (*PER_IMAGE, *BY_OCCLUSION):
            self.add_state(f"{name}_sum", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        for name in ("images", *BY_OCCLUSION):
            self.add_state(f"{name}_count", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")

    def update(
        self,
        pred: Tensor,
        target: Tensor,
        valid: Tensor,
        occluded: Tensor | None = None,
        has_occlusion: Tensor | None = None,
    ) -> None:
        """pred, target (N, 2, H, W) pixels; valid, occluded (N, H, W) bool; has_occlusion (N,) bool."""
        if pred.shape != target.shape or pred.ndim != 4 or pred.shape[1] != 2:
            raise ValueError(
                f"pred and target must be (N, 2, H, W) alike, got {pred.shape} and {target.shape}"
            )
        valid = valid.bool()
        scored = valid.flatten(1).any(1)  # images without ground truth are not averaged in
        epe = _epe(pred, target)  # one EPE map serves every value, occluded and not
        values = _per_image(epe, length(target.double()), valid)
        for name in PER_IMAGE:
            getattr(self, f"{name}_sum").add_(values[name][scored].sum())
        self.images_count.add_(scored.sum())
        if occluded is None:
            return
        known = has_occlusion.bool() if has_occlusion is not None else torch.ones_like(scored)
        for name, mask in (("epe_occ", valid & occluded.bool()), ("epe_noc", valid & ~occluded.bool())):
            keep = known & mask.flatten(1).any(1)
            if keep.any():
                getattr(self, f"{name}_sum").add_(_masked_mean(mask[keep])(epe[keep]).sum())
                getattr(self, f"{name}_count").add_(keep.sum())

    def compute(self) -> dict[str, Tensor]:
        """The means; NaN where nothing was scored (e.g. `epe_occ` without occlusion masks)."""
        nan = torch.tensor(float("nan"), dtype=torch.float64, device=self.images_count.device)
        out = {}
        for name in PER_IMAGE:
            out[name] = getattr(self, f"{name}_sum") / self.images_count if self.images_count > 0 else nan
        for name in BY_OCCLUSION:
            count = getattr(self, f"{name}_count")
            out[name] = getattr(self, f"{name}_sum") / count if count > 0 else nan
        return out
