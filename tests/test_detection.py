"""Detection: boxes from rendered masks, the assignment and metric on hand-made cases, the COCO and YOLO
readers and their errors, letterboxing, ONNX against PyTorch, and the whole life of a detector through
the real entry points on a COCO folder of photos of several sizes and modes."""

import json

import numpy as np
import pytest
import torch
from helpers import REPO_ROOT, metrics, run_entry
from PIL import Image
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval
from torchmetrics.detection import MeanAveragePrecision

from cvnets.data.detection import DetectionFolderDataset, ShapeBoxesDataset, collate
from cvnets.data.formats.boxes import read_coco, write_yolo
from cvnets.data.synthetic.config import SceneConfig
from cvnets.data.synthetic.scenes import ObjectSpec, compose
from cvnets.errors import ConfigError, DataError
from cvnets.export import export_onnx
from cvnets.models.yolo import YOLO, task_aligned_assign
from cvnets.models.yolov1 import YOLOv1
from cvnets.runtime import load_model
from cvnets.runtime.images import letterbox, letterbox_params, unletterbox_boxes
from cvnets.tasks.base import ExportSpec
from cvnets.tasks.detection import DetectionTask, _in_image_coordinates, check_detections, select

SMOKE = ("task=detection", "debug=smoke", "data.image_size=64", "model.width=0.125")
# Long enough to find boxes with some confidence (an untrained net scores many overlapping boxes
# alike, and NMS among near-equals is arbitrary); the metric and the graph at the same thresholds. Its
# own learning rate: these 160 steps do not follow the default schedule's (2,250 steps at 0.005).
LOW = (
    "trainer.max_epochs=40",
    "module.optimizer.lr=0.003",
    "module.nms.score_threshold=0.05",
    "module.eval_nms.score_threshold=0.05",
)


def test_boxes_come_from_the_visible_masks():
    cfg = SceneConfig(size=(64, 64), noise=0.0)
    bg = np.full((64, 64, 3), 0.5, np.float32)
    under = ObjectSpec(3, (20.0, 20.0), 12.0, 1.0, 0.0, color=np.full(3, 0.9, np.float32))
    over = ObjectSpec(1, (30.0, 20.0), 10.0, 1.0, 0.0, color=np.full(3, 0.1, np.float32))
    cut = ObjectSpec(1, (62.0, 50.0), 8.0, 1.0, 0.0, color=np.full(3, 0.1, np.float32))
    scene = compose(bg, [under, over, cut], cfg, np.random.default_rng(0))
    for obj in scene.objects:
        ys, xs = np.nonzero(obj.mask)
        assert obj.box == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    occluded, _, border = scene.objects
    assert occluded.box[2] < 32  # the circle on top hides the square's right part: the box shrinks
    assert border.box[2] == 64  # cut by the image border: the box ends there


def test_shape_boxes_dataset_is_deterministic_and_has_empty_images():
    ds = ShapeBoxesDataset(40, "test", image_size=64, scene={"min_objects": 0, "max_objects": 3})
    a, b = ds[3], ds[3]
    assert torch.equal(a[0], b[0]) and torch.equal(a[1]["boxes"], b[1]["boxes"])
    counts = [len(ds[i][1]["boxes"]) for i in range(40)]
    assert 0 in counts and max(counts) > 1
    boxes = torch.cat([ds[i][1]["boxes"] for i in range(40)])
    assert (boxes[:, 2:] > boxes[:, :2]).all() and boxes.min() >= 0 and boxes.max() <= 64


