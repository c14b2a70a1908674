"""The life of a model: train -> test -> export, evaluate a checkpoint or ONNX file, export a checkpoint.

Entry points (train.py, eval.py, export.py) compose a Hydra config and call one function here. Nothing
here knows which task it serves: the task's config names its datasets, model and LightningModule.
"""

import json
import logging
import math
import os
import platform
import sys
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import get_class, instantiate
from lightning.pytorch.utilities.compile import from_compiled, to_uncompiled
from omegaconf import DictConfig, OmegaConf, open_dict
from torch.utils.data import default_collate

from cvnets.callbacks import AtomicCheckpointIO
from cvnets.data import DataModule
from cvnets.data.datamodule import training_threads
from cvnets.distributed import is_rank_zero, prepare_sweep_job, resume_point
from cvnets.errors import ConfigError
from cvnets.export import export_onnx
from cvnets.sweep import OBJECTIVE_FILE
from cvnets.tasks.base import VisionTask, init_weights

log = logging.getLogger("cvnets")


def _plain(node: Any) -> Any:
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def build_datamodule(cfg: DictConfig, model_hparams: dict[str, Any] | None = None) -> DataModule:
    """The configured data; with a trained model's hparams, shaped and labelled the way it expects."""
    overrides: dict[str, Any] = {}
    if model_hparams is not None:
        h, w = model_hparams["image_size"]
        with open_dict(cfg):
            cfg.data.image_size = h if h == w else [h, w]
            if "channels" in cfg.data:
                cfg.data.channels = model_hparams["in_channels"]
        overrides["class_names"] = model_hparams["class_names"]
        options = _plain(cfg.data.get("reader_options")) or {}
        if options:  # what the reader's options say about the input (a digit model's framing) is the model's
            with open_dict(cfg):
                cfg.data.reader_options = {k: model_hparams.get(k, v) for k, v in options.items()}
    elif cfg.data.get("image_size") == "auto":
        _resolve_auto(cfg)
    data = _plain(cfg.data)
    if not isinstance(data, dict) or "_target_" not in data:
        raise ConfigError(
            "data must be a config group choice (e.g. data=digits or data=folder data.root=PATH)"
        )
    return instantiate(dict(data, seed=cfg.seed, **overrides), _recursive_=False)


def share_cores(datamodule: DataModule) -> None:
    """Leave the loader workers their cores: torch in this process takes the ones they leave."""
    threads = training_threads(datamodule.num_workers)
    if threads is not None and threads != torch.get_num_threads():
        log.info(
            "%d loader workers: torch threads %d -> %d",
            datamodule.num_workers,
            torch.get_num_threads(),
            threads,
        )
        torch.set_num_threads(threads)


def task_class(cfg: DictConfig) -> type[VisionTask]:
    target = cfg.module._target_
    try:
        cls = get_class(target)
    except Exception as e:
        raise ConfigError(f"module._target_ {target!r} cannot be imported: {e}") from e
    if not issubclass(cls, VisionTask):
        raise ConfigError(f"module._target_ {target!r} is not a cvnets VisionTask")
    return cls


def build_task(cfg: DictConfig, **shape: Any) -> VisionTask:
    """The task's LightningModule from plain data only (so checkpoints load with weights_only=True).

    `shape`: class_names, in_channels, image_size, mean, std -- from the data, or from a trained model.
    """
    kwargs = _plain(cfg.module)
    kwargs.pop("_target_")
    kwargs.pop("compile", None)  # how to run the task, not part of it (see train)
    return task_class(cfg)(model=_plain(cfg.model), **shape, **kwargs)


def _resolve_auto(cfg: DictConfig) -> None:
    """`data.image_size: auto`: the training split's dataset class chooses the size (and what goes with it)
    from its data, once, into the config, so every split, the model's config and the checkpoint agree."""
    spec = cfg.data.get("train") or cfg.data.get("test")
    resolve = getattr(get_class(spec._target_), "resolve_auto", None) if spec else None
    if resolve is None:
        raise ConfigError(
            f"data.image_size=auto: {spec._target_ if spec else 'this data'} cannot choose its size; "
            "give data.image_size as a number"
        )
    chosen = resolve(**_plain(spec))
    log.info(chosen.pop("why"))
    with open_dict(cfg):
        for key, value in chosen.items():
            cfg.data[key] = value


