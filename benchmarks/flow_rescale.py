"""Reading large pairs at the scale their motion asks for (cvnets.runtime.flow.rescaled_flow), measured.

    .venv/bin/python -m benchmarks.flow_rescale outputs/flow/<run>/model.onnx   # ~3 minutes on 2 CPU cores

One exported flow model on pairs larger than its training frames, each read at full size
(`rescale_motion=0`) and rescaled (the model's own `rescale_motion`), with OpenCV DIS medium and Farneback
beside them: scikit-image's real stereo pair at full, 1/2 and 1/4 size (bench extra: scikit-image), and
procedural test pairs at 1x, 1.5x and 2x the training width with the default motions (a fraction of the
width, so larger frames move more pixels) and with smaller ones (as many pixels as in training, half as
many, and Middlebury-like motions of at most ~16 px at 640x480), where reading at full size should win,
and KITTI-shaped road frames (1248x384) with motions up to 100 and 37 px.
"""

import sys
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import machine, write_section
from benchmarks.flow import DATA, SIZE, stereo_pair
from cvnets.classical.flow import make_method
from cvnets.data.flow import ProceduralFlowDataset
from cvnets.metrics.flow import per_image
from cvnets.runtime import load_model
from cvnets.runtime.flow import RESCALE_KEY, estimate

PAIRS = 20
METHODS = ("dis_medium", "farneback")


def _chw(flow: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(flow.transpose(2, 0, 1)))[None]


def cases():
    """(name, [(frame1 uint8 HxWx3, frame2, flow (2, H, W), valid (H, W))])."""
    try:
        for scale in (1.0, 0.5, 0.25):
            a, b, gt, valid = stereo_pair(scale)
            name = f"real stereo pair {a.shape[1]}x{a.shape[0]} (motion <= {np.abs(gt).max():.0f} px)"
            yield name, [(a, b, _chw(gt)[0], torch.from_numpy(valid))]
    except ImportError:
        print("scikit-image missing (pip install -e .[bench]): the real pair is skipped", file=sys.stderr)
    h0, w0 = SIZE

    def grid(f: float) -> tuple[int, int]:  # f x the training size, on the 16-px grid
        return round(h0 * f / 16) * 16, round(w0 * f / 16) * 16

    road = (384, 1248)  # KITTI's frame shape, 1242x375, on the 16-px grid
    for hw, share in (
        *((grid(f), 1) for f in (1, 1.5, 2)),
        (grid(2), 0.5),
        (grid(2), 0.25),
        (grid(640 / w0), 1 / 6),
        (road, 0.08 / DATA["flow"]["max_motion"]),
        (road, 0.03 / DATA["flow"]["max_motion"]),
    ):
        motion = DATA["flow"]["max_motion"] * share
        flow_cfg = dict(DATA["flow"], max_motion=motion)
        ds = ProceduralFlowDataset(PAIRS, "test", seed=42, image_size=hw, flow=flow_cfg)
        items = []
        for i in range(PAIRS):
            (a, b), flow, valid, _, _ = ds[i]
            u8 = [(x.permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8) for x in (a, b)]
            items.append((*u8, flow, valid))
        largest = motion * hw[1]
        yield f"procedural {hw[1]}x{hw[0]}, motions <= {largest:.0f} px (tail {2 * largest:.0f})", items


def main(path: str) -> None:
    model = load_model(path)
    motion = float(model.info.props.get(RESCALE_KEY, 0.1))
    readers = {
        "full size": lambda a, b: estimate(model, a, b, rescale_motion=0)["flow"],
        "rescaled": lambda a, b: estimate(model, a, b, rescale_motion=motion)["flow"],
        **{name: make_method(name) for name in METHODS},
    }
    rows = []
    for name, items in cases():
        cells = []
        for reader in readers.values():
            epe, fl, seconds = [], [], 0.0
            for a, b, gt, valid in items:
                start = time.perf_counter()
                flow = reader(a, b)
                seconds += time.perf_counter() - start
                m = per_image(_chw(flow), gt[None], valid[None])
                epe.append(float(m["epe"][0]))
                fl.append(float(m["fl_all"][0]))
            cells.append(f"{np.mean(epe):.2f} ({np.mean(fl):.0%}), {1000 * seconds / len(items):.0f} ms")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
        print(rows[-1], flush=True)
    head = "| pairs (EPE px (Fl-all), time per pair) | " + " | ".join(readers) + " |"
    markdown = "\n".join(
        [
            f"Command: `.venv/bin/python -m benchmarks.flow_rescale {path}` (rescale_motion {motion}, "
            f"trained at {SIZE[1]}x{SIZE[0]}) on {machine()}; procedural rows: {PAIRS} test pairs each.",
            "",
            head,
            "| --- |" + " --- |" * len(readers),
            *rows,
        ]
    )
    write_section("flow_rescale", markdown)


if __name__ == "__main__":
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_file():
        sys.exit("usage: python -m benchmarks.flow_rescale MODEL.onnx (a flow model exported by train.py)")
    main(sys.argv[1])
