"""Train a model: `python train.py task=<task> [key=value ...]` (see README)."""

import hydra
from omegaconf import DictConfig

from cvnets.cli import entry_point, set_project_root

set_project_root(__file__)


@hydra.main(version_base="1.3", config_path="configs", config_name="train")
@entry_point
def main(cfg: DictConfig) -> float | None:
    from cvnets.pipeline import train

    result = train(cfg)
    metrics = result.get("metrics", {})
    print(f"\noutputs: {result['output_dir']}")
    for key in ("best_checkpoint", "onnx"):
        if result.get(key):
            print(f"  {key}: {result[key]}")
    if metrics:
        print("  test metrics: " + ", ".join(f"{k}={v:.4f}" for k, v in sorted(metrics.items())))
    if result.get("objective") is not None:
        print(f"  best val/{cfg.headline}: {result['objective']:.4f}")
    return result.get("objective")  # what a sweeper optimizes: the best validation headline, never test


if __name__ == "__main__":
    main()