def data_shape(datamodule: DataModule) -> dict[str, Any]:
    """What a new model must fit: classes, channels, size; one mean/std value serves every channel."""
    c = datamodule.channels
    mean, std = datamodule.mean, datamodule.std
    return {
        "class_names": datamodule.class_names,
        "in_channels": c,
        "image_size": list(datamodule.image_size),
        "mean": mean * c if len(mean) == 1 else mean,
        "std": std * c if len(std) == 1 else std,
    }


def cpu_has_bf16() -> bool:
    """Whether this CPU computes bf16 natively, where bf16 autocast trains faster than fp32.

    On x86 that takes AVX512-BF16 or AMX (Xeons from Cooper Lake on, AMD from Zen 4 on). oneDNN also
    runs bf16 on AVX512 CPUs without them (Skylake to Ice Lake Xeons) by emulation, and on AVX2-only CPUs
    (AMD Zen 2/3, many laptops) with reference kernels: measured 2x and 10x slower than fp32 for a U-Net
    training step (README, Precision). Elsewhere (ARM) oneDNN's own check decides.
    """
    if platform.machine().lower() in ("x86_64", "amd64") and hasattr(torch.cpu, "_is_avx512_bf16_supported"):
        return torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # an unusual build: trust the configured precision
        return True


def trainer_precision(precision: Any, accelerator: Any) -> Any:
    """The configured precision, except where the hardware lacks bf16: 16-mixed on a CUDA GPU before
    Ampere, 32-true on a CPU without bf16 kernels (`cpu_has_bf16`). Each fallback is logged."""
    if not str(precision).startswith("bf16"):
        return precision
    on_cuda = accelerator in ("gpu", "cuda", "auto") and torch.cuda.is_available()
    if on_cuda and not torch.cuda.is_bf16_supported():
        log.warning("this GPU has no bf16: training with precision=16-mixed instead of %s", precision)
        return "16-mixed"
    if not on_cuda and accelerator in ("cpu", "auto", None) and not cpu_has_bf16():
        log.warning(
            "this CPU has no native bf16 (emulated, it runs 2-10x slower than fp32): training with "
            "precision=32-true instead of %s",
            precision,
        )
        return "32-true"
    return precision


def build_trainer(cfg: DictConfig, task: VisionTask) -> L.Trainer:
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c]
    loggers = [instantiate(lg) for lg in (cfg.get("logger") or {}).values() if lg] or False
    precision = trainer_precision(cfg.trainer.get("precision"), cfg.trainer.get("accelerator"))
    return instantiate(
        cfg.trainer, callbacks=callbacks, logger=loggers, plugins=[AtomicCheckpointIO()], precision=precision
    )


