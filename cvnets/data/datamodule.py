"""One LightningDataModule for every task: it builds the train/val/test datasets its config names."""

import os
from collections.abc import Mapping, Sequence
from typing import Any

import lightning as L
from hydra.utils import instantiate
from torch.utils.data import DataLoader, Dataset

from cvnets.data.cache import CachedDataset
from cvnets.data.sampler import EpochShuffleSampler
from cvnets.distributed import shard
from cvnets.errors import ConfigError


def cores() -> int:
    """CPU cores this process may run on: its affinity (a cluster job's share, not the whole node)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def auto_workers(minimum: int = 0) -> int:
    """Loader processes worth having: cores - 2 (up to 8), leaving 2 cores to training, and at least
    `minimum`. Where making a batch costs less than training on it, none on a 2-core machine beats sharing
    its cores (docs/BENCHMARKS.md); a data config whose generator costs more asks for a minimum."""
    return max(minimum, min(8, cores() - 2))


def training_threads(workers: int) -> int | None:
    """Torch threads for the training process beside `workers` loader processes: the cores they leave, at
    least one, so the two do not fight over the same cores (docs/BENCHMARKS.md, background subtraction).
    None (keep torch's default) without workers, or where OMP_NUM_THREADS sets the count already."""
    if workers == 0 or "OMP_NUM_THREADS" in os.environ:
        return None
    return max(1, cores() - workers)


class DataModule(L.LightningDataModule):
    """Instantiates each split's dataset config lazily and serves deterministic loaders.

    Every dataset takes `class_names` (None: its own), so a model's classes can be matched by name to a
    dataset it was not trained on, and `reader_options` as further keyword arguments (a task's folder
    reader may have its own). Datasets expose `class_names`, `channels` and `image_size`. `cache_mb` > 0
    keeps the items each split has served in memory, up to that many MiB per split (cvnets.data.cache):
    for datasets whose item i never changes and that are read for several epochs.
    """

    def __init__(
        self,
        train: dict | None = None,
        val: dict | None = None,
        test: dict | None = None,
        batch_size: int = 64,
        num_workers: int | str = "auto",
        min_workers: int = 0,
        seed: int = 0,
        class_names: Sequence[str] | None = None,
        reader_options: Mapping[str, Any] | None = None,
        mean: Sequence[float] = (0.5,),
        std: Sequence[float] = (0.5,),
        pin_memory: bool = False,
        cache_mb: float = 0,
        **_: Any,
    ) -> None:
        super().__init__()
        if not isinstance(batch_size, int) or batch_size < 1:
            raise ConfigError(f"data.batch_size must be a positive integer, got {batch_size!r}")
        if isinstance(min_workers, bool) or not isinstance(min_workers, int) or min_workers < 0:
            raise ConfigError(f"data.min_workers must be an integer >= 0, got {min_workers!r}")
        if num_workers == "auto":
            num_workers = auto_workers(min_workers)
        if not isinstance(num_workers, int) or num_workers < 0:
            raise ConfigError(f"data.num_workers must be an integer >= 0 or 'auto', got {num_workers!r}")
        if isinstance(cache_mb, bool) or not isinstance(cache_mb, int | float) or cache_mb < 0:
            raise ConfigError(f"data.cache_mb must be a number of MiB >= 0 (0: no cache), got {cache_mb!r}")
        if len(mean) != len(std) or any(s <= 0 for s in std):
            raise ConfigError(f"data.mean and data.std need equal lengths and std > 0, got {mean} / {std}")
        self.configs = {"train": train, "val": val, "test": test}
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.seed = seed
        self.pin_memory = pin_memory  # page-locked batches: faster host-to-GPU copies (trainer=gpu)
        self.cache_mb = cache_mb
        self.mean, self.std = list(mean), list(std)
        self._class_names = list(class_names) if class_names is not None else None
        self._reader_options = dict(reader_options or {})
        self._datasets: dict[str, Dataset] = {}

    def dataset(self, split: str) -> Dataset:
        """The dataset of one split, built on first use."""
        if split not in self._datasets:
            cfg = self.configs.get(split)
            if cfg is None:
                raise ConfigError(f"data.{split} is not configured; this data config has no {split} split")
            ds = instantiate(cfg, class_names=self._class_names, **self._reader_options)
            self._datasets[split] = CachedDataset(ds, self.cache_mb) if self.cache_mb else ds
        return self._datasets[split]

    def _any_dataset(self) -> Dataset:
        split = next(s for s in ("train", "test", "val") if self.configs.get(s) is not None)
        return self.dataset(split)

    @property
    def class_names(self) -> list[str]:
        return list(self._any_dataset().class_names)

    @property
    def channels(self) -> int:
        return self._any_dataset().channels

    @property
    def image_size(self) -> tuple[int, int]:
        return tuple(self._any_dataset().image_size)

    def _rank(self) -> tuple[int, int]:
        trainer = getattr(self, "trainer", None)
        return (trainer.global_rank, trainer.world_size) if trainer is not None else (0, 1)

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        """This rank's loader: training shards of equal length (DDP needs equal step counts), evaluation
        shards that are disjoint and cover the split once (see cvnets.distributed.shard)."""
        ds = self.dataset(split)
        rank, world = self._rank()
        common = {
            "num_workers": self.num_workers,
            "persistent_workers": self.num_workers > 0,
            "pin_memory": self.pin_memory,
            "collate_fn": getattr(ds, "collate_fn", None),
        }
        if not shuffle and hasattr(ds, "batches"):  # e.g. videos of different sizes: never mixed in a batch
            batches = ds.batches(self.batch_size)
            return DataLoader(
                ds, batch_sampler=[batches[i] for i in shard(len(batches), rank, world)], **common
            )
        if shuffle:
            sampler = EpochShuffleSampler(
                len(ds), self.seed, rank, world, getattr(ds, "blocks", None), self.batch_size
            )
        else:
            sampler = shard(len(ds), rank, world)
        return DataLoader(ds, batch_size=self.batch_size, sampler=sampler, **common)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)
