"""What the datasets share: the frame size they are asked for, and the shape of a procedural dataset.

A procedural dataset renders item i of a split from (seed, split, i) with a generator whose settings are a
dataclass built from one config key (`data.scene`, `data.video`, `data.flow`); a subclass names the class
and the key and renders its items, the checks and their messages are here once.
"""

from collections.abc import Sequence
from typing import Any, ClassVar

from torch.utils.data import Dataset

from cvnets.errors import ConfigError


def frame_size(image_size: int | Sequence[int], minimum: int = 16, multiple: int = 1) -> tuple[int, int]:
    """`data.image_size` (an integer or [H, W]) as (H, W): integers >= `minimum`, divisible by `multiple`."""
    size = (image_size, image_size) if isinstance(image_size, int) else tuple(image_size)
    if len(size) != 2 or not all(isinstance(s, int) and s >= minimum and s % multiple == 0 for s in size):
        need = f"integers >= {minimum}" + (f" that are multiples of {multiple}" if multiple > 1 else "")
        raise ConfigError(f"data.image_size must be an integer or [H, W] of {need}, got {image_size!r}")
    return size


class ProceduralDataset(Dataset):
    """`size` items of a split, item i fixed by (seed, split, i); `self.cfg` is the generator's settings."""

    channels = 3
    settings: ClassVar[type]  # the generator's settings dataclass: `size=(H, W)` and the key's fields
    settings_key: ClassVar[str]  # where they come from: data.<settings_key>
    min_size: ClassVar[int] = 16
    size_multiple: ClassVar[int] = 1

    def __init__(
        self, size: int, split: str, seed: int, image_size: int | Sequence[int], settings: dict | None
    ) -> None:
        if not isinstance(size, int) or size < 1:
            raise ConfigError(f"data.{split}.size (items of a procedural split) must be >= 1, got {size!r}")
        self.size, self.split, self.seed = size, split, seed
        self.image_size = frame_size(image_size, self.min_size, self.size_multiple)
        try:
            self.cfg: Any = self.settings(size=self.image_size, **(settings or {}))
        except (TypeError, ValueError) as e:
            raise ConfigError(f"data.{self.settings_key}: {e}") from e

    def __len__(self) -> int:
        return self.size