def resolve_ckpt_path(value: str | None, cfg: DictConfig) -> str | None:
    """`ckpt_path=last` means the newest `last.ckpt` of this task's runs; anything else must exist."""
    if value in (None, ""):
        return None
    if value == "last":
        runs = Path(cfg.paths.output_root) / cfg.task_name
        found = sorted(runs.glob("*/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise ConfigError(f"ckpt_path=last: no {runs}/*/checkpoints/last.ckpt to resume from")
        return str(found[-1])
    if not Path(value).is_file():
        raise ConfigError(f"ckpt_path {value!r} does not exist")
    return value


def _write_json(data: dict, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    # Undefined metrics (NaN, e.g. recall of a video without motion) are written as null: valid JSON.
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in data.items()}
    tmp.write_text(json.dumps(clean, indent=2, sort_keys=True, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return path


def _stage_metrics(results: list[dict[str, float]], stage: str = "test") -> dict[str, float]:
    """`test/accuracy` -> `accuracy`: the names metrics.json and eval.py share."""
    out = {}
    for key, value in results[0].items() if results else []:
        if key.startswith(f"{stage}/"):
            out[key.removeprefix(f"{stage}/")] = float(value)
    return out


def export_task(task: VisionTask, datamodule: DataModule, path: Path, batch: int = 8) -> Path:
    """Export with the self-check on test samples (the task picks batch and image sizes from them).

    The first `batch` test items are collated as the test loader collates them; element 0 of that batch
    is the graph's input (a Tensor) or its inputs (a tuple/list of Tensors, passed on as a tuple).
    """
    ds = datamodule.dataset("test")
    count = min(batch, len(ds))
    if count < 2:
        raise ConfigError("the export check needs at least 2 test samples")
    collate = getattr(ds, "collate_fn", None) or default_collate
    inputs = collate([ds[i] for i in range(count)])[0]
    if isinstance(inputs, list | tuple):
        inputs = tuple(inputs)
    task = task.cpu().eval().to(memory_format=torch.contiguous_format)
    diffs = export_onnx(task.export_spec(task.export_examples(inputs)), path)
    log.info("exported %s (ONNX Runtime vs PyTorch max abs diff: %s)", path, diffs)
    return path


def train(cfg: DictConfig) -> dict[str, Any]:
    """Fit, test the best checkpoint, export it; returns the test metrics and where things went."""
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    L.seed_everything(cfg.seed, workers=True)
    datamodule = build_datamodule(cfg)  # first: it resolves what the data decides (data.image_size=auto)
    share_cores(datamodule)
    if is_rank_zero():
        (out / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    task = build_task(cfg, **data_shape(datamodule))
    ckpt_path = resolve_ckpt_path(cfg.get("ckpt_path"), cfg)
    if cfg.get("init_from"):
        if ckpt_path is not None:
            raise ConfigError("give ckpt_path (resume a run) or init_from (start a new run from its weights)")
        for note in init_weights(task, cfg.init_from):
            log.warning(note)
    ckpt_path = resume_point(out, ckpt_path)
    trainer = build_trainer(cfg, task)
    prepare_sweep_job(out)
    # torch.compile: Lightning's own wrapping of the steps; undone after fit, so test and export run eager.
    compiled = bool(cfg.module.get("compile"))
    if compiled:
        log.info("module.compile=true: training and evaluation steps run through torch.compile")
    try:
        trainer.fit(
            from_compiled(torch.compile(task)) if compiled else task,
            datamodule=datamodule,
            ckpt_path=ckpt_path,
        )
    except SystemExit as e:  # Lightning exits after Ctrl-C or SIGTERM, once callbacks saved what they save
        saved = out / "checkpoints" / "interrupted.ckpt"
        if trainer.is_global_zero and saved.is_file():
            print(f"\ninterrupted; resume with: python train.py ... ckpt_path={saved}", file=sys.stderr)
        raise SystemExit(e.code or 1) from e  # SIGTERM exits 0 in Lightning: the run did not finish
    finally:
        if compiled:
            to_uncompiled(task)
    best = getattr(trainer.checkpoint_callback, "best_model_path", "") or None
    score = getattr(trainer.checkpoint_callback, "best_model_score", None)
    result: dict[str, Any] = {"output_dir": str(out), "best_checkpoint": best}
    result["objective"] = float(score) if score is not None else None  # what a sweeper optimizes
    if trainer.is_global_zero:
        objective = {"metric": f"val/{cfg.headline}", "mode": cfg.headline_mode, "value": result["objective"]}
        _write_json(objective, out / OBJECTIVE_FILE)
    if cfg.get("test", True):
        # Testing with ckpt_path=best also leaves the best weights in `task` for export.
        metrics = _stage_metrics(trainer.test(task, datamodule=datamodule, ckpt_path=best or None))
        result["metrics"] = metrics
        if trainer.is_global_zero:
            _write_json(metrics, out / "metrics.json")
            result["tables"] = [str(p) for p in task.save_tables(out)]
    elif best:
        task.load_state_dict(torch.load(best, map_location="cpu", weights_only=True)["state_dict"])
    if not trainer.is_global_zero:
        return result
    if cfg.get("export", True):
        result["onnx"] = str(export_task(task, datamodule, out / "model.onnx"))
    result["pictures"] = [str(p) for p in task.save_pictures(out, datamodule)]
    return result


def _model_hparams(cfg: DictConfig) -> tuple[VisionTask, dict[str, Any]]:
    """Load a .ckpt, or wrap a .onnx so the task's own test loop computes the metrics for either."""
    path = resolve_ckpt_path(cfg.get("ckpt_path"), cfg)
    if path is None:
        raise ConfigError(
            "ckpt_path is required: a .ckpt from training or its exported .onnx (or method=NAME for the "
            "classical methods of tasks that have them)"
        )
    cls = task_class(cfg)
    if path.endswith(".onnx"):
        from cvnets.onnx_module import OnnxNet

        net = OnnxNet(path, expected_task=cls.task_name)
        c = net.hparams["in_channels"]
        task = build_task(cfg, **net.hparams, mean=[0.0] * c, std=[1.0] * c)
        task.net = net  # normalization is inside the graph
        return task, {**net.metadata_hparams, **net.hparams}
    task = cls.from_checkpoint(path)
    return task, dict(task.hparams)


def evaluate(cfg: DictConfig) -> dict[str, float]:
    """Test metrics of a checkpoint or ONNX model, or of a classical method (`method=NAME`, for tasks that
    have some), on the task's test split (or a folder)."""
    method = cfg.get("method")
    with open_dict(cfg):  # evaluation reads the test split only
        cfg.data.train = cfg.data.val = None
    if method:
        if cfg.get("ckpt_path"):
            raise ConfigError(f"give ckpt_path or method, not both (got method={method})")
        datamodule = build_datamodule(cfg)
        task = build_task(cfg, **data_shape(datamodule))
        task.use_method(str(method), **(_plain(cfg.get("method_params")) or {}))
    else:
        task, hp = _model_hparams(cfg)
        datamodule = build_datamodule(cfg, hp)
    share_cores(datamodule)
    trainer = instantiate(cfg.trainer, logger=False, callbacks=[])
    metrics = _stage_metrics(trainer.test(task, datamodule=datamodule))
    _write_json(metrics, Path(cfg.metrics_file))
    if trainer.is_global_zero:
        task.save_tables(Path(cfg.paths.output_dir))  # e.g. bgs: videos.csv, one row per video
    if not method and cfg.get("pictures", True) and trainer.is_global_zero:
        task.save_pictures(Path(cfg.paths.output_dir), datamodule)  # e.g. predictions, confusion matrix
    return metrics


def export_checkpoint(cfg: DictConfig) -> Path:
    """Export a .ckpt to ONNX (with the self-check), next to it unless `output` says where."""
    path = resolve_ckpt_path(cfg.get("ckpt_path"), cfg)
    if path is None or not path.endswith(".ckpt"):
        raise ConfigError(f"ckpt_path must be a .ckpt file, got {path!r}")
    task = task_class(cfg).from_checkpoint(path)
    datamodule = build_datamodule(cfg, dict(task.hparams))
    output = Path(cfg.get("output") or Path(path).with_suffix(".onnx"))
    return export_task(task, datamodule, output)


def write_dataset(cfg: DictConfig) -> Path:
    """Write `cfg.n` samples of the configured synthetic split in the layout `data=folder` reads."""
    if cfg.n < 1:
        raise ConfigError(f"n must be >= 1, got {cfg.n}")
    dataset = build_datamodule(cfg).dataset(cfg.split)
    if not hasattr(dataset, "write"):
        raise ConfigError(f"{type(dataset).__name__} cannot be written to disk (it already reads from disk)")
    return dataset.write(Path(cfg.out), int(cfg.n))