def test_task_aligned_assignment_on_a_hand_made_case():
    # A 4x4 grid of cell centres (stride 8 on a 32x32 image), two true boxes; predictions equal the
    # true box at some cells, so IoU and score decide who is positive.
    ys, xs = torch.meshgrid(torch.arange(4) * 8 + 4.0, torch.arange(4) * 8 + 4.0, indexing="ij")
    anchors = torch.stack([xs, ys], -1).reshape(-1, 2)
    gt = torch.tensor([[[0.0, 0.0, 16.0, 16.0], [8.0, 8.0, 32.0, 32.0]]])
    labels, mask = torch.tensor([[0, 1]]), torch.tensor([[True, True]])
    pred = gt[0, 0].repeat(16, 1)[None].clone()
    pred[0, 10] = gt[0, 1]  # cell (2, 2) predicts the second box exactly
    scores = torch.full((1, 16, 2), 0.5)
    fg, boxes, target = task_aligned_assign(scores, pred, anchors, gt, labels, mask, topk=3)
    inside_first = {0, 1, 4, 5}
    # Positives lie inside their box; cell 5 is inside both and overlaps the first exactly: first box.
    assert set(fg[0].nonzero().flatten().tolist()) <= inside_first | {5, 6, 7, 9, 10, 11, 13, 14, 15}
    assert torch.equal(boxes[0, 5], gt[0, 0]) and target[0, 5, 0] == pytest.approx(1.0)
    assert torch.equal(boxes[0, 10], gt[0, 1]) and target[0, 10, 1] == pytest.approx(1.0)  # best: its IoU
    assert int(fg[0].sum()) <= 6  # top-k 3 per box
    assert (target[0, ~fg[0]] == 0).all()
    empty = task_aligned_assign(scores, pred, anchors, gt[:, :0], labels[:, :0], mask[:, :0])
    assert not empty[0].any()
    # A batch pads the true boxes of its images with zeros; a prediction of zero area against such a pad
    # is 0/0 in box_iou. It must not reach the targets (it made a whole batch's loss NaN in training).
    padded = torch.cat([gt, torch.zeros(1, 1, 4)], 1)
    pad_labels, pad_mask = torch.tensor([[0, 1, 0]]), torch.tensor([[True, True, False]])
    collapsed = pred.clone()
    collapsed[0, 3] = torch.tensor([28.0, 4.0, 28.0, 4.0])  # a point
    fg2, boxes2, target2 = task_aligned_assign(
        scores, collapsed, anchors, padded, pad_labels, pad_mask, topk=3
    )
    assert target2.isfinite().all() and boxes2.isfinite().all()
    assert torch.equal(fg2, fg) and torch.equal(target2, target)  # the pad changes nothing


def test_box_loss_stays_finite_when_a_prediction_collapses_to_a_point():
    """torchvision's CIoU divides by the predicted height: a box of zero height (both side distances at
    bin 0, as tiny objects pull them) gives NaN gradients there, and one NaN step ruins the weights."""
    from torchvision.ops import complete_box_iou_loss

    from cvnets.models.yolo import ciou_loss

    target = torch.tensor([[8.0, 8.0, 12.0, 12.0], [6.0, 6.0, 18.0, 28.0]])
    point = torch.tensor([[10.0, 10.0, 10.0, 10.0], [5.0, 5.0, 20.0, 30.0]], requires_grad=True)
    complete_box_iou_loss(point, target, reduction="none").sum().backward()
    assert point.grad[0].isnan().all()  # the failure this guards against
    guarded = point.detach().clone().requires_grad_()
    loss = ciou_loss(guarded, target)
    loss.sum().backward()
    assert guarded.grad.isfinite().all()
    expected = complete_box_iou_loss(point.detach()[1:], target[1:], reduction="none")
    assert loss[1].item() == pytest.approx(expected.item())  # boxes of real size: torchvision's value


def test_select_keeps_the_best_per_class_and_pads():
    boxes = torch.tensor([[[0, 0, 10, 10], [1, 1, 10, 10], [20, 20, 30, 30]]], dtype=torch.float32)
    scores = torch.tensor([[[0.9, 0.0], [0.8, 0.7], [0.1, 0.6]]])
    dets, n = select(boxes, scores, score_threshold=0.05, iou_threshold=0.5, max_detections=3)
    assert n.tolist() == [3]
    # box 1 is suppressed by box 0 in class 0 but stays in class 1; box 2 in both classes; best 3 kept
    assert dets[0, :, 4].tolist() == pytest.approx([0.9, 0.7, 0.6])
    assert dets[0, :, 5].tolist() == [0, 1, 1]


