"""Pure, deterministic sample generators: (seed, split, index) -> numpy sample."""

import numpy as np

SPLITS = {"train": 0, "val": 1, "test": 2}


def sample_rng(seed: int, split: str, index: int) -> np.random.Generator:
    """The random stream of one sample; independent of workers, batch size and process."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {sorted(SPLITS)}, got {split!r}")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, SPLITS[split], index])))
