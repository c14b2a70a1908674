"""A shuffling sampler whose order is a pure function of (seed, epoch), so runs and resumes repeat exactly."""

from collections.abc import Callable, Iterator

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    """Permutes range(n) with a generator seeded by (seed, epoch); `skip` drops the first samples once.

    Under data parallelism rank r of w takes every w-th index of the permutation from r; the permutation
    is first padded with its own head to a multiple of w, so all ranks take equally many steps (DDP needs
    that) and the ranks' union is the whole epoch (w - 1 samples at most seen twice).

    Lightning calls `set_epoch` before each epoch. On resume the callback `ResumeDataPosition` registers
    how many samples of the current epoch were already seen, so the epoch continues where it was.
    """

    def __init__(self, num_samples: int, seed: int = 0, rank: int = 0, world_size: int = 1) -> None:
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in a world of {world_size}")
        self.num_samples = num_samples
        self.seed = seed
        self.rank, self.world_size = rank, world_size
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
        order = torch.randperm(self.num_samples, generator=g).tolist()
        order += order[: len(self) * self.world_size - self.num_samples]
        return iter(order[self.rank :: self.world_size][skip:])

    def __len__(self) -> int:
        return -(-self.num_samples // self.world_size)