def test_metric_equals_pycocotools_on_a_hand_made_set(tmp_path):
    gts = [
        {"boxes": torch.tensor([[10.0, 10, 50, 60], [70, 20, 90, 40]]), "labels": torch.tensor([0, 1])},
        {"boxes": torch.tensor([[5.0, 5, 25, 25]]), "labels": torch.tensor([0])},
    ]
    preds = [
        torch.tensor([[12.0, 8, 52, 58, 0.9, 0], [70, 22, 91, 41, 0.8, 1], [0, 0, 30, 30, 0.3, 0]]),
        torch.tensor([[6.0, 4, 24, 27, 0.7, 0], [50, 50, 60, 60, 0.6, 1], [0, 0, 0, 0, 0, 0]]),
    ]
    targets = [dict(g, crowd=torch.zeros(len(g["labels"]), dtype=torch.bool)) for g in gts]
    for t in targets:
        t.update(letterbox=torch.tensor([1.0, 0.0, 0.0]), orig_size=torch.tensor([100, 100]))
    metric = MeanAveragePrecision(iou_type="bbox", backend="pycocotools")
    metric.update(*_in_image_coordinates(torch.stack(preds), torch.tensor([3, 2]), targets))
    got = metric.compute()
    coco = {
        "images": [{"id": i + 1, "width": 100, "height": 100} for i in range(2)],
        "categories": [{"id": 1, "name": "a"}, {"id": 2, "name": "b"}],
        "annotations": [
            {
                "id": 10 * i + j + 1,
                "image_id": i + 1,
                "category_id": int(c) + 1,
                "bbox": [x1, y1, x2 - x1, y2 - y1],
                "area": (x2 - x1) * (y2 - y1),
                "iscrowd": 0,
            }
            for i, g in enumerate(gts)
            for j, ((x1, y1, x2, y2), c) in enumerate(
                zip(g["boxes"].tolist(), g["labels"].tolist(), strict=True)
            )
        ],
    }
    (tmp_path / "gt.json").write_text(json.dumps(coco))
    results = [
        {
            "image_id": i + 1,
            "category_id": int(d[5]) + 1,
            "bbox": [d[0], d[1], d[2] - d[0], d[3] - d[1]],
            "score": d[4],
        }
        for i, (p, k) in enumerate(zip(preds, (3, 2), strict=True))
        for d in p[:k].tolist()
    ]
    ground = COCO(str(tmp_path / "gt.json"))
    ev = COCOeval(ground, ground.loadRes(results), "bbox")
    ev.evaluate(), ev.accumulate(), ev.summarize()
    assert float(got["map"]) == pytest.approx(ev.stats[0], abs=1e-6)
    assert float(got["map_50"]) == pytest.approx(ev.stats[1], abs=1e-6)
    assert float(got["mar_100"]) == pytest.approx(ev.stats[8], abs=1e-6)


def test_letterbox_round_trip():
    rng = np.random.default_rng(0)
    for h, w in ((100, 300), (257, 64), (128, 128), (1, 5)):
        image = Image.fromarray(rng.integers(0, 255, (h, w, 3), dtype=np.uint8))
        array, params = letterbox(image, 3, (128, 128))
        assert array.shape == (3, 128, 128) and params == letterbox_params(h, w, (128, 128))
        box = np.array([[0.1 * w, 0.2 * h, 0.6 * w, 0.9 * h]], np.float32)
        scale, px, py = params
        inside = box * scale + np.array([px, py, px, py])
        assert unletterbox_boxes(inside, params, h, w) == pytest.approx(box, abs=1e-3)


