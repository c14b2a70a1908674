"""Background subtraction data: procedural clips, their CDnet labels, one background rule everywhere."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

import cvnets.runtime.background as background_rule
from cvnets.data.bgs import CDnetDataset, ProceduralVideosDataset, collate
from cvnets.data.synthetic.shapes import ObjectSpec, object_mask
from cvnets.data.synthetic.trees import random_tree
from cvnets.data.synthetic.videos import CATEGORIES, MOTION, OUTSIDE_ROI, SHADOW, VideoConfig, render_clip
from cvnets.data.synthetic.walkers import gait_phases, parts, random_walker
from cvnets.errors import ConfigError
from cvnets.models import Normalize
from cvnets.models.unet import UNet
from cvnets.runtime.background import EMPTY_FRAMES, BackgroundModel
from cvnets.runtime.video import read_frames
from cvnets.tasks.bgs import StackedInputs, box_max

SMALL = VideoConfig(size=(64, 80), frames=20, warmup=6)
LABELS = {0, 50, 85, 170, 255}


@pytest.fixture(scope="module")
def clips():
    return [render_clip(SMALL, 3, "test", i) for i in range(len(CATEGORIES))]


def test_clip_format_and_labels(clips):
    for clip in clips:
        assert len(clip.frames) == len(clip.groundtruth) == SMALL.frames
        for frame, gt in zip(clip.frames, clip.groundtruth, strict=True):
            assert frame.shape == (64, 80, 3) and frame.dtype == np.uint8
            assert gt.shape == (64, 80) and gt.dtype == np.uint8
            assert set(np.unique(gt).tolist()) <= LABELS
        assert clip.temporal_roi == (SMALL.warmup + 1, SMALL.frames)
        assert clip.roi.shape == (64, 80) and clip.roi.mean() > 0.7
        assert np.all(np.stack(clip.groundtruth)[:, ~clip.roi] == OUTSIDE_ROI)


def test_every_category_in_turn_and_deterministic(clips):
    assert [c.category for c in clips] == list(CATEGORIES)
    again = render_clip(SMALL, 3, "test", 4)
    assert all(np.array_equal(a, b) for a, b in zip(again.frames, clips[4].frames, strict=True))
    other_split = render_clip(SMALL, 3, "train", 4)
    assert not np.array_equal(other_split.frames[0], clips[4].frames[0])  # different scenes per split
    first = render_clip(SMALL, 3, "test", 4, frames=5)  # what a training sample renders: the same frames
    assert len(first.frames) == 5 and first.temporal_roi == clips[4].temporal_roi
    for part in ("frames", "groundtruth"):
        assert all(
            np.array_equal(a, b)
            for a, b in zip(getattr(first, part), getattr(clips[4], part)[:5], strict=True)
        )
    with pytest.raises(ValueError, match=r"frames must be in 1\.\."):
        render_clip(SMALL, 3, "test", 4, frames=SMALL.frames + 1)


def test_category_settings_show(clips):
    by = {c.category: c for c in clips}
    thermal = np.stack(by["thermal"].frames).astype(int)
    assert np.abs(thermal[..., 0] - thermal[..., 1]).mean() < 2  # one channel, replicated (JPEG noise)
    brightness = {c.category: np.median(np.stack(c.frames)) for c in clips}
    night = brightness.pop("nightVideos")
    assert night < 0.8 * np.mean(list(brightness.values()))  # darker than the day scenes
    assert any((g == SHADOW).any() for g in by["shadow"].groundtruth)
    assert all(not (g == SHADOW).any() for g in by["baseline"].groundtruth)
    # there is motion to score in the temporal ROI of most clips at this tiny size
    scored = [any((g == MOTION).any() for g in c.groundtruth[SMALL.warmup :]) for c in clips]
    assert sum(scored) >= 7


def test_every_clip_has_activity_in_its_temporal_roi():
    # CDnet's temporal ROIs hold activity; a clip whose objects only arrive at the end (or creep in at the
    # border) would be scored on noise alone. The first object enters as the ROI begins, in full view soon.
    cfg = VideoConfig(size=(128, 128), frames=48, warmup=16)
    for i in range(len(CATEGORIES)):
        gt = np.stack(render_clip(cfg, 1, "test", i).groundtruth[cfg.warmup :])
        assert (gt == MOTION).any((1, 2)).mean() >= 0.7, CATEGORIES[i]


def test_night_headlights_are_part_of_their_vehicle():
    # Headlights sit on the vehicle and move with it, so they are motion with it; the light they throw on the
    # street ahead is not an object. The saturated pixels of night frames are the lamps' cores.
    cfg = VideoConfig(size=(96, 96), frames=24, warmup=8)
    night = CATEGORIES.index("nightVideos")
    lit_clips = 0
    for i in range(night, 60, len(CATEGORIES)):
        clip = render_clip(cfg, 1, "test", i)
        frames, gt = np.stack(clip.frames[cfg.warmup :]), np.stack(clip.groundtruth[cfg.warmup :])
        lit = (frames.min(-1) >= 250) & (gt != OUTSIDE_ROI)
        if lit.sum() >= 50:
            lit_clips += 1
            assert np.isin(gt[lit], (170, MOTION)).mean() > 0.97, i
    assert lit_clips >= 3


def _figure(spec, heading, phase):
    mask = np.zeros((80, 80), bool)
    for part in parts(random_walker(np.random.default_rng(0), spec), (40.0, 40.0), heading, phase):
        mask |= object_mask(part, (80, 80))
    return mask


def test_walkers_are_upright_and_their_legs_part_as_they_walk():
    spec = ObjectSpec(1, (40.0, 40.0), 30.0, 1.0, 0.0)  # a figure 60 px tall
    ys, xs = np.nonzero(_figure(spec, (1.0, 0.0), 0.0))  # mid-step, the legs pass each other
    assert 55 <= ys.max() - ys.min() + 1 <= 62  # as tall as the spec says
    assert (xs.max() - xs.min() + 1) < 0.4 * (ys.max() - ys.min() + 1)  # and thin
    stride = _figure(spec, (1.0, 0.0), np.pi / 2)  # walking across the image, legs at full swing
    bottom = np.nonzero(stride.any(1))[0].max()
    feet = stride[bottom - 8 : bottom]  # the shins: two legs with background between them
    runs = np.diff(np.concatenate([[0], feet.any(0).astype(int), [0]]))
    starts, ends = np.nonzero(runs == 1)[0], np.nonzero(runs == -1)[0]
    assert len(starts) == 2 and starts[1] - ends[0] >= 12  # a gap of a fifth of the height between them
    facing = _figure(spec, (0.0, 1.0), np.pi / 2)  # walking towards the camera: the legs stay together
    bottom = np.nonzero(facing.any(1))[0].max()
    assert facing[bottom - 8 : bottom].any(0).sum() < feet.any(0).sum()
    # the gait advances with the distance travelled, not with time: standing still, it does not
    walker = random_walker(np.random.default_rng(1), spec)
    centers = np.array([[0, 0], [3, 0], [3, 0], [3, 0], [9, 0]], np.float32)
    phases = gait_phases(walker, centers)
    assert phases[1] == phases[2] == phases[3] < phases[4]


def test_walkers_in_clips_are_labelled_as_motion():
    cfg = VideoConfig(size=(128, 128), frames=48, warmup=16, walkers=1.0, categories=("baseline",))
    plain = VideoConfig(size=(128, 128), frames=48, warmup=16, walkers=0.0, categories=("baseline",))
    thin = []
    for c in (cfg, plain):
        gt = np.stack(render_clip(c, 1, "test", 0).groundtruth[c.warmup :])
        motion = (gt == MOTION) | (gt == 170)
        assert motion.any((1, 2)).mean() >= 0.7
        # moving regions of pedestrians are thin: more of their pixels lie on the unknown border band
        thin.append((gt == 170).sum() / max(1, motion.sum()))
    assert thin[0] > thin[1]
    with pytest.raises(ValueError, match="walkers"):
        VideoConfig(walkers=1.5)


def test_trees_sway_their_branches_within_the_crown():
    rng = np.random.default_rng(0)
    background, tree = random_tree(rng, np.full((96, 96, 3), 0.3, np.float32), 96)
    branches, crown = tree.branches, tree.crown
    assert background.shape == (96, 96, 3) and background.dtype == np.float32
    assert branches.min() >= 0 and np.all(branches <= crown + 1e-6)  # thin structures, only in the crown
    assert 0.02 < (branches > 0.5).mean() < (crown > 0.5).mean()  # with sky between them
    assert tree.colour.max() < 0.4  # dark against the sky
    offsets = np.stack([tree.sway(t)[0] for t in range(24)])
    still = crown == 0
    assert still.any() and np.all(offsets[:, still] == 0)  # the scene beyond the crown holds
    assert np.abs(offsets).max() <= 1.5 * tree.sway_amp + tree.part_amp + 1e-4
    assert np.ptp(offsets, 0).max() > 1.0  # the branches move by more than a pixel over the clip
    # the knob: every dynamic region a tree, or none (the generator as it was before trees)
    clips = [
        render_clip(
            VideoConfig(size=(64, 80), frames=8, warmup=2, trees=t, categories=("dynamicBackground",)),
            3,
            "test",
            0,
        )
        for t in (0.0, 1.0)
    ]
    assert not np.array_equal(clips[0].frames[4], clips[1].frames[4])
    with pytest.raises(ValueError, match="trees is a share"):
        VideoConfig(trees=1.5)


def test_sun_changes_the_light_locally_and_it_stays_background():
    spreads = []
    for sun in (1.0, 0.0):
        cfg = VideoConfig(size=(96, 96), frames=48, warmup=16, sun=sun, walkers=0.0, categories=("baseline",))
        spread = []
        for i in range(6):
            clip = render_clip(cfg, 2, "test", i)
            # four frames averaged at each end, so sensor noise does not hide what the light does
            first, last = (
                np.mean(np.asarray(clip.frames[a:b], np.float32), (0, 3)) for a, b in ((16, 20), (44, 48))
            )
            static = np.all([g == 0 for g in clip.groundtruth[16:20] + clip.groundtruth[44:48]], 0)
            change = (last - first)[static]
            spread.append(np.percentile(change, 95) - np.percentile(change, 5))  # local, not global
        spreads.append(np.median(spread))
    assert spreads[0] > 2 * spreads[1] and spreads[0] > 15  # grey levels, on pixels labelled static


def test_training_items_and_collate():
    ds = ProceduralVideosDataset(3, "train", 0, (64, 80), samples_per_clip=5, video=dict(frames=20, warmup=6))
    (f, e, r), y, v = collate([ds[0], ds[1]])
    assert f.shape == e.shape == r.shape == (10, 3, 64, 80) and f.dtype == torch.float32
    assert y.shape == (10, 64, 80) and y.dtype == torch.uint8 and v.tolist() == [0] * 5 + [1] * 5
    assert 0 <= float(f.min()) and float(f.max()) <= 1
    (f2, *_), *_ = ds[0]
    assert torch.equal(f2, f[:5])
    with pytest.raises(ConfigError, match="samples_per_clip"):
        ProceduralVideosDataset(3, "train", 0, 64, samples_per_clip=50, video=dict(frames=20, warmup=6))


def test_training_batches_do_not_depend_on_loader_workers():
    from cvnets.data import DataModule

    ds = {
        "_target_": "cvnets.data.bgs.ProceduralVideosDataset",
        **dict(size=4, split="train", seed=0, image_size=(64, 80), samples_per_clip=3),
        "video": dict(frames=12, warmup=4),
    }

    def epoch(workers):
        loader = DataModule(train=ds, batch_size=2, num_workers=workers, seed=5).train_dataloader()
        return [torch.cat([f, e, r, y[:, None].float()], 1) for (f, e, r), y, _ in loader]

    assert all(torch.equal(a, b) for a, b in zip(epoch(0), epoch(2), strict=True))


def test_progressive_stages_render_the_first_clips_smaller_and_train_on_them_first():
    from cvnets.data import DataModule

    common = dict(split="train", seed=0, samples_per_clip=2, video=dict(frames=10, warmup=4))
    ds = ProceduralVideosDataset(5, image_size=(64, 80), progressive=[[3, 32]], **common)
    assert ds.blocks == [3, 2]
    small, full = (
        ProceduralVideosDataset(5, image_size=32, **common),
        ProceduralVideosDataset(5, image_size=(64, 80), **common),
    )
    assert torch.equal(ds[1][0][0], small[1][0][0]) and torch.equal(ds[4][0][0], full[4][0][0])
    loader = DataModule(
        train={
            "_target_": "cvnets.data.bgs.ProceduralVideosDataset",
            "size": 5,
            "image_size": [64, 80],
            "progressive": [[3, 32]],
            **common,
        },
        batch_size=2,
        num_workers=0,
        seed=5,
    ).train_dataloader()
    shapes = [tuple(f.shape[2:]) for (f, _, _), _, _ in loader]
    assert shapes == [(32, 32), (32, 32), (64, 80)]  # 3 clips padded to 2 whole batches, then the rest


def _runtime_backgrounds(frames):
    model = BackgroundModel()
    return [model.step(f) for f in frames]


def test_eval_items_stream_every_frame_with_the_runtime_rule():
    ds = ProceduralVideosDataset(2, "val", 1, (64, 80), video=dict(frames=20, warmup=6))
    assert len(ds) == 40 and ds.video_categories == list(CATEGORIES[:2])
    clip = render_clip(ds.cfg, 1, "val", 1)
    expected = _runtime_backgrounds(clip.frames)
    for t in (0, 5, 6, 19):  # in order, as the test loader asks
        (f, e, r), y, v = ds[20 + t]
        assert v.tolist() == [1]
        assert np.array_equal(f[0].permute(1, 2, 0).numpy(), clip.frames[t] / np.float32(255))
        assert np.array_equal(e[0].permute(1, 2, 0).numpy(), expected[t][0])
        assert np.array_equal(r[0].permute(1, 2, 0).numpy(), expected[t][1])
        assert (y == OUTSIDE_ROI).all() == (t < 6)  # warm-up frames are not scored
    (_, e_again, _), _, _ = ds[20 + 5]  # going back restarts the stream: same answer
    assert np.array_equal(e_again[0].permute(1, 2, 0).numpy(), expected[5][0])


def test_cdnet_folder_reader_agrees_with_the_runtime_on_the_same_files(tmp_path):
    ds = ProceduralVideosDataset(2, "test", 0, (64, 80), video=dict(frames=20, warmup=6))
    ds.write(tmp_path, 2)
    folder = CDnetDataset(str(tmp_path), split="all")
    assert folder.video_categories == ["baseline", "dynamicBackground"]
    assert len(folder) == 40  # every frame, in order
    video = tmp_path / "dynamicBackground" / "dynamicBackground0001" / "input"
    frames = [f for _, f in read_frames(video)]
    expected = _runtime_backgrounds(frames)
    for t in (0, 7, 19):
        (_, e, r), y, v = folder[20 + t]
        assert v.tolist() == [1]
        assert np.array_equal(e[0].permute(1, 2, 0).numpy(), expected[t][0])
        assert np.array_equal(r[0].permute(1, 2, 0).numpy(), expected[t][1])
    original = render_clip(ds.cfg, 0, "test", 1)
    (_, _, _), y, _ = folder[20 + 10]
    assert np.array_equal(y[0].numpy(), original.groundtruth[10])
    train = CDnetDataset(str(tmp_path), split="all", every_frame=False, image_size=48)
    assert len(train) == 2 * 14 and train[3][0][0].shape == (1, 3, 48, 48)  # temporal ROI frames, resized


def test_background_model_rule():
    model = BackgroundModel()
    still = np.full((4, 4, 3), 100, np.uint8)
    passing = np.full((4, 4, 3), 250, np.uint8)
    e0, r0 = model.step(still)
    assert np.allclose(e0, 100 / 255) and np.allclose(r0, 100 / 255)  # frame 0 is judged by itself
    for t in range(1, EMPTY_FRAMES):  # an object passes during 5 of the first 16 frames
        model.step(passing if 3 <= t < 8 else still)
    bright = np.full((4, 4, 3), 200, np.uint8)
    for _ in range(11):  # then an object stops: the recent bg takes it in far sooner than the empty one
        e, r = model.step(bright)
    assert e.mean() * 255 == pytest.approx(100 + 0.25 * 10, abs=0.01)  # the median of the first frames
    assert r.mean() * 255 == pytest.approx(100 + 2.0 * 10, abs=0.01)  # 2 levels per frame towards it
    with pytest.raises(ValueError, match="size changed"):
        model.step(np.zeros((5, 4, 3), np.uint8))


def _shaking_video(shake: int, frames: int = 40, seed: int = 0):
    """Frames of a textured scene seen by a camera that shakes by up to `shake` px, a square crossing it;
    also each frame's true offset against frame 0 and its crop of the empty scene."""
    import cv2

    rng = np.random.default_rng(seed)
    h, w, pad = 72, 96, 8
    scene = cv2.GaussianBlur(
        rng.uniform(0, 255, (h + 2 * pad, w + 2 * pad, 3)).astype(np.float32), (0, 0), 1.5
    )
    scene = np.clip((scene - scene.mean()) * 3 + 128, 0, 255).astype(np.uint8)
    offsets = [(0, 0)] + [
        tuple(int(v) for v in rng.integers(-shake, shake + 1, 2)) for _ in range(frames - 1)
    ]
    video, empty = [], []
    for t, (dy, dx) in enumerate(offsets):
        crop = scene[pad + dy : pad + dy + h, pad + dx : pad + dx + w]
        frame = crop.copy()
        frame[20:36, 4 * t : 16 + 4 * t] = (250, 20, 20)  # a red square moving right
        video.append(frame)
        empty.append(crop)
    return video, offsets, empty


