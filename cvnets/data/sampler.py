"""A shuffling sampler whose order is a pure function of (seed, epoch), so runs and resumes repeat exactly."""

from collections.abc import Callable, Iterator

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    """Permutes range(n) with a generator seeded by (seed, epoch); `skip` drops the first samples once.

    Lightning calls `set_epoch` before each epoch. On resume the callback `ResumeDataPosition` registers
    how many samples of the current epoch were already seen, so the epoch continues where it was.
    """

    def __init__(self, num_samples: int, seed: int = 0) -> None:
        self.num_samples = num_samples
        self.seed = seed
        self.epoch = 0
        self._skip: Callable[[], int] | None = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def skip_once(self, num_samples: Callable[[], int]) -> None:
        """Drop the first `num_samples()` indices of the next iteration only."""
        self._skip = num_samples

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
        skip = self._skip() if self._skip else 0
        self._skip = None
        return iter(torch.randperm(self.num_samples, generator=g)[skip:].tolist())

    def __len__(self) -> int:
        return self.num_samples