def _write_coco(root, entries, categories=({"id": 1, "name": "cat"},), images=((32, 48),)):
    (root / "images").mkdir(parents=True, exist_ok=True)
    ims = []
    for i, (h, w) in enumerate(images, 1):
        Image.new("RGB", (w, h)).save(root / "images" / f"{i}.png")
        ims.append({"id": i, "file_name": f"{i}.png", "height": h, "width": w})
    anns = [
        dict({"id": k, "image_id": 1, "category_id": 1, "iscrowd": 0}, **e) for k, e in enumerate(entries, 1)
    ]
    (root / "annotations.json").write_text(
        json.dumps({"images": ims, "annotations": anns, "categories": list(categories)})
    )
    return root / "annotations.json"


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"bbox": [40, 0, 20, 10]}, "outside its 48x32 image"),
        ({"bbox": [4, 4, -3, 10]}, "negative size"),
        ({"bbox": [4, 4, 3, 10], "category_id": 7}, "unknown category_id 7"),
        ({"bbox": [4, 4, 3, 10], "image_id": 9}, "unknown image_id 9"),
        ({"bbox": [4, 4, 3]}, "bbox must be [x, y, w, h]"),
    ],
)
def test_coco_reader_names_the_bad_entry(tmp_path, entry, message):
    path = _write_coco(tmp_path, [{"bbox": [1, 1, 5, 5]}, entry])
    with pytest.raises(DataError, match=r"annotation 1 \(id 2\)") as err:
        read_coco(path)
    assert message in str(err.value) and str(path) in str(err.value)


def test_coco_reader_missing_image_and_good_file(tmp_path):
    path = _write_coco(tmp_path, [{"bbox": [1, 2, 5, 6]}, {"bbox": [3, 3, 0, 4]}])
    records, names = read_coco(path)
    assert names == ["cat"] and records[0].boxes.tolist() == [[1, 2, 6, 8]]  # zero-width one dropped
    (tmp_path / "images" / "1.png").unlink()
    with pytest.raises(DataError, match=r"image id 1 \('1.png'\).*does not exist"):
        read_coco(path)


def test_yolo_reader_and_its_errors(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "labels").mkdir()
    Image.new("L", (40, 20)).save(tmp_path / "images" / "a.png")
    Image.new("RGB", (10, 10)).save(tmp_path / "images" / "empty.jpg")
    (tmp_path / "labels" / "a.txt").write_text("1 0.5 0.5 0.5 0.5\n\n0 0.25 0.25 0.1 0.2\n")
    with pytest.raises(DataError, match=r"data\.yaml"):
        DetectionFolderDataset(str(tmp_path), "all", layout="yolo", image_size=64)
    (tmp_path / "data.yaml").write_text("names: [dog, cat]\n")
    ds = DetectionFolderDataset(str(tmp_path), "all", layout="yolo", image_size=64)
    assert ds.class_names == ["dog", "cat"] and len(ds) == 2
    image, target = ds[0]
    assert image.shape == (3, 64, 64) and target["labels"].tolist() == [1, 0]
    # 40x20 letterboxed into 64x64: scale 1.6, padded 16 px above; the first box is x 10..30, y 5..15
    assert target["boxes"][0].tolist() == pytest.approx([16, 24, 48, 40])
    (tmp_path / "labels" / "a.txt").write_text("2 0.5 0.5 0.1 0.1\n")
    with pytest.raises(DataError, match=r"a.txt:1: unknown class 2"):
        DetectionFolderDataset(str(tmp_path), "all", layout="yolo", image_size=64)
    (tmp_path / "labels" / "a.txt").write_text("1 0.5 0.5\n")
    with pytest.raises(DataError, match=r"a.txt:1: expected 'class cx cy w h'"):
        DetectionFolderDataset(str(tmp_path), "all", layout="yolo", image_size=64)


class _Candidates(torch.nn.Module):
    """`select` behind an "image" (N, 1, A, 4 + C): per row two corner numbers, two sizes, C scores."""

    def __init__(self, nms: dict) -> None:
        super().__init__()
        self.nms = nms

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        p = image[:, 0]
        boxes = torch.cat([p[..., :2] * 100, p[..., :2] * 100 + 10 + p[..., 2:4] * 20], -1)
        return select(boxes, p[..., 4:], **self.nms)


