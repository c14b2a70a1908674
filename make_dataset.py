"""Write N synthetic samples in the task's on-disk layout, to look at or share:
`python make_dataset.py task=<task> out=DIR [n=100] [split=train]`; `data=folder data.root=DIR` reads it back.
"""

import hydra
from omegaconf import DictConfig

from cvnets.cli import entry_point, set_project_root

set_project_root(__file__)


@hydra.main(version_base="1.3", config_path="configs", config_name="make_dataset")
@entry_point
def main(cfg: DictConfig) -> None:
    from cvnets.pipeline import write_dataset

    print(f"wrote {cfg.n} {cfg.split} samples to {write_dataset(cfg)}")


if __name__ == "__main__":
    main()
