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
    """`size` items of a split, item i fixed by (seed, split, i); `self.cfg` is the generator's settings.

    `progressive` (progressive resizing: Howard's fast.ai schedule, the "progressive learning" of Tan & Le
    2021) renders the split's first items at other frame sizes: [[count, image_size], ...], stages in
    order, the remaining items at `image_size`. `settings_for(i)` is item i's settings; `blocks` the
    stages' item counts, which the training sampler shuffles within and never mixes in one batch.
    """

    channels = 3
    settings: ClassVar[type]  # the generator's settings dataclass: `size=(H, W)` and the key's fields
    settings_key: ClassVar[str]  # where they come from: data.<settings_key>
    min_size: ClassVar[int] = 16
    size_multiple: ClassVar[int] = 1

    def __init__(
        self,
        size: int,
        split: str,
        seed: int,
        image_size: int | Sequence[int],
        settings: dict | None,
        progressive: Sequence[Sequence[Any]] | None = None,
    ) -> None:
        if not isinstance(size, int) or size < 1:
            raise ConfigError(f"data.{split}.size (items of a procedural split) must be >= 1, got {size!r}")
        self.size, self.split, self.seed = size, split, seed
        self.image_size = frame_size(image_size, self.min_size, self.size_multiple)
        self.cfg: Any = self._settings(self.image_size, settings)
        self._stages: list[tuple[int, Any]] = []  # (items, settings) of the stages before image_size
        for stage in progressive or ():
            if (
                not (isinstance(stage, Sequence) and len(stage) == 2 and isinstance(stage[0], int))
                or stage[0] < 1
            ):
                raise ConfigError(
                    f"data.{split}.progressive must be a list of [count >= 1, image_size], got {stage!r}"
                )
            try:
                sized = frame_size(stage[1], self.min_size, self.size_multiple)
            except ConfigError as e:
                raise ConfigError(f"data.{split}.progressive stage {list(stage)}: {e}") from e
            self._stages.append((stage[0], self._settings(sized, settings)))
        held = sum(n for n, _ in self._stages)
        if held >= size:
            raise ConfigError(
                f"data.{split}.progressive stages hold {held} items, so none of the split's {size} "
                f"(data.{split}.size) is left at data.image_size: the stages must hold fewer"
            )

    def _settings(self, image_size: tuple[int, int], settings: dict | None) -> Any:
        try:
            return self.settings(size=image_size, **(settings or {}))
        except (TypeError, ValueError) as e:
            raise ConfigError(f"data.{self.settings_key}: {e}") from e

    def settings_for(self, i: int) -> Any:
        """The generator's settings of item i (its stage's frame size)."""
        for n, cfg in self._stages:
            if i < n:
                return cfg
            i -= n
        return self.cfg

    @property
    def blocks(self) -> list[int] | None:
        """The stages' item counts in order (the last: the items at `image_size`); None without stages."""
        if not self._stages:
            return None
        counts = [n for n, _ in self._stages]
        return [*counts, self.size - sum(counts)]

    def __len__(self) -> int:
        return self.size