def test_background_model_registers_a_shaking_camera(monkeypatch):
    """A camera that shakes by up to 3 px (the margin at 72 px is 4) is taken as shaken within its first
    frames; from then on every frame is placed at its true offset (up to one constant: the canvas's own
    origin, set by the unregistered first frames) and judged against a background of the scene there. A
    rule that does not register (MAX_SHAKE 0) blurs and misplaces the background."""
    video, offsets, empty = _shaking_video(3)
    model = BackgroundModel()
    errors, registered, drift = [], [], set()
    for t, frame in enumerate(video):
        e, _ = model.step(frame)
        registered.append(model.shaken)
        if model.shaken:
            drift.add((model.offset[0] - offsets[t][0], model.offset[1] - offsets[t][1]))
        if t > EMPTY_FRAMES:
            errors.append(np.abs(e[4:-4, 4:-4] * 255 - empty[t][4:-4, 4:-4]).mean())
    assert registered.index(True) <= 4 and all(registered[4:])
    assert len(drift) == 1 and max(map(abs, drift.pop())) <= 1
    assert max(errors) < 1.0  # the median of the (mostly registered) first frames is the scene itself
    monkeypatch.setattr(background_rule, "MAX_SHAKE", 0.0)
    fixed = BackgroundModel()
    unregistered = [
        np.abs(fixed.step(f)[0][4:-4, 4:-4] * 255 - empty[t][4:-4, 4:-4]).mean() for t, f in enumerate(video)
    ]
    assert not fixed.shaken and min(unregistered[EMPTY_FRAMES + 1 :]) > 10 * max(errors)


