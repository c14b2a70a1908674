"""Unit tests of the shared machinery: folder reader, sampler, atomic checkpoints, export check, metrics."""

import platform
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from torch import nn

from cvnets.callbacks import AtomicCheckpointIO
from cvnets.data.classification import ImageFolderDataset
from cvnets.data.sampler import EpochShuffleSampler
from cvnets.errors import CvnetsError, DataError
from cvnets.export import export_onnx
from cvnets.tasks.base import ExportSpec
from cvnets.tasks.classification import ClassificationTask


def make_folder(root, classes=("cat", "dog"), per_class=10, size=(33, 21), mode="RGB"):
    for c in classes:
        (root / c).mkdir(parents=True)
        for i in range(per_class):
            Image.new(mode, size, color=(i * 20, 0, 0) if mode == "RGB" else i * 20).save(
                root / c / f"{i}.png"
            )
    return root


def test_folder_reads_any_size_and_mode(tmp_path):
    make_folder(tmp_path / "a", mode="RGB")
    ds = ImageFolderDataset(str(tmp_path / "a"), split="all", image_size=28, channels=1)
    assert ds.class_names == ["cat", "dog"] and len(ds) == 20
    x, _ = ds[0]
    assert x.shape == (1, 28, 28) and x.dtype == torch.float32 and 0 <= x.min() <= x.max() <= 1
    rgb = ImageFolderDataset(str(tmp_path / "a"), split="all", image_size=32, channels=3)
    assert rgb[0][0].shape == (3, 32, 32)


def test_folder_flat_splits_are_disjoint_and_cover_everything(tmp_path):
    make_folder(tmp_path, per_class=50)
    splits = {
        s: {str(p) for p, _ in ImageFolderDataset(str(tmp_path), split=s).samples}
        for s in ("train", "val", "test")
    }
    assert not (splits["train"] & splits["val"]) and not (splits["train"] & splits["test"])
    assert not (splits["val"] & splits["test"])
    assert sum(map(len, splits.values())) == 100 and len(splits["train"]) > 60


def test_folder_split_subfolders(tmp_path):
    make_folder(tmp_path / "train", per_class=3)
    make_folder(tmp_path / "val", per_class=2)
    assert len(ImageFolderDataset(str(tmp_path), split="train")) == 6
    assert len(ImageFolderDataset(str(tmp_path), split="val")) == 4


def test_folder_matches_model_classes_by_name(tmp_path):
    make_folder(tmp_path, classes=("dog",))
    ds = ImageFolderDataset(str(tmp_path), split="all", class_names=["cat", "dog"])
    assert {y for _, y in ds.samples} == {1}
    with pytest.raises(DataError, match=r"\['dog'\] are not among the model's classes"):
        ImageFolderDataset(str(tmp_path), split="all", class_names=["cat", "bird"])


def test_folder_errors_name_the_file(tmp_path):
    make_folder(tmp_path, per_class=1)
    (tmp_path / "cat" / "broken.png").write_bytes(b"\x89PNG garbage")
    ds = ImageFolderDataset(str(tmp_path), split="all")
    with pytest.raises(DataError, match=r"broken\.png"):
        [ds[i] for i in range(len(ds))]
    with pytest.raises(DataError, match="no class folders"):
        ImageFolderDataset(str(tmp_path / "cat"), split="all")


def test_sampler_is_a_function_of_seed_and_epoch():
    a, b = EpochShuffleSampler(100, seed=3), EpochShuffleSampler(100, seed=3)
    assert list(a) == list(b) and sorted(a) == list(range(100))
    first = list(a)
    a.set_epoch(1)
    assert list(a) != first
    a.set_epoch(0)
    a.skip_once(lambda: 30)
    assert list(a) == first[30:]
    assert list(a) == first  # the skip applies once


def test_sampler_blocks_come_in_order_and_never_share_a_batch():
    """Blocks (a dataset's progressive stages) are shuffled within, in order, and padded to whole batches
    on every rank, so no batch of any rank mixes two; the ranks' union is the epoch."""
    blocks, batch, world = [13, 17, 6], 4, 2
    ranges = [range(0, 13), range(13, 30), range(30, 36)]
    shares = [list(EpochShuffleSampler(36, 5, r, world, blocks, batch)) for r in range(world)]
    assert len({len(s) for s in shares}) == 1 and set().union(*map(set, shares)) == set(range(36))
    for share in shares:
        for k in range(0, len(share), batch):
            assert sum(any(i in r for i in share[k : k + batch]) for r in ranges) == 1, share
        assert [next(b for b, r in enumerate(ranges) if i in r) for i in share] == sorted(
            next(b for b, r in enumerate(ranges) if i in r) for i in share
        )
    with pytest.raises(ValueError, match="sum to 36"):
        EpochShuffleSampler(36, blocks=[13, 17])


