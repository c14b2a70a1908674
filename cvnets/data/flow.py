"""Datasets of optical flow: procedural layered pairs and the standard layouts on disk.

A sample is `((image1, image2), flow, valid, occluded, has_occlusion)`: two float32 (3, H, W) frames in
[0, 1], the flow float32 (2, H, W) in pixels from frame 1 to frame 2, bool (H, W) masks of the pixels
with ground truth and of the occluded ones, and whether the occlusion mask is known (bool scalar).
"""

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image
from torch.utils.data import Dataset

from cvnets.data.formats import flow as flow_files
from cvnets.data.formats.images import in_split, split_root
from cvnets.data.procedural import ProceduralDataset, frame_size
from cvnets.data.synthetic.flow import FlowConfig, flow_pair
from cvnets.errors import ConfigError, DataError
from cvnets.runtime.flow import write_flo

Sample = tuple[tuple[torch.Tensor, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]
CLASS_NAMES = ("flow",)  # the task has no classes; one name keeps the shared metadata uniform


def _chw(image: np.ndarray) -> torch.Tensor:
    if image.dtype == np.uint8:
        image = image.astype(np.float32) * np.float32(1 / 255)
    return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32))


def make_sample(a, b, flow, valid, occluded) -> Sample:
    has_occ = occluded is not None
    occ = occluded if has_occ else np.zeros(valid.shape, bool)
    return (
        (_chw(a), _chw(b)),
        torch.from_numpy(np.ascontiguousarray(flow.transpose(2, 0, 1), dtype=np.float32)),
        torch.from_numpy(np.ascontiguousarray(valid)),
        torch.from_numpy(np.ascontiguousarray(occ)),
        torch.tensor(has_occ),
    )


class ProceduralFlowDataset(ProceduralDataset):
    """Procedural pairs (cvnets.data.synthetic.flow); pair i of a split is fixed by (seed, split, i)."""

    settings, settings_key = FlowConfig, "flow"
    class_names = CLASS_NAMES

    def __init__(
        self,
        size: int,
        split: str = "train",
        seed: int = 0,
        image_size: int | Sequence[int] = (96, 128),
        flow: dict | None = None,
        class_names: Sequence[str] | None = None,
        progressive: Sequence[Sequence[Any]] | None = None,
    ) -> None:
        super().__init__(size, split, seed, image_size, flow, progressive)

    def __getitem__(self, i: int) -> Sample:
        p = flow_pair(self.seed, self.split, i, self.settings_for(i))
        return make_sample(p.frame1, p.frame2, p.flow, np.ones(p.occluded.shape, bool), p.occluded)

    def write(self, root: Path, n: int) -> Path:
        """The first n pairs in the FlyingChairs layout (PNG frames) with an occlusion mask each:
        NNNNN_img1.png, NNNNN_img2.png, NNNNN_flow.flo, NNNNN_occ.png (255 = occluded)."""
        root.mkdir(parents=True, exist_ok=True)
        for i in range(min(n, self.size)):
            p = flow_pair(self.seed, self.split, i, self.settings_for(i))
            for name, frame in (("img1", p.frame1), ("img2", p.frame2)):
                Image.fromarray(np.rint(frame * 255).astype(np.uint8)).save(root / f"{i:05d}_{name}.png")
            write_flo(root / f"{i:05d}_flow.flo", p.flow)
            Image.fromarray(p.occluded.astype(np.uint8) * 255).save(root / f"{i:05d}_occ.png")
        return root


class FlowFolderDataset(Dataset):
    """Pairs on disk in a FlyingChairs, Middlebury, Sintel or KITTI 2015 layout (recognised by its files).

    Splits: `root/<split>/` when it exists, else a stable 80/10/10 hash of each pair's name; "all" reads
    everything. Evaluation (val, test, all) reads every pair at its own size (the task pads it); training
    takes a random `image_size` crop (pixels beyond a smaller image are padded and not scored).
    """

    channels = 3
    class_names = CLASS_NAMES

    def __init__(
        self,
        root: str,
        split: str = "train",
        image_size: int | Sequence[int] = (256, 320),
        channels: int = 3,
        sintel_pass: str = "clean",
        class_names: Sequence[str] | None = None,
    ) -> None:
        if channels != 3:
            raise ConfigError(f"flow models take RGB frames: data.channels must be 3, got {channels}")
        if sintel_pass not in ("clean", "final"):
            raise ConfigError(f"data sintel_pass must be 'clean' or 'final', got {sintel_pass!r}")
        folder, filtered = split_root(Path(root), split)
        self.layout, pairs = flow_files.find_pairs(folder, sintel_pass)
        self.pairs = [p for p in pairs if not filtered or in_split(p.key, split)]
        if not self.pairs:
            raise DataError(f"{folder}: no {self.layout} pairs for split {split!r}")
        self.split, self.image_size = split, frame_size(image_size)

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, i: int) -> Sample:
        a, b, flow, valid, occluded = flow_files.read_pair(self.pairs[i])
        if self.split == "train":
            a, b, flow, valid, occluded = self._crop(a, b, flow, valid, occluded)
        return make_sample(a, b, flow, valid, occluded)

    def _crop(self, a, b, flow, valid, occluded):
        h, w = self.image_size
        ph, pw = max(0, h - a.shape[0]), max(0, w - a.shape[1])
        if ph or pw:
            edge = ((0, ph), (0, pw), (0, 0))
            a, b = np.pad(a, edge, mode="edge"), np.pad(b, edge, mode="edge")
            flow = np.pad(flow, edge)
            valid = np.pad(valid, edge[:2])
            occluded = None if occluded is None else np.pad(occluded, edge[:2])
        y = int(torch.randint(0, a.shape[0] - h + 1, ()))
        x = int(torch.randint(0, a.shape[1] - w + 1, ()))
        crop = (slice(y, y + h), slice(x, x + w))
        return a[crop], b[crop], flow[crop], valid[crop], None if occluded is None else occluded[crop]

    def batches(self, batch_size: int) -> list[list[int]]:
        """Batches of pairs whose frames have one size (evaluation runs each pair at its own size)."""
        by_size: dict[tuple[int, int], list[int]] = {}
        for i, p in enumerate(self.pairs):
            try:
                with Image.open(p.image1) as im:
                    by_size.setdefault(im.size, []).append(i)
            except OSError as e:
                raise DataError(f"{p.image1}: not a readable image ({e})") from e
        out = []
        for indices in by_size.values():
            out += [indices[k : k + batch_size] for k in range(0, len(indices), batch_size)]
        return sorted(out)