def test_background_model_keeps_a_fixed_camera_still(monkeypatch):
    """A fixed camera (the same scene, sensor noise, the light rising over the first frames, a large object
    crossing) is never taken as shaken: the backgrounds equal, to the bit, those of the rule without
    registration."""
    video, _, _ = _shaking_video(0)
    rng = np.random.default_rng(1)
    light = [1 + 0.02 * min(t, 15) for t in range(len(video))]
    video = [
        np.clip(f * g + rng.normal(0, 4, f.shape), 0, 255).astype(np.uint8)
        for f, g in zip(video, light, strict=True)
    ]
    for f in video[5:20]:
        f[10:60, 30:80] = (40, 200, 60)  # an object covering a third of the frame
    kept = BackgroundModel()
    steps = [kept.step(f) for f in video]
    assert not kept.shaken and kept.claims == 0 and kept.margin == 0  # after 16 frames: no canvas any more
    early = BackgroundModel()
    for f in video[:5]:
        early.step(f)
    copy = early.copy()  # snapshots carry the canvas and the decision
    assert copy.margin == 4 and np.array_equal(copy.step(video[5])[0], early.step(video[5])[0])
    monkeypatch.setattr(background_rule, "MAX_SHAKE", 0.0)
    fixed = BackgroundModel()
    for f, (e, r) in zip(video, steps, strict=True):
        e0, r0 = fixed.step(f)
        assert np.array_equal(e, e0) and np.array_equal(r, r0)


