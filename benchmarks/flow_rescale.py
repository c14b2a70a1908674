"""Reading large pairs at the scale their motion asks for (cvnets.runtime.flow.rescaled_flow), measured.

    .venv/bin/python -m benchmarks.flow_rescale outputs/flow/<run>/model.onnx   # ~3 minutes on 2 CPU cores

One exported flow model on pairs larger than its training frames, each read at full size
(`rescale_motion=0`) and rescaled (the model's own `rescale_motion`), with OpenCV DIS medium and Farneback
beside them: scikit-image's real stereo pair at full, 1/2 and 1/4 size (bench extra: scikit-image), and
procedural test pairs at 1x, 1.5x and 2x the training width with the default motions (a fraction of the
width, so larger frames move more pixels) and with smaller ones (as many pixels as in training, half as
many, and Middlebury-like motions of at most ~16 px at 640x480), where reading at full size should win,
and KITTI-shaped road frames (1248x384) with motions up to 100 and 37 px. Last, real textures with exact
small motions: scikit-image's photos (the stereo pair's left view, an indoor scene, among them) each
moved by a random homography whose corners move by up to 2, 5 or 10 px, frame 2 rendered by OpenCV's
bicubic warp with sensor noise; the flow is exact wherever the point stays in view. Middlebury's indoor
pairs move by a few pixels over real textures: where a network trained on procedural textures is least
precise and the classical methods most.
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


def homography_pair(image: np.ndarray, corner_motion: float, rng: np.random.Generator):
    """(frame1, frame2, flow (2, H, W), valid (H, W)): `image` moved by a random homography whose four
    corners move by up to `corner_motion` px; frame 2 is the bicubic warp plus sensor noise (sigma 1.5
    grey levels), so the flow of each frame-1 pixel is exact, valid where it lands inside frame 2."""
    import cv2

    h, w = image.shape[:2]
    src = np.float32([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]])
    angle = rng.uniform(0, 2 * np.pi, 4)
    radius = corner_motion * np.sqrt(rng.uniform(0.25, 1.0, 4))
    dst = src + np.stack([np.cos(angle), np.sin(angle)], 1).astype(np.float32) * radius[:, None]
    m = cv2.getPerspectiveTransform(src, dst.astype(np.float32))
    moved = cv2.warpPerspective(image, m, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    noise = rng.normal(0, 1.5, moved.shape)
    frame2 = np.clip(moved + noise, 0, 255).astype(np.uint8)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    q = np.stack([xs, ys, np.ones_like(xs)], -1) @ m.T
    qx, qy = q[..., 0] / q[..., 2], q[..., 1] / q[..., 2]
    flow = np.stack([qx - xs, qy - ys]).astype(np.float32)
    valid = (qx >= 0) & (qx <= w - 1) & (qy >= 0) & (qy <= h - 1)
    return image, frame2, torch.from_numpy(flow), torch.from_numpy(valid)


def real_textures():
    """scikit-image's RGB photos at 480 px on their longer side, on the 16-px grid: the stereo pair's left
    view (an indoor scene), a cat, a coffee cup, a rocket, an astronaut."""
    import cv2
    from skimage import data

    photos = [data.stereo_motorcycle()[0], data.chelsea(), data.coffee(), data.rocket(), data.astronaut()]
    for photo in photos:
        s = 480 / max(photo.shape[:2])
        h, w = (max(16, round(d * s / 16) * 16) for d in photo.shape[:2])
        yield cv2.resize(np.ascontiguousarray(photo[..., :3]), (w, h), interpolation=cv2.INTER_AREA)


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
    try:
        photos = list(real_textures())
    except ImportError:
        return
    for corner in (2.0, 5.0, 10.0):
        rng = np.random.default_rng(int(corner * 10))
        items = [homography_pair(photo, corner, rng) for photo in photos for _ in range(2)]
        largest = max(float(torch.hypot(*f)[v].max()) for _, _, f, v in items)
        name = f"5 real photos 480 px wide, homography (corners <= {corner:.0f} px, motions <= {largest:.0f})"
        yield name, items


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