def test_exported_nms_serves_any_count_when_traced_on_a_single_detection(tmp_path):
    """The graph is traced on the batch-1 example. A photo with one object in it (the raccoon model)
    once gave a graph whose shapes held that count, and its export check failed on the larger batch."""
    nms = {"score_threshold": 0.25, "iou_threshold": 0.7, "max_detections": 20}
    x = torch.rand(3, 1, 60, 8, generator=torch.Generator().manual_seed(0))
    x[..., 4:] *= 0.2  # no candidate above the threshold ...
    x[0, 0, 7, 5] = 0.9  # ... but one of the first image, the example traced
    x[1:, 0, :30, 4:] += 0.5  # and many of the others, of all classes
    with torch.no_grad():
        ref, counts = _Candidates(nms)(x)
    assert counts.tolist()[0] == 1 and min(counts.tolist()[1:]) > 5
    spec = ExportSpec(
        module=_Candidates(nms),
        output_names=["detections", "num_detections"],
        dynamic_axes={"image": {0: "batch"}, "detections": {0: "batch"}, "num_detections": {0: "batch"}},
        metadata={},
        check=lambda torch_out, ort_out: check_detections(torch_out, ort_out, nms),
        examples=[x[:1], x],
        elementwise=False,
    )
    export_onnx(spec, tmp_path / "m.onnx")  # runs both examples through ONNX Runtime and compares
    import onnxruntime as ort

    out = ort.InferenceSession(str(tmp_path / "m.onnx")).run(None, {"image": x[1:].numpy()})
    assert out[1].tolist() == counts.tolist()[1:]
    np.testing.assert_allclose(out[0], ref[1:].numpy(), atol=1e-5)


@pytest.mark.parametrize(
    "model",
    [
        {"_target_": "cvnets.models.yolo.YOLO", "width": 0.125},
        {"_target_": "cvnets.models.yolov1.YOLOv1", "width": 8},
        {"_target_": "cvnets.models.yolov1.YOLOv1", "width": 8, "input_size": 64, "head": "fc"},
    ],
)
def test_onnx_detections_match_pytorch_at_two_batch_sizes(tmp_path, model):
    torch.manual_seed(0)
    task = DetectionTask(
        model=model,
        optimizer={"_target_": "torch.optim.AdamW", "lr": 1e-3},
        class_names=list("abcde"),
        in_channels=3,
        image_size=[64, 64],
        mean=[0.5] * 3,
        std=[0.25] * 3,
        nms={"score_threshold": 0.003, "iou_threshold": 0.5, "max_detections": 20},
    ).eval()
    with torch.no_grad():  # an untrained net scores many boxes alike; NMS among equals is arbitrary
        for p in task.parameters():
            p.add_(0.05 * torch.randn_like(p))
    x, _ = collate([ShapeBoxesDataset(4, "test", image_size=64)[i] for i in range(4)])
    export_onnx(task.export_spec(task.export_examples(x)), tmp_path / "m.onnx")
    with torch.no_grad():
        ref, counts = task.detect(x, task.nms)
    assert counts.sum() > 0
    onnx = load_model(tmp_path / "m.onnx")
    out = onnx.run(x.numpy())
    assert out["num_detections"].tolist() == counts.tolist()
    found = {tuple(np.round(d, 3)) for d in out["detections"].reshape(-1, 6)}
    assert len(found & {tuple(np.round(d, 3)) for d in ref.reshape(-1, 6).numpy()}) > 0.9 * len(found)