def test_network_input_cues_tell_a_shadow_from_an_object():
    """The colour-distortion channels are ~0 where the frame only darkens the background (a shadow) and
    large where an object of another colour covers it; the plain difference channels are large for both."""
    stacked = StackedInputs(Normalize([0.5] * 3, [0.25] * 3), nn.Identity(), True, True, 0, signed=True)
    assert StackedInputs.channels(3, True, True, 0, True) == 16
    bg = torch.tensor([0.6, 0.4, 0.2]).view(1, 3, 1, 1).expand(1, 3, 2, 2).clone()
    frame = bg.clone()
    frame[..., 0, :] *= 0.4  # top row: a hard shadow
    frame[..., 1, :] = torch.tensor([0.2, 0.3, 0.5]).view(3, 1)  # bottom row: a bluish object
    x = stacked(frame, bg, bg)
    signed, difference, distortion = x[0, 9:12], x[0, 12], x[0, 14]
    assert torch.allclose(signed, 4 * (frame - bg)[0])  # the colour of the change, not only its size
    assert (difference > 0.5).all()
    assert distortion[0].abs().max() < 1e-2 and (distortion[1] > 0.5).all()
    cl = [t.contiguous(memory_format=torch.channels_last) for t in (frame, bg, bg)]
    assert torch.equal(stacked(*cl), x)  # the inputs' layout changes nothing

    class FirstConv(nn.Module):  # records what the network's first conv is handed
        def __init__(self) -> None:
            super().__init__()
            self.input_conv = nn.Conv2d(16, 1, 3)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            self.seen = x
            return x

    probe = StackedInputs(Normalize([0.5] * 3, [0.25] * 3), FirstConv(), True, True, 0, signed=True)
    probe.to(memory_format=torch.channels_last)  # as training lays out the network
    with torch.autocast("cpu", torch.bfloat16):  # the layout and dtype the conv would convert to
        probe(frame, bg, bg)
    seen = probe.net.seen
    assert seen.dtype == torch.bfloat16 and seen.is_contiguous(memory_format=torch.channels_last)
    assert torch.equal(seen, x.to(torch.bfloat16))


