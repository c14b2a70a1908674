"""Predict with an exported model: `python predict.py ckpt_path=model.onnx input=PATH [batch_size=64]`.

Runs on cvnets.runtime alone (numpy, onnxruntime, Pillow), so it works where torch is not installed.
Prints one line per image (detection: per object) and writes predictions.json to the run dir (detection:
in COCO results format; `annotations=COCO.json` takes image and category ids from that file), plus, for
tasks that draw their results (segmentation: `<stem>_classes.png`, `<stem>_overlay.png`; detection:
`<stem>_boxes.png`), pictures under predictions/.
Exits 1 when some input was not a readable image (the others are still predicted) and 2, without a
traceback, on a usage error.
"""

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, MissingMandatoryValue
from PIL import Image

from cvnets.cli import set_project_root
from cvnets.errors import ConfigError, CvnetsError, DataError
from cvnets.runtime import expand_inputs, load_model, read_image
from cvnets.runtime.detection import read_annotations
from cvnets.runtime.images import rgb_frame
from cvnets.runtime.video import VIDEO_SUFFIXES, FrameWriter, frame_rate, read_frames

set_project_root(__file__)  # configs/paths and hydra read it, when Hydra composes the config


@hydra.main(version_base="1.3", config_path="configs", config_name="predict")
def main(cfg: DictConfig) -> None:
    try:
        failures = predict(cfg)
    except MissingMandatoryValue as exc:
        print(
            f"error: {exc.full_key} is required; usage: python predict.py ckpt_path=MODEL.onnx input=PATH",
            file=sys.stderr,
        )
        sys.exit(2)
    except CvnetsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    if failures:
        sys.exit(1)


def predict(cfg: DictConfig) -> int:
    """Predict every input file, print and save the results and pictures; returns how many files failed."""
    ckpt_path = Path(str(cfg.ckpt_path))
    if ckpt_path.suffix.lower() != ".onnx":
        raise ConfigError(
            f"ckpt_path must be a .onnx file produced by training or export, got {str(ckpt_path)!r}"
        )
    batch_size = cfg.batch_size
    if type(batch_size) is not int or batch_size < 1:
        raise ConfigError(f"batch_size must be a positive integer, got {batch_size!r}")
    model = load_model(ckpt_path)
    if model.decoder.stream is not None:  # the model reads videos: the input is one frame sequence
        single = isinstance(cfg.input, str | Path)  # else a list of frame files: input=[a.png,b.png]
        source = Path(str(cfg.input)) if single else [Path(str(p)) for p in cfg.input]
        return predict_sequence(model, source, cfg)
    files = expand_inputs(str(cfg.input))
    annotations = None
    if cfg.get("annotations"):
        if model.decoder.results is None:
            raise ConfigError(
                f"annotations= is for models with a results format (detection), not {model.info.task}"
            )
        annotations = read_annotations(cfg.annotations)

    pictures_dir = Path(cfg.pictures_dir)
    predictions: list[dict[str, Any]] = []
    errors: list[dict[str, str]] = []
    stems: set[str] = set()
    # Read one batch at a time, so memory stays bounded however many files the input names.
    for start in range(0, len(files), batch_size):
        paths, images = [], []
        for path in files[start : start + batch_size]:
            try:
                images.append(read_image(path))
                paths.append(path)
            except DataError as exc:
                print(f"skipped: {exc}", file=sys.stderr)
                errors.append({"file": str(path), "error": str(exc)})
        for path, image, result in zip(paths, images, model.predict(images, batch_size), strict=True):
            for line in model.summarize(result).splitlines():  # detection: one line per object
                print(f"{path}\t{line}")
            # Arrays (a class map) are saved as pictures by `render`; the JSON keeps the rest.
            record = {"file": str(path), **{k: v for k, v in result.items() if not isinstance(v, np.ndarray)}}
            pictures = model.render(result, image)
            if pictures:
                record["files"] = save_pictures(pictures, pictures_dir / unique_stem(path.stem, stems))
            predictions.append(record)

    output_file = Path(cfg.output_file)
    output_file.parent.mkdir(parents=True, exist_ok=True)
    report: Any = {
        "model": str(ckpt_path),
        "task": model.info.task,
        "predictions": predictions,
        "errors": errors,
    }
    if model.decoder.results is not None:  # the field's own format (detection: COCO results)
        report = model.decoder.results(predictions, annotations, model.info)
    output_file.write_text(json.dumps(report, indent=2) + "\n")
    print(f"{len(predictions)} predicted, {len(errors)} failed; wrote {output_file}")
    return len(errors)