@pytest.mark.parametrize("head, grid", [("fc", 2), ("conv", 4)])  # conv: the stride-16 map of 64 px
def test_model_scales_and_yolov1_loss_is_the_papers(head, grid):
    small, nano = YOLO(3, 2, width=0.5), YOLO(3, 2, width=0.25)
    assert sum(p.numel() for p in small.parameters()) > 3 * sum(p.numel() for p in nano.parameters())
    v1 = YOLOv1(3, 2, grid=2, boxes=1, width=8, input_size=64, head=head)
    out = v1(torch.zeros(1, 3, 64, 64))
    assert out[0].shape == (1, grid, grid, 1, 5)
    side = 64 / grid * 0.8  # a box at the image corner: its centre 0.4 of a cell from cell (0, 0)'s corner
    target = [
        {
            "boxes": torch.tensor([[0.0, 0, side, side]]),
            "labels": torch.tensor([1]),
            "crowd": torch.tensor([False]),
        }
    ]
    _, parts = v1.loss(out, target)
    boxes, probs, _ = out
    p = boxes[0, 0, 0, 0]  # the only predictor of cell (0, 0)
    root = (side / 64) ** 0.5
    coord = ((p[:4] - torch.tensor([0.4, 0.4, root, root])) ** 2).sum()
    assert float(parts["coord"]) == pytest.approx(5 * float(coord), rel=1e-5)
    noobj = (boxes[0, ..., 4] ** 2).sum() - p[4] ** 2
    assert float(parts["noobj"]) == pytest.approx(0.5 * float(noobj), rel=1e-5)
    assert float(parts["class"]) == pytest.approx(
        float(((probs[0, 0, 0] - torch.tensor([0.0, 1.0])) ** 2).sum()), rel=1e-5
    )
    decoded, _ = v1.decode(out)  # cell (0, 0)'s first box: its centre x of a cell from the corner
    cx = float(p[0]) / grid * 64
    assert float(decoded[0, 0, 0] + decoded[0, 0, 2]) / 2 == pytest.approx(cx, rel=1e-5)


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """A COCO folder of 'photos': procedural scenes saved at several sizes, one greyscale, one JPEG, with
    one class ("shape") and objects of at least a quarter of the image, as a user's photos of one kind of
    thing: a smoke-sized run learns to find them on any CPU. With five classes and objects down to 4 px,
    the same 160 steps read mAP 0.0015 on an AVX-512 CPU where an AVX2 one read above 0.05 (their float
    rounding differs, and a barely trained detector's scores sit at the threshold); with these, 0.16-0.26
    over four seeds."""
    root = tmp_path_factory.mktemp("det")
    run_entry(
        "make_dataset.py",
        "task=detection",
        f"out={root}/coco",
        "n=12",
        "data.image_size=64",
        "data.scene.min_scale=0.25",
        root=root,
    )
    ann = json.loads((root / "coco/annotations.json").read_text())
    for a in ann["annotations"]:
        a["category_id"] = 1
    ann["categories"] = [{"id": 1, "name": "shape"}]
    for k, im in enumerate(ann["images"]):
        f = root / "coco/images" / im["file_name"]
        w, h = [(64, 64), (96, 64), (64, 112), (80, 80)][k % 4]
        picture = Image.open(f).resize((w, h))
        picture = picture.convert("L") if k == 1 else picture
        picture.save(f)
        sx, sy = w / im["width"], h / im["height"]
        im.update(width=w, height=h)
        for a in ann["annotations"]:
            if a["image_id"] == im["id"]:
                x, y, bw, bh = a["bbox"]
                a["bbox"] = [x * sx, y * sy, bw * sx, bh * sy]
    (root / "coco/annotations.json").write_text(json.dumps(ann))
    run_entry(
        "train.py",
        *SMOKE,
        *LOW,
        "data=coco",
        f"data.root={root}/coco",
        "data.image_size=64",
        "data.repeat=10",  # the order of photos these 160 steps were set for (LOW)
        "trainer.precision=32-true",  # the same model whether or not the CPU has bf16 kernels
        f"hydra.run.dir={root}/run",
        root=root,
    )
    return root, root / "run"


def test_training_on_a_coco_folder_writes_the_run(photos):
    _, run_dir = photos
    m = metrics(run_dir)
    assert {"map", "map_50", "map_75", "map_small", "mar_100"} <= set(m)
    assert (run_dir / "model.onnx").is_file() and (run_dir / "test_predictions.png").is_file()
    info = load_model(run_dir / "model.onnx").info
    assert json.loads(info.props["cvnets.nms"])["score_threshold"] == 0.05
    assert info.class_names == ("shape",)  # the COCO file's categories, not the procedural scenes' names


