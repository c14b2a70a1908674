"""A shuffling sampler whose order is a pure function of (seed, epoch), so runs and resumes repeat exactly."""

from collections.abc import Callable, Iterator, Sequence

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    """Permutes range(n) with a generator seeded by (seed, epoch); `skip` drops the first samples once.

    Under data parallelism rank r of w takes every w-th index of the permutation from r; the permutation
    is first padded with its own head to a multiple of w, so all ranks take equally many steps (DDP needs
    that) and the ranks' union is the whole epoch (w - 1 samples at most seen twice).

    `blocks` (item counts summing to n) keeps consecutive ranges apart: each is permuted on its own and
    they come in order, every block but the last padded to whole batches of `batch_size` on every rank,
    so no batch mixes two (a dataset's progressive stages, whose frame sizes differ).

    Lightning calls `set_epoch` before each epoch. On resume the callback `ResumeDataPosition` registers
    how many samples of the current epoch were already seen, so the epoch continues where it was.
    """

    def __init__(
        self,
        num_samples: int,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
        blocks: Sequence[int] | None = None,
        batch_size: int = 1,
    ) -> None:
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in a world of {world_size}")
        self.blocks = list(blocks) if blocks else [num_samples]
        if sum(self.blocks) != num_samples or min(self.blocks) < 1:
            raise ValueError(f"blocks {self.blocks} must be positive and sum to {num_samples}")
        self.num_samples = num_samples
        self.seed = seed
        self.rank, self.world_size = rank, world_size
        # what each block is padded to a multiple of: whole batches on every rank, the last whole ranks
        self._units = [world_size * batch_size] * (len(self.blocks) - 1) + [world_size]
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
        order, start = [], 0
        for n, unit in zip(self.blocks, self._units, strict=True):
            block = (torch.randperm(n, generator=g) + start).tolist()
            order += (block * (unit // n + 2))[: -(-n // unit) * unit]  # padded with its own head
            start += n
        return iter(order[self.rank :: self.world_size][skip:])

    def __len__(self) -> int:
        padded = sum(-(-n // unit) * unit for n, unit in zip(self.blocks, self._units, strict=True))
        return padded // self.world_size
