"""Evaluate a .ckpt or .onnx: `python eval.py task=<task> ckpt_path=FILE [data=folder data.root=DIR]`."""

import hydra
from omegaconf import DictConfig

from cvnets.cli import entry_point, set_project_root

set_project_root(__file__)


@hydra.main(version_base="1.3", config_path="configs", config_name="eval")
@entry_point
def main(cfg: DictConfig) -> None:
    from cvnets.pipeline import evaluate

    metrics = evaluate(cfg)
    for key, value in sorted(metrics.items()):
        print(f"{key}: {value:.4f}")
    print(f"metrics written to {cfg.metrics_file}")


if __name__ == "__main__":
    main()