def test_eval_ckpt_and_onnx_agree_and_predict_scores_like_eval(photos):
    root, run_dir = photos
    data = ("data=coco", f"data.root={root}/coco")
    got = {}
    for kind, path in (("ckpt", run_dir / "checkpoints/best.ckpt"), ("onnx", run_dir / "model.onnx")):
        out = root / f"m_{kind}.json"
        run_entry(
            "eval.py",
            *SMOKE,
            *LOW,
            *data,
            f"ckpt_path={path}",
            f"metrics_file={out}",
            f"hydra.run.dir={root}/e",
            root=root,
        )
        got[kind] = json.loads(out.read_text())
    assert got["onnx"]["map"] > 0.05  # a model that finds boxes, so the agreements below say something
    assert got["ckpt"]["map"] == pytest.approx(got["onnx"]["map"], abs=1e-3)
    proc = run_entry(
        "predict.py",
        f"ckpt_path={run_dir / 'model.onnx'}",
        f"input={root}/coco/images",
        f"annotations={root}/coco/annotations.json",
        f"hydra.run.dir={root}/p",
        root=root,
    )
    lines = [line.split("\t") for line in proc.stdout.splitlines() if "\t" in line]
    assert lines and all(len(parts) == 4 for parts in lines)  # file, class, score, box
    results = json.loads((root / "p/predictions.json").read_text())
    assert {"image_id", "category_id", "bbox", "score"} == set(results[0])
    assert any((root / "p/predictions").glob("*_boxes.png"))
    ground = COCO(str(root / "coco/annotations.json"))
    ev = COCOeval(ground, ground.loadRes(results), "bbox")
    ev.evaluate(), ev.accumulate(), ev.summarize()
    assert ev.stats[0] == pytest.approx(got["onnx"]["map"], abs=2e-3)


def test_yolov1_trains_through_the_entry_point(tmp_path):
    run_entry(
        "train.py", *SMOKE[:3], "model=yolov1", "model.width=8", f"hydra.run.dir={tmp_path}/r", root=tmp_path
    )
    assert "map" in metrics(tmp_path / "r") and (tmp_path / "r/model.onnx").is_file()


def test_yolo_writer_round_trip_and_split_fallback(tmp_path):
    ds = ShapeBoxesDataset(6, "val", image_size=64)
    samples = [(f"{i}", *ds.sample(i)) for i in range(6)]
    write_yolo(tmp_path / "val", samples, ds.class_names)
    read = DetectionFolderDataset(str(tmp_path), "test", layout="yolo", image_size=64)  # no test/: val/
    assert len(read) == 6 and read.class_names == ds.class_names
    for i in range(6):
        assert read[i][1]["boxes"] == pytest.approx(ds[i][1]["boxes"], abs=1e-3)
        assert torch.equal(read[i][1]["labels"], ds[i][1]["labels"])


