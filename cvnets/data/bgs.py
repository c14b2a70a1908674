"""Datasets of background subtraction: procedural CDnet-style clips and CDnet 2014 folders on disk.

A sample is one frame judged against the background model (`cvnets.runtime.background`) that ran over
every earlier frame of its video: `((frame, empty, recent), labels, video)` with three float32 (K, 3, H, W)
images in [0, 1], CDnet labels uint8 (K, H, W) and the video index (K,). K is 1 for evaluation, where
every frame of every video comes in order (frames outside the temporal ROI are labelled 85, so they warm
up the background model and the classical methods but are not scored), and `samples_per_clip` for
procedural training, where one clip yields that many frames of its temporal ROI. `collate_fn`
concatenates samples along the first axis.
"""

import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image
from torch.utils.data import Dataset

from cvnets.data.formats import cdnet
from cvnets.data.procedural import ProceduralDataset, frame_size
from cvnets.data.synthetic import SPLITS
from cvnets.data.synthetic.videos import (
    CATEGORIES,
    OUTSIDE_ROI,
    VideoConfig,
    clip_category,
    render_clip,
)
from cvnets.errors import ConfigError, DataError
from cvnets.runtime.background import BackgroundModel

CLASS_NAMES = ("static", "motion")
Batch = tuple[tuple[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor, torch.Tensor]


def _chw(images: Sequence[np.ndarray]) -> torch.Tensor:
    """(K, H, W, 3) uint8 or [0, 1] float -> float32 (K, 3, H, W) in [0, 1]."""
    a = np.stack(images)
    if a.dtype == np.uint8:
        a = a.astype(np.float32) / np.float32(255.0)
    return torch.from_numpy(np.ascontiguousarray(a.transpose(0, 3, 1, 2), dtype=np.float32))


def make_sample(
    frames: Sequence[np.ndarray], backgrounds: Sequence[tuple[np.ndarray, np.ndarray]], labels, video: int
) -> Batch:
    inputs = (_chw(frames), _chw([b[0] for b in backgrounds]), _chw([b[1] for b in backgrounds]))
    return inputs, torch.from_numpy(np.stack(labels)), torch.full((len(frames),), video, dtype=torch.int64)


def collate(samples: Sequence[Batch]) -> Batch:
    """Samples (each with a leading frame axis) -> one batch, concatenated along it."""
    inputs = tuple(torch.cat([s[0][k] for s in samples]) for k in range(3))
    return inputs, torch.cat([s[1] for s in samples]), torch.cat([s[2] for s in samples])


def _check_classes(class_names: Sequence[str] | None) -> list[str]:
    if class_names is not None and list(class_names) != list(CLASS_NAMES):
        raise DataError(f"a background subtraction model has classes {list(CLASS_NAMES)}, got {class_names}")
    return list(CLASS_NAMES)


class _Stream:
    """Background-model inputs for frame t of one video, computed by running the model over frames 0..t.

    Sequential access advances the live model; earlier frames restart from the nearest snapshot (one
    every `every` frames), so random access costs at most `every` model steps and frame reads.
    """

    def __init__(self, read: Callable[[int], np.ndarray], every: int = 32) -> None:
        self.read, self.every = read, every
        self.model, self.next = BackgroundModel(), 0
        self.snapshots: dict[int, BackgroundModel] = {}

    def __call__(self, t: int) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        if t < self.next or t - self.next > self.every:  # restart from the nearest snapshot at or before t
            start = max((k for k in self.snapshots if k <= t), default=0)
            self.model = self.snapshots[start].copy() if start in self.snapshots else BackgroundModel()
            self.next = start
        while True:
            i = self.next
            if i % self.every == 0 and i not in self.snapshots:
                self.snapshots[i] = self.model.copy()
            frame = self.read(i)
            backgrounds = self.model.step(frame)
            self.next = i + 1
            if i == t:
                return frame, backgrounds


class ProceduralVideosDataset(ProceduralDataset):
    """Procedural clips (cvnets.data.synthetic.videos), clip i fixed by (seed, split, i).

    `samples_per_clip` None: every frame of every clip, in order (evaluation); an integer K: item i is K
    frames drawn from the temporal ROI of clip i (training), whose rendering and background model are
    shared by its K frames.
    """

    settings, settings_key, min_size = VideoConfig, "video", 32
    collate_fn = staticmethod(collate)

    def __init__(
        self,
        size: int,
        split: str = "train",
        seed: int = 0,
        image_size: int | Sequence[int] = 128,
        samples_per_clip: int | None = None,
        video: dict | None = None,
        class_names: Sequence[str] | None = None,
        progressive: Sequence[Sequence[Any]] | None = None,
    ) -> None:
        super().__init__(size, split, seed, image_size, video, progressive)
        if progressive and samples_per_clip is None:
            raise ConfigError(
                f"data.{split}.progressive needs data.{split}.samples_per_clip: evaluation reads every "
                "frame of every clip in order, at one frame size"
            )
        if samples_per_clip is not None and not 1 <= samples_per_clip <= self.cfg.frames - self.cfg.warmup:
            raise ConfigError(
                f"data samples_per_clip must be in 1..{self.cfg.frames - self.cfg.warmup} "
                f"(frames - warmup), got {samples_per_clip}"
            )
        self.samples_per_clip = samples_per_clip
        self.class_names = _check_classes(class_names)
        self.video_categories = [clip_category(self.cfg, i) for i in range(size)]
        self.video_names = [f"{c}{i:04d}" for i, c in enumerate(self.video_categories)]
        self._cached: tuple[int, Any, _Stream] | None = None

    def __len__(self) -> int:
        return self.size if self.samples_per_clip else self.size * self.cfg.frames

    def _clip(self, index: int, frames: int | None = None):
        if self._cached is None or self._cached[0] != (index, frames):
            clip = render_clip(self.settings_for(index), self.seed, self.split, index, frames)
            self._cached = ((index, frames), clip, _Stream(clip.frames.__getitem__, every=self.cfg.frames))
        return self._cached[1], self._cached[2]

    def _labels(self, clip, t: int) -> np.ndarray:
        if t < self.cfg.warmup:  # outside the temporal ROI: not scored, not trained on
            return np.full_like(clip.groundtruth[t], OUTSIDE_ROI)
        return clip.groundtruth[t]

    def __getitem__(self, i: int) -> Batch:
        if self.samples_per_clip is None:
            clip_index, t = divmod(i, self.cfg.frames)
            clip, stream = self._clip(clip_index)
            frame, backgrounds = stream(t)
            return make_sample([frame], [backgrounds], [self._labels(clip, t)], clip_index)
        rng = np.random.Generator(
            np.random.PCG64(np.random.SeedSequence([0x5A, self.seed, SPLITS[self.split], i]))
        )
        picked = set(rng.choice(np.arange(self.cfg.warmup, self.cfg.frames), self.samples_per_clip, False))
        last = int(max(picked)) + 1  # no later frame is needed
        clip, stream = self._clip(i, last)
        frames, backgrounds, labels = [], [], []
        for t in range(last):
            frame, bgs = stream(t)
            if t in picked:
                frames.append(frame)
                backgrounds.append(bgs)
                labels.append(clip.groundtruth[t])
        return make_sample(frames, backgrounds, labels, i)

    def write(self, root: Path, n: int) -> Path:
        """Write the first n clips in the CDnet 2014 layout (`<root>/<category>/<video>/...`)."""
        for i in range(min(n, self.size)):
            clip = render_clip(self.settings_for(i), self.seed, self.split, i)
            cdnet.write_video(
                root,
                clip.category,
                self.video_names[i],
                clip.frames,
                clip.groundtruth,
                clip.roi,
                clip.temporal_roi,
                jpeg_quality=95,
            )
        return root


class CDnetDataset(Dataset):
    """A CDnet 2014 folder (`<root>/<category>/<video>/input|groundtruth|ROI.bmp|temporalROI.txt`).

    Evaluation ("all", "test", "val" with `every_frame`): every frame of every video in order. Training:
    the frames inside each video's temporal ROI, each with the background model run up to it (snapshots
    make random access cheap). Videos are split by a stable hash of `<category>/<video>` (80/10/10) unless
    `root` has `train/`, `val/`, `test/` subfolders; "all" takes every video. Frames are read at their
    own size when `image_size` is null (evaluation: any size), else resized.
    """

    channels = 3
    collate_fn = staticmethod(collate)

    def __init__(
        self,
        root: str,
        split: str = "all",
        image_size: int | Sequence[int] | None = None,
        every_frame: bool | None = None,
        class_names: Sequence[str] | None = None,
    ) -> None:
        base = Path(root)
        if split in ("train", "val", "test") and (base / split).is_dir():
            base, filtered = base / split, False
        else:
            filtered = split != "all"
        videos = cdnet.find_videos(base, require_groundtruth=True)
        if filtered:
            videos = [v for v in videos if _split_of(f"{v.category}/{v.name}") == split]
            if not videos:
                raise DataError(
                    f"{root}: no video falls in split {split!r} (videos are split 80/10/10 by name)"
                )
        self.class_names = _check_classes(class_names)
        self.every_frame = split != "train" if every_frame is None else every_frame
        self.videos = videos
        self.video_categories = [v.category for v in videos]
        self.video_names = [f"{v.category}/{v.name}" for v in videos]
        self.items: list[tuple[int, int]] = []
        for k, v in enumerate(videos):
            frames = range(len(v.frames))
            self.items += [(k, t) for t in frames if self.every_frame or v.in_temporal_roi(t)]
        if not self.items:
            raise DataError(f"{root}: no frame to use in split {split!r}")
        self.image_size = frame_size(image_size, 32) if image_size is not None else videos[0].size
        self.resize = image_size is not None
        self._streams: dict[int, _Stream] = {}

    def __len__(self) -> int:
        return len(self.items)

    def batches(self, batch_size: int) -> list[list[int]]:
        """Consecutive items in batches that never mix two videos (their frame sizes may differ)."""
        out: list[list[int]] = []
        for i, (k, _) in enumerate(self.items):
            if not out or len(out[-1]) == batch_size or self.items[out[-1][0]][0] != k:
                out.append([])
            out[-1].append(i)
        return out

    def _read(self, k: int) -> Callable[[int], np.ndarray]:
        video = self.videos[k]

        def read(t: int) -> np.ndarray:
            frame = video.read_frame(t)
            return _resize(frame, self.image_size) if self.resize else frame

        return read

    def __getitem__(self, i: int) -> Batch:
        k, t = self.items[i]
        if k not in self._streams:
            if len(self._streams) >= 4:  # bound memory: drop the oldest video's snapshots
                self._streams.pop(next(iter(self._streams)))
            self._streams[k] = _Stream(self._read(k))
        frame, backgrounds = self._streams[k](t)
        labels = self.videos[k].read_groundtruth(t)
        if self.resize:
            labels = _resize(labels, self.image_size, nearest=True)
        return make_sample([frame], [backgrounds], [labels], k)


def _split_of(name: str) -> str:
    h = zlib.crc32(name.encode()) % 10
    return "train" if h < 8 else ("val" if h == 8 else "test")


def _resize(a: np.ndarray, size: tuple[int, int], nearest: bool = False) -> np.ndarray:
    if a.shape[:2] == size:
        return a
    mode = Image.Resampling.NEAREST if nearest else Image.Resampling.BILINEAR
    return np.asarray(Image.fromarray(a).resize((size[1], size[0]), mode))


__all__ = ["CATEGORIES", "CLASS_NAMES", "CDnetDataset", "ProceduralVideosDataset", "collate", "make_sample"]