def test_envelope_channel_forgives_a_camera_shake_of_up_to_the_radius():
    x = torch.rand(2, 3, 13, 17)
    for r in (1, 2, 3, 4):  # the slice implementation is max_pool2d's window, clipped at the border
        assert torch.equal(box_max(x, r), F.max_pool2d(x, 2 * r + 1, 1, r))
    stacked = StackedInputs(Normalize([0.5] * 3, [0.25] * 3), nn.Identity(), False, False, 3, signed=False)
    assert StackedInputs.channels(3, False, False, 3, False) == 10
    bg = torch.rand(1, 3, 32, 32)
    shaken = torch.roll(bg, (3, -2), (2, 3))  # the camera moved by (3, -2) pixels
    # away from the wrapped border, every pixel lies within the background's 7x7 range ...
    assert stacked(shaken, bg, bg)[0, 9, 4:-4, 4:-4].max() == 0
    assert (shaken - bg).abs().amax(1)[0, 4:-4, 4:-4].mean() > 0.2  # ... while the plain difference is large
    assert stacked(torch.full_like(bg, 2.0), bg, bg)[0, 9].min() >= 4  # a colour no neighbour has


@pytest.mark.parametrize("cues", [(True, True, 3, True), (True, False, 0, False), (False, True, 2, True)])
def test_export_folding_computes_the_same_logits(cues):
    """`for_export` moves the normalization, the cues' factor and the signed differences into the first
    conv: the same logits, borders included (the zero padding of each folded channel stays zero)."""
    torch.manual_seed(0)
    channels = StackedInputs.channels(3, *cues)
    net = UNet(in_channels=channels, num_classes=1, depth=2, base_width=8, stem_stride=2)
    for bn in (m for m in net.modules() if isinstance(m, nn.BatchNorm2d)):  # statistics far from (0, 1)
        bn.running_mean.uniform_(-1, 1), bn.running_var.uniform_(0.5, 2), bn.weight.data.uniform_(0.5, 2)
    stacked = StackedInputs(Normalize([0.4, 0.5, 0.6], [0.2, 0.25, 0.3]), net, *cues).eval()
    folded = stacked.for_export()
    assert folded.net.input_conv.in_channels == channels - 3 * int(cues[3])
    assert stacked.net.input_conv.in_channels == channels and not stacked.folded  # the original is left alone
    for size in ((16, 24), (40, 32)):
        frame, empty, recent = torch.rand(3, 2, 3, *size)
        with torch.no_grad():
            ref, got = stacked(frame, empty, recent), folded(frame, empty, recent)
        assert (ref - got).abs().max() < 1e-4 * ref.abs().max()
    plain = StackedInputs(Normalize([0.5] * 3, [0.25] * 3), nn.Identity(), *cues)
    assert plain.for_export() is plain  # no first conv to fold into: exported as trained