def _photos_with_boxes(root, side_px, n=5, size=(480, 640)):
    """n blank photos of `size`, each with four square boxes of side `side_px`."""
    h, w = size
    boxes = [[x, y, side_px, side_px] for x, y in ((5, 5), (w // 2, 5), (5, h // 2), (w // 2, h // 2))]
    _write_coco(root, [], images=[size] * n)
    ann = json.loads((root / "annotations.json").read_text())
    ann["annotations"] = [
        {"id": len(boxes) * i + k + 1, "image_id": i + 1, "category_id": 1, "iscrowd": 0, "bbox": b}
        for i in range(n)
        for k, b in enumerate(boxes)
    ]
    (root / "annotations.json").write_text(json.dumps(ann))


def test_auto_image_size_gives_small_boxes_the_pixels_they_need(tmp_path, monkeypatch):
    """data.image_size=auto: photos of large objects stay at 256 px; boxes 10 px wide in 640 px photos
    (4 px at 256) get the smallest side where they keep 8 px, with fewer passes to train the same pixels."""
    _photos_with_boxes(tmp_path / "large" / "train", 200)
    for split in ("train", "val"):
        _photos_with_boxes(tmp_path / "small" / split, 10)
    large = DetectionFolderDataset(str(tmp_path / "large"), "train", image_size="auto", repeat=10)
    assert large.image_size == (256, 256) and large.repeat == 10
    small = DetectionFolderDataset(str(tmp_path / "small"), "train", image_size="auto", repeat=10)
    assert small.image_size == (512, 512) and small.repeat == 2  # 10 px x 512 / 640 = 8 px; 10 x (256/512)^2
    chosen = DetectionFolderDataset.resolve_auto(str(tmp_path / "small"), "coco", repeat=10)
    assert (chosen["image_size"], chosen["repeat"]) == (512, 2) and "512 px" in chosen["why"]
    # the default config, as train.py builds it: every split and the model's prior see the chosen size
    from hydra import compose, initialize_config_dir

    from cvnets.pipeline import build_datamodule, build_task, data_shape

    monkeypatch.setenv("PROJECT_ROOT", str(tmp_path))
    with initialize_config_dir(str(REPO_ROOT / "configs"), version_base="1.3"):
        cfg = compose(
            "train",
            overrides=[
                "task=detection",
                "data=coco",
                f"data.root={tmp_path / 'small'}",  # data.image_size: auto is data=coco's default
            ],
        )
    datamodule = build_datamodule(cfg)
    assert (cfg.data.image_size, cfg.data.repeat, cfg.model.prior_size) == (512, 7, 512)  # 27 x (256/512)^2
    assert datamodule.dataset("train").image_size == datamodule.dataset("val").image_size == (512, 512)
    assert build_task(cfg, **data_shape(datamodule)).hparams.image_size == [512, 512]


def test_mosaic_tiles_four_photos_with_every_box_on_its_object(tmp_path):
    """Photos of different sizes, one white object each: a mosaic holds four whole boxes, each on white."""
    sizes = ((48, 80), (64, 40), (30, 30), (50, 70))
    _write_coco(tmp_path / "train", [], images=sizes)
    ann = json.loads((tmp_path / "train/annotations.json").read_text())
    for k, (h, w) in enumerate(sizes, 1):
        image = np.zeros((h, w, 3), np.uint8)
        image[h // 4 : 3 * h // 4, w // 3 : w - 4] = 255
        Image.fromarray(image).save(tmp_path / "train" / "images" / f"{k}.png")
        box = [w // 3, h // 4, w - 4 - w // 3, 3 * h // 4 - h // 4]
        ann["annotations"].append({"id": k, "image_id": k, "category_id": 1, "iscrowd": 0, "bbox": box})
    (tmp_path / "train/annotations.json").write_text(json.dumps(ann))
    ds = DetectionFolderDataset(str(tmp_path), "train", image_size=64, mosaic=1.0)
    for seed in range(5):
        torch.manual_seed(seed)
        x, target = ds[seed % 4]
        assert x.shape == (3, 64, 64) and len(target["boxes"]) == 4
        white = x.mean(0) > 0.75
        covered = torch.zeros_like(white)
        for box in target["boxes"].tolist():
            x1, y1, x2, y2 = (round(v) for v in box)
            top, left = max(y1 - 2, 0), max(x1 - 2, 0)
            ys, xs = white[top : y2 + 2, left : x2 + 2].nonzero().unbind(1)
            found = [left + xs.min(), top + ys.min(), left + xs.max() + 1, top + ys.max() + 1]
            assert box == pytest.approx([float(v) for v in found], abs=2)  # the box fits its object
            covered[top : y2 + 2, left : x2 + 2] = True
        assert not (white & ~covered).any()  # and every object has its box
    with pytest.raises(ConfigError, match=r"data\.mosaic"):
        DetectionFolderDataset(str(tmp_path), "train", image_size=64, mosaic=1.5)


def test_augmentation_keeps_boxes_on_their_objects(tmp_path):
    image = np.zeros((48, 80, 3), np.uint8)
    image[10:30, 20:50] = 255  # one white object, box x 20..50, y 10..30
    _write_coco(tmp_path / "train", [{"bbox": [20, 10, 30, 20]}], images=((48, 80),))
    Image.fromarray(image).save(tmp_path / "train" / "images" / "1.png")
    ds = DetectionFolderDataset(str(tmp_path), "train", image_size=64, augment=True)
    moved = 0
    for seed in range(12):
        torch.manual_seed(seed)
        x, target = ds[0]
        gray = x.mean(0)
        white = (gray > 0.75 * gray.max()).nonzero()
        if not len(target["boxes"]):
            continue  # the object left the picture, and its box with it
        (x1, y1, x2, y2), ys, xs = target["boxes"][0].tolist(), white[:, 0], white[:, 1]
        found = [xs.min().item(), ys.min().item(), xs.max().item() + 1, ys.max().item() + 1]
        assert [x1, y1, x2, y2] == pytest.approx(found, abs=2)
        moved += abs(x1 - 16) > 2  # letterboxed alone: x 16..40 (scale 0.8, no side padding)
    assert moved >= 6