def test_atomic_checkpoint_survives_a_failed_save(tmp_path):
    io = AtomicCheckpointIO()
    path = tmp_path / "last.ckpt"
    io.save_checkpoint({"w": torch.ones(3)}, path)
    with pytest.raises(Exception):  # noqa: B017 -- pickling a lambda fails halfway through the write
        io.save_checkpoint({"w": torch.zeros(1000), "bad": lambda: 0}, path)
    assert torch.equal(torch.load(path, weights_only=True)["w"], torch.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["last.ckpt"]


class _Noisy(nn.Module):
    """Differs between runs, so its ONNX export cannot match PyTorch."""

    def forward(self, x):
        return (x.mean(dim=(2, 3)) + torch.rand(x.shape[0], 1),)


def test_export_fails_loudly_on_mismatch(tmp_path):
    x = torch.rand(4, 1, 8, 8)
    spec = ExportSpec(
        _Noisy(), ["out"], {"image": {0: "b"}, "out": {0: "b"}}, {}, lambda a, b: None, [x[:1], x]
    )
    with pytest.raises(CvnetsError, match="differs from PyTorch"):
        export_onnx(spec, tmp_path / "m.onnx")
    assert not list(tmp_path.iterdir())  # nothing half-written


def make_task(**kw):
    return ClassificationTask(
        model={"_target_": "cvnets.models.lenet.LeNet"},
        optimizer={"_target_": "torch.optim.AdamW", "lr": 1e-3},
        class_names=list("abc"),
        in_channels=1,
        image_size=[28, 28],
        mean=[0.5],
        std=[0.5],
        **kw,
    )


def test_accuracy_and_confusion_on_known_predictions():
    task = make_task()
    logits = torch.tensor([[5.0, 0, 0], [0, 5.0, 0], [0, 5.0, 0], [0, 0, 5.0]])
    y = torch.tensor([0, 1, 2, 2])
    task.accuracy["test_"](logits, y)
    task.confusion.update(logits, y)
    task.on_test_epoch_end()
    assert task.accuracy["test_"].compute().item() == pytest.approx(0.75)
    np.testing.assert_array_equal(task.test_confusion, [[1, 0, 0], [0, 1, 0], [0, 1, 1]])


def test_export_parity_classification(tmp_path):
    task = make_task().eval()
    x = torch.rand(5, 1, 28, 28)
    diffs = export_onnx(task.export_spec([x[:1], x]), tmp_path / "m.onnx")
    assert max(diffs.values()) <= 1e-4


def test_batches_do_not_depend_on_worker_count():
    from cvnets.data import DataModule

    ds = {"_target_": "cvnets.data.classification.DigitsDataset", "size": 40, "split": "train"}

    def first_epoch(workers):
        dm = DataModule(train=ds, batch_size=8, num_workers=workers, seed=5)
        return torch.cat([x for x, _ in dm.train_dataloader()])

    assert torch.equal(first_epoch(0), first_epoch(2))


def test_loader_workers_leave_torch_the_cores_they_do_not_take(monkeypatch):
    from cvnets.data import DataModule
    from cvnets.data.datamodule import auto_workers, cores, training_threads
    from cvnets.errors import ConfigError

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert training_threads(0) is None  # no workers: torch's own default
    assert training_threads(1) == max(1, cores() - 1)
    assert training_threads(cores() + 3) == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert training_threads(2) is None  # the user's count stands
    assert auto_workers() == max(0, min(8, cores() - 2))
    assert auto_workers(minimum=9) == 9
    ds = {"_target_": "cvnets.data.classification.DigitsDataset", "size": 40, "split": "train"}
    assert DataModule(train=ds, num_workers="auto", min_workers=3).num_workers >= 3
    assert DataModule(train=ds, num_workers=1, min_workers=3).num_workers == 1  # a count given is kept
    with pytest.raises(ConfigError, match="min_workers"):
        DataModule(train=ds, min_workers=-1)


def test_cached_splits_serve_the_same_batches_within_their_budget():
    from cvnets.data import DataModule
    from cvnets.errors import ConfigError

    ds = {"_target_": "cvnets.data.classification.DigitsDataset", "size": 40, "split": "train"}

    def epochs(**kw):
        dm = DataModule(train=ds, batch_size=8, num_workers=0, seed=5, **kw)
        loader = dm.train_dataloader()
        out = []
        for epoch in range(2):
            loader.sampler.set_epoch(epoch)
            out.append(torch.cat([x for x, _ in loader]))
        return dm.dataset("train"), out

    plain, expected = epochs()
    cached, got = epochs(cache_mb=0.05)  # 50 KiB: 16 of the 40 items (a 3,136-byte digit and its label)
    assert all(torch.equal(a, b) for a, b in zip(expected, got, strict=True))
    assert len(cached._items) == 16 and 16 * 28 * 28 * 4 <= cached.bytes <= 0.05 * 2**20
    assert cached.class_names == plain.class_names and cached.image_size == plain.image_size
    with pytest.raises(ConfigError, match=r"data\.cache_mb must be a number of MiB >= 0"):
        DataModule(train=ds, cache_mb=-1)


def test_bf16_falls_back_to_fp32_on_a_cpu_without_bf16_kernels():
    from cvnets.pipeline import cpu_has_bf16, trainer_precision

    assert trainer_precision("32-true", "cpu") == "32-true"
    assert trainer_precision("16-mixed", "cpu") == "16-mixed"
    for accelerator in ("cpu", "auto") if not torch.cuda.is_available() else ("cpu",):
        expected = "bf16-mixed" if cpu_has_bf16() else "32-true"  # AVX2-only CPUs: reference kernels
        assert trainer_precision("bf16-mixed", accelerator) == expected


@pytest.mark.skipif(
    platform.machine() != "x86_64" or not Path("/proc/cpuinfo").is_file(), reason="reads Linux x86 CPU flags"
)
def test_bf16_is_taken_only_where_the_cpu_has_native_bf16():
    # oneDNN emulates bf16 on AVX512 CPUs without AVX512-BF16 (Skylake to Ice Lake): 2x slower than fp32
    from cvnets.pipeline import cpu_has_bf16

    flags = set(Path("/proc/cpuinfo").read_text().split())
    assert cpu_has_bf16() == bool(flags & {"avx512_bf16", "amx_bf16"})


def test_procedural_datasets_check_their_keys_in_one_place():
    """Every procedural dataset takes its size, frame size and generator settings through
    cvnets.data.procedural: a bad value names its key and what is valid."""
    from cvnets.data.bgs import ProceduralVideosDataset
    from cvnets.data.detection import ShapeBoxesDataset
    from cvnets.data.flow import ProceduralFlowDataset
    from cvnets.data.procedural import frame_size
    from cvnets.data.segmentation import ShapeScenesDataset
    from cvnets.errors import ConfigError

    assert frame_size(40) == (40, 40) and frame_size([32, 64], 32, 32) == (32, 64)
    with pytest.raises(
        ConfigError, match=r"data\.image_size must be .* integers >= 32 that are multiples of 32, got 100"
    ):
        ShapeBoxesDataset(4, image_size=100)
    with pytest.raises(
        ConfigError,
        match=r"data\.image_size must be an integer or \[H, W\] of integers >= 32, got \[24, 64\]",
    ):
        ProceduralVideosDataset(4, image_size=[24, 64])
    with pytest.raises(
        ConfigError, match=r"data\.val\.size \(items of a procedural split\) must be >= 1, got 0"
    ):
        ShapeScenesDataset(0, split="val")
    with pytest.raises(ConfigError, match=r"data\.flow: .*'nope'"):
        ProceduralFlowDataset(2, flow={"nope": 1})
    with pytest.raises(ConfigError, match=r"data\.scene: "):
        ShapeScenesDataset(2, scene={"min_objects": 5, "max_objects": 1})
    with pytest.raises(ConfigError, match=r"data\.train\.progressive stages hold 4 items, .* the split's 4"):
        ProceduralVideosDataset(4, samples_per_clip=2, progressive=[[1, 64], [3, 96]])
    with pytest.raises(
        ConfigError, match=r"data\.train\.progressive must be a list of \[count >= 1, image_size\], got 64"
    ):
        ProceduralVideosDataset(4, samples_per_clip=2, progressive=[64])
    with pytest.raises(ConfigError, match=r"progressive stage \[2, 16\]: data\.image_size .* >= 32, got 16"):
        ProceduralVideosDataset(4, samples_per_clip=2, progressive=[[2, 16]])
    with pytest.raises(ConfigError, match=r"data\.test\.progressive needs data\.test\.samples_per_clip"):
        ProceduralVideosDataset(4, split="test", progressive=[[2, 64]])
    pairs = ProceduralFlowDataset(3, image_size=[64, 96], progressive=[[2, [32, 48]]])
    assert (
        pairs.blocks == [2, 1]
        and pairs[1][0][0].shape[1:] == (32, 48)
        and pairs[2][0][0].shape[1:] == (64, 96)
    )
    scenes = ShapeBoxesDataset(3, image_size=[64, 96], scene={"max_objects": 2})
    assert len(scenes) == 3 and scenes.cfg.size == (64, 96) and scenes.cfg.max_objects == 2
