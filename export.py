"""Export a checkpoint to ONNX: `python export.py task=<task> ckpt_path=FILE.ckpt [output=FILE.onnx]`."""

import hydra
from omegaconf import DictConfig

from cvnets.cli import entry_point, set_project_root

set_project_root(__file__)


@hydra.main(version_base="1.3", config_path="configs", config_name="export")
@entry_point
def main(cfg: DictConfig) -> None:
    from cvnets.pipeline import export_checkpoint

    print(f"exported {export_checkpoint(cfg)}")


if __name__ == "__main__":
    main()