def _listed_frames(files: list[Path]) -> Iterator[tuple[str, np.ndarray]]:
    for path in files:
        yield path.stem, rgb_frame(read_image(path))


def predict_sequence(model: Any, source: Path | list[Path], cfg: DictConfig) -> int:
    """Stream a video file, animated GIF, folder of frames or list of frame files through the model in
    order (flow: each consecutive pair).

    Writes each result's pictures and files, numbered from 1 (bgs: `bin000001.png`, CDnet's naming, for
    frame 1; flow: `flow000001.png` and `.flo` for frames 1 -> 2), and an overlay video (`overlay.mp4` for a
    video file, `overlay.gif` otherwise); prints a line per result and the rate.
    """
    if isinstance(source, list):
        missing = [str(p) for p in source if not p.is_file()]
        if missing:
            raise CvnetsError(f"input: no such file {missing[0]}")
        frames, is_video = _listed_frames(source), False
    else:
        if not source.exists():
            raise CvnetsError(f"input {source}: no such file or folder")
        frames = read_frames(source)
        is_video = source.is_file() and source.suffix.lower() in VIDEO_SUFFIXES
    pictures_dir = Path(cfg.pictures_dir)
    pictures_dir.mkdir(parents=True, exist_ok=True)
    overlay_path = pictures_dir / ("overlay.mp4" if is_video else "overlay.gif")
    predictor = model.stream()
    decoder = model.decoder
    records: list[dict[str, Any]] = []
    busy, start, count = 0.0, time.perf_counter(), 0
    with FrameWriter(
        overlay_path, (None if isinstance(source, list) else frame_rate(source)) or 25.0
    ) as writer:
        for count, (name, frame) in enumerate(frames, 1):  # noqa: B007 (count is reported below)
            tick = time.perf_counter()
            result = predictor.apply(frame)
            busy += time.perf_counter() - tick
            if result is None:  # e.g. the first frame of a flow sequence
                continue
            number = len(records) + 1
            files = {}
            for kind, picture in model.render(result, frame).items():
                if kind == "overlay":
                    writer.write(np.asarray(picture))
                    continue
                file = pictures_dir / (
                    f"bin{number:06d}.png" if kind == "mask" else f"{kind}{number:06d}.png"
                )
                picture.save(file)
                files[kind] = str(file)
            if decoder.write is not None:
                files.update(decoder.write(result, pictures_dir, number))
            print(f"{name}\t{model.summarize(result)}")
            json_part = {k: v for k, v in result.items() if not isinstance(v, np.ndarray)}
            records.append({"frame": name, **json_part, "files": files})
    total = time.perf_counter() - start
    n = len(records)
    output_file = Path(cfg.output_file)
    output_file.parent.mkdir(parents=True, exist_ok=True)
    rate = n / busy if busy else None
    report = {
        "model": str(cfg.ckpt_path),
        "task": model.info.task,
        "input": str(source) if not isinstance(source, list) else [str(p) for p in source],
        "overlay": str(overlay_path),
        f"{decoder.unit}_per_second": rate,
        "predictions": records,
        "errors": [],
    }
    output_file.write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"{n} {decoder.unit} from {count} frames: {n / max(busy, 1e-9):.1f} {decoder.unit}/s (model), "
        f"{n / max(total, 1e-9):.1f} {decoder.unit}/s with reading and writing; "
        f"wrote {output_file} and {overlay_path}"
    )
    return 0


def save_pictures(pictures: dict[str, Image.Image], prefix: Path) -> dict[str, str]:
    """Write each picture as `<prefix>_<name>.png`, lossless so class indices survive; paths by name."""
    prefix.parent.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, picture in pictures.items():
        file = prefix.with_name(f"{prefix.name}_{name}.png")
        picture.save(file)
        written[name] = str(file)
    return written


def unique_stem(stem: str, taken: set[str]) -> str:
    """`stem`, or `stem_2`, `stem_3`, ... when an earlier input took it (a.jpg, a.png); added to `taken`."""
    name, number = stem, 1
    while name in taken:
        number += 1
        name = f"{stem}_{number}"
    taken.add(name)
    return name


if __name__ == "__main__":
    main()
