"""Optical flow: the generator's exactness, .flo and KITTI files, the layouts on disk, the cost volume,
the metric on hand-made fields, and the whole life of a model through the real entry points."""

import json

import cv2
import numpy as np
import onnx
import pytest
import torch
from helpers import SMOKE, metrics, run_entry
from PIL import Image

from cvnets.data.flow import FlowFolderDataset, ProceduralFlowDataset
from cvnets.data.formats.flow import read_kitti_flow, write_kitti_flow
from cvnets.data.synthetic.flow import FlowConfig, flow_pair
from cvnets.errors import DataError
from cvnets.metrics.flow import FlowMetrics
from cvnets.models.flow import FlowNetS, FlowNetwork, PWCLite, Refinement, _correlation, correlation, warp
from cvnets.runtime import load_model
from cvnets.runtime.flow import estimate, flow_to_color, read_flo, rescaled_flow, write_flo
from cvnets.tasks.flow import multiscale_loss

CLEAN = FlowConfig(size=(64, 96), brightness=0, contrast=0, blur=0, noise=0)


# ------------------------------------------------------------------------------------------- generator
def test_warping_frame2_back_by_the_true_flow_gives_frame1():
    for i in range(6):
        p = flow_pair(0, "test", i, CLEAN)
        h, w = p.flow.shape[:2]
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        back = cv2.remap(p.frame2, xs + p.flow[..., 0], ys + p.flow[..., 1], cv2.INTER_LINEAR)
        err = np.abs(back - p.frame1).max(2)[~p.occluded]
        still = np.abs(p.frame2 - p.frame1).max(2)[~p.occluded]  # what a wrong (zero) flow leaves
        # Exact up to resampling (frame 2 is bilinear, sampled bilinearly again) and anti-aliased edges.
        assert np.median(err) < 0.01 and np.percentile(err, 90) < 0.1, i
        assert err.mean() < 0.25 * still.mean(), i
        # The occlusion mask holds what leaves the frame.
        x2, y2 = xs + p.flow[..., 0], ys + p.flow[..., 1]
        outside = (x2 < -0.5) | (x2 > w - 0.5) | (y2 < -0.5) | (y2 > h - 0.5)
        assert p.occluded[outside].all()


def test_the_benchmark_homography_pairs_have_the_flow_they_say():
    from benchmarks.flow_rescale import homography_pair

    image = (cv2.resize(np.random.default_rng(0).random((24, 32, 3)), (160, 120)) * 255).astype(np.uint8)
    a, b, flow, valid = homography_pair(image, 6.0, np.random.default_rng(1))
    flow, valid = flow.numpy(), valid.numpy()
    h, w = a.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    back = cv2.remap(b, xs + flow[0], ys + flow[1], cv2.INTER_LINEAR).astype(np.float32)
    err = np.abs(back - a).mean(2)[valid]  # sensor noise (1.5 grey levels) and two resamplings
    still = np.abs(b.astype(np.float32) - a).mean(2)[valid]
    assert np.median(err) < 3 and err.mean() < 0.25 * still.mean()
    corners = np.hypot(*flow[:, [0, 0, h - 1, h - 1], [0, w - 1, 0, w - 1]])
    assert 0 < corners.max() <= 6.0 + 1e-4 and 0.9 < valid.mean() < 1


def test_pairs_are_deterministic_and_move():
    a, b = flow_pair(3, "train", 5), flow_pair(3, "train", 5)
    assert np.array_equal(a.frame2, b.frame2) and np.array_equal(a.flow, b.flow)
    assert not np.array_equal(a.flow, flow_pair(3, "val", 5).flow)
    magnitudes = [np.hypot(*flow_pair(0, "train", i).flow.transpose(2, 0, 1)).max() for i in range(20)]
    assert 2 < np.median(magnitudes) < 0.3 * 128 and max(magnitudes) > 0.1 * 128
    (x1, _), flow, valid, _, has_occ = ProceduralFlowDataset(4, "val")[0]
    assert x1.shape == (3, 96, 128) and flow.shape == (2, 96, 128) and valid.all() and has_occ


# ---------------------------------------------------------------------------------------------- files
def test_flo_round_trip_and_errors(tmp_path):
    flow = np.random.default_rng(0).normal(0, 5, (7, 9, 2)).astype(np.float32)
    flow[2, 3] = 1e10  # Middlebury's unknown value
    path = write_flo(tmp_path / "a.flo", flow)
    assert np.array_equal(read_flo(path), flow)
    (tmp_path / "bad.flo").write_bytes(b"PIEX" + bytes(8))
    with pytest.raises(DataError, match=r"bad\.flo.*magic"):
        read_flo(tmp_path / "bad.flo")
    (tmp_path / "short.flo").write_bytes(path.read_bytes()[:-8])
    with pytest.raises(DataError, match=r"short\.flo.*bytes"):
        read_flo(tmp_path / "short.flo")


def test_kitti_png_round_trip_keeps_invalid_pixels(tmp_path):
    rng = np.random.default_rng(1)
    flow = np.rint(rng.normal(0, 20, (5, 8, 2)) * 64) / 64
    valid = rng.random((5, 8)) > 0.3
    got, got_valid = read_kitti_flow(write_kitti_flow(tmp_path / "000000_10.png", flow, valid))
    assert np.array_equal(got_valid, valid) and np.allclose(got[valid], flow[valid])


def _frames(folder, names, size=(40, 48)):
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        Image.fromarray(np.zeros((*size, 3), np.uint8)).save(folder / name)


def test_folder_reads_every_layout_and_names_a_missing_partner(tmp_path):
    zeros = np.zeros((40, 48, 2), np.float32)
    chairs = tmp_path / "chairs"
    _frames(chairs, ["00001_img1.ppm", "00001_img2.ppm"])
    write_flo(chairs / "00001_flow.flo", zeros)
    mb = tmp_path / "middlebury"
    _frames(mb / "other-data" / "Venus", ["frame10.png", "frame11.png"])
    (mb / "other-gt-flow" / "Venus").mkdir(parents=True)
    unknown = zeros.copy()
    unknown[0, :] = 1e9
    write_flo(mb / "other-gt-flow" / "Venus" / "flow10.flo", unknown)
    sintel = tmp_path / "sintel" / "training"
    _frames(sintel / "clean" / "alley_1", ["frame_0001.png", "frame_0002.png", "frame_0003.png"])
    (sintel / "flow" / "alley_1").mkdir(parents=True)
    for k in (1, 2):
        write_flo(sintel / "flow" / "alley_1" / f"frame_{k:04d}.flo", zeros)
    kitti = tmp_path / "kitti" / "training"
    _frames(kitti / "image_2", ["000000_10.png", "000000_11.png"])
    r = np.random.default_rng(0).random((40, 48))
    for sub, fraction in (("flow_occ", 0.9), ("flow_noc", 0.6)):  # noc: the visible subset of occ
        (kitti / sub).mkdir(parents=True)
        write_kitti_flow(kitti / sub / "000000_10.png", zeros, r < fraction)
    expected = {"chairs": 1, "middlebury": 1, "sintel": 2, "kitti": 1}
    for layout, n in expected.items():
        ds = FlowFolderDataset(str(tmp_path / layout), split="all")
        assert ds.layout == layout and len(ds) == n
        (a, _), flow, valid, occ, has_occ = ds[0]
        assert a.shape == (3, 40, 48) and flow.shape == (2, 40, 48)
        if layout == "middlebury":
            assert not valid[0].any() and valid[1:].all()
        if layout == "kitti":
            assert has_occ and occ.any() and not (occ & ~valid).any()
    (chairs / "00001_img2.ppm").unlink()
    with pytest.raises(DataError, match=r"00001_flow\.flo.*partner"):
        FlowFolderDataset(str(chairs), split="all")
    with pytest.raises(DataError, match="FlyingChairs, Middlebury, Sintel or KITTI"):
        FlowFolderDataset(str(tmp_path / "kitti" / "training" / "image_2"), split="all")


def test_colour_wheel_direction_and_unknown_pixels():
    flow = np.zeros((1, 4, 2), np.float32)
    flow[0, 0] = (1, 0)  # right: red-ish in the Middlebury wheel
    flow[0, 1] = (0, 1)  # down
    flow[0, 3] = (1e9, 0)  # unknown: black
    c = flow_to_color(flow).astype(int)
    assert c[0, 0, 0] > 200 and c[0, 0, 2] < 100 and (c[0, 2] == 255).all() and (c[0, 3] == 0).all()


def test_large_pairs_are_read_at_the_scale_their_motion_asks_for():
    """A scene whose motion is a fixed share of the frame (`run` answers it at any size): large motion is
    read at the training area, small motion again at full size, small frames and motion 0 as they are."""
    seen = []

    def scene(share):
        def run(a, b):
            seen.append(a.shape[1:])
            flow = np.zeros((*a.shape[1:], 2), np.float32)
            flow[..., 0] = share * a.shape[2]
            return flow

        return run

    frames = np.random.default_rng(0).random((2, 3, 128, 256), dtype=np.float32)
    fast = rescaled_flow(scene(0.25), *frames, train_size=(64, 64), motion=0.1)  # 64 px: 10x the 6.4 px
    assert seen == [(45, 91)]  # read once, at the training area: sqrt(64 * 64 / (128 * 256)) = 0.354
    assert fast.shape == (128, 256, 2) and np.allclose(fast[..., 0], 64, atol=1e-3)
    assert np.all(fast[..., 1] == 0)
    seen.clear()
    slow = rescaled_flow(scene(0.02), *frames, train_size=(64, 64), motion=0.1)  # 5 px: fine at full size
    assert seen == [(45, 91), (128, 256)] and np.allclose(slow[..., 0], 0.02 * 256)
    seen.clear()
    rescaled_flow(scene(0.25), *frames, train_size=(64, 64), motion=0.0)
    rescaled_flow(scene(0.25), *frames[:, :, :64, :64], train_size=(64, 64), motion=0.1)
    assert seen == [(128, 256), (64, 64)]


# ----------------------------------------------------------------------------------------- model parts
def test_correlation_equals_a_naive_loop_and_its_gradient():
    g = torch.Generator().manual_seed(0)
    f1, f2 = torch.randn(2, 5, 6, 7, generator=g), torch.randn(2, 5, 6, 7, generator=g)
    d = 2
    naive = torch.zeros(2, 25, 6, 7)
    for n in range(2):
        for y in range(6):
            for x in range(7):
                for k, (dy, dx) in enumerate((a, b) for a in range(-d, d + 1) for b in range(-d, d + 1)):
                    if 0 <= y + dy < 6 and 0 <= x + dx < 7:
                        naive[n, k, y, x] = (f1[n, :, y, x] * f2[n, :, y + dy, x + dx]).mean()
    assert torch.allclose(correlation(f1, f2, d), naive, atol=1e-6)
    a, b = f1.clone().requires_grad_(), f2.clone().requires_grad_()
    weights = torch.randn(2, 25, 6, 7, generator=g)
    (correlation(a, b, d) * weights).sum().backward()  # the hand-written backward
    a2, b2 = f1.clone().requires_grad_(), f2.clone().requires_grad_()
    (_correlation(a2, torch.nn.functional.pad(b2, (d,) * 4), d) * weights).sum().backward()  # autograd's
    assert torch.allclose(a.grad, a2.grad, atol=1e-5) and torch.allclose(b.grad, b2.grad, atol=1e-5)
    # Training mixes memory formats (channels_last features, an NCHW warped frame): same values and gradients.
    a3 = f1.clone().contiguous(memory_format=torch.channels_last).requires_grad_()
    b3 = f2.clone().requires_grad_()
    cost = correlation(a3, b3, d)
    assert cost.is_contiguous(memory_format=torch.channels_last)
    assert torch.allclose(cost, naive, atol=1e-6)
    (cost * weights).sum().backward()
    assert torch.allclose(a3.grad, a2.grad, atol=1e-5) and torch.allclose(b3.grad, b2.grad, atol=1e-5)


def test_the_cosine_cost_volume_peaks_at_the_match_where_the_dot_product_need_not():
    g = torch.Generator().manual_seed(0)
    # Features whose length varies from pixel to pixel, as after a LeakyReLU.
    f = torch.randn(1, 8, 12, 12, generator=g) * torch.rand(1, 1, 12, 12, generator=g) * 3
    centre = 12  # (dy, dx) = (0, 0) for d = 2
    cosine, dot = PWCLite(max_displacement=2, cosine=True), PWCLite(max_displacement=2, cosine=False)
    cos = cosine.cost(f, f)
    assert (cos.argmax(1) == centre).all() and torch.allclose(cos[:, centre], torch.ones(1, 12, 12))
    assert cos.abs().max() <= 1 + 1e-5
    # The same identical frames by mean dot products: the peak moves to longer neighbours.
    assert (dot.cost(f, f).argmax(1) != centre).float().mean() > 0.2


def test_warp_by_a_whole_pixel_shift_and_zero_outside():
    x = torch.arange(20.0).view(1, 1, 4, 5)
    flow = torch.zeros(1, 2, 4, 5)
    flow[:, 0] = 1.0  # sample one pixel to the right
    out = warp(x, flow)
    assert torch.equal(out[..., :4], x[..., 1:]) and (out[..., 4] == 0).all()


def _texture(h=64, w=80, seed=0):
    """Smooth random texture in [0, 1] (a blurred noise image), 3 channels."""
    rng = np.random.default_rng(seed)
    x = torch.from_numpy(rng.random((1, 3, h // 4, w // 4), np.float32))
    return torch.nn.functional.interpolate(x, size=(h, w), mode="bicubic", align_corners=False).clamp(0, 1)


def test_the_refinement_steps_stay_at_the_exact_flow():
    """Started from the true sub-pixel motion, the steps must keep it. With one box window they walked away
    (each step multiplies some frequencies of the error by up to 1.25) and bilinear warping pulled them
    towards whole pixels: 0.30 px off after 16 steps, where three passes and bicubic warping stay within
    0.01."""
    rng = np.random.default_rng(3)
    fine = torch.from_numpy(rng.random((1, 3, 72, 88), np.float32))
    fine = torch.nn.functional.interpolate(fine, scale_factor=4, mode="bicubic", align_corners=False)
    fine = fine.clamp(0, 1)  # 4x the frames' resolution; area sampling with an offset moves them exactly
    frame2 = torch.nn.functional.avg_pool2d(fine[..., 8:264, 8:328], 4)
    frame1 = torch.nn.functional.avg_pool2d(fine[..., 6:262, 9:329], 4)  # p in frame 2 at p + (0.25, -0.5)
    true = torch.zeros(1, 2, 64, 80)
    true[:, 0], true[:, 1] = 0.25, -0.5
    inner = (slice(None), slice(None), slice(8, -8), slice(8, -8))

    def error(**kw):
        refined = Refinement(scales=(1,), iters=16, **kw)(frame1, frame2, true.clone())
        return float((refined - true)[inner].norm(dim=1).median())

    assert error() < 0.02
    assert error(passes=1, interpolation="bilinear") > 10 * error()
    for bad in (dict(passes=0), dict(interpolation="nearest")):
        with pytest.raises(ValueError, match="passes"):
            Refinement(**bad)


def test_refinement_recovers_a_subpixel_motion_under_a_brightness_change():
    frame2 = _texture()
    true = torch.zeros(1, 2, 64, 80)
    true[:, 0], true[:, 1] = 2.6, -1.3
    frame1 = warp(frame2, true)  # frame 1 pixel p is frame 2 at p + flow
    frame2 = frame2 * 0.9 + 0.05  # the light changes between the frames
    start = true + torch.tensor([1.5, -1.0]).view(1, 2, 1, 1)  # a network's guess, 1.8 px off
    inner = (slice(None), slice(None), slice(8, -8), slice(8, -8))  # away from what leaves the frame
    refined = Refinement()(frame1, frame2, start)
    error = (refined - true)[inner].norm(dim=1)
    assert error.median() < 0.1 and (start - true)[inner].norm(dim=1).median() > 1.7
    # Identical frames: a network's spurious 1 px motion is taken back to nearly zero.
    still = Refinement()(frame1, frame1, torch.full_like(true, 0.7))
    assert still[inner].norm(dim=1).median() < 0.1
    with pytest.raises(ValueError, match="powers of two"):
        Refinement(scales=(3, 1))
    with pytest.raises(ValueError, match="must divide"):
        FlowNetwork(torch.nn.Identity(), PWCLite(channels=[8, 16, 32]), Refinement(scales=(16, 1)))


def test_a_smooth_start_undoes_speckle_that_the_steps_cannot_reach_from_the_network_flow():
    frame2 = _texture(96, 128)
    true = torch.zeros(1, 2, 96, 128)
    true[:, 0], true[:, 1] = 2.6, -1.3
    frame1 = warp(frame2, true)
    g = torch.Generator().manual_seed(0)
    speckle = (torch.rand(1, 2, 12, 16, generator=g) * 2 - 1) * 12  # a third of 8x8 blocks up to 12 px off
    speckle = speckle * (torch.rand(1, 1, 12, 16, generator=g) < 0.3)
    start = true + torch.nn.functional.interpolate(speckle, scale_factor=8, mode="nearest")
    inner = (slice(None), slice(None), slice(16, -16), slice(16, -16))

    def wrong(smooth_starts):  # share of pixels still more than 1 px off
        refined = Refinement(smooth_starts=smooth_starts)(frame1, frame2, start)
        return float(((refined - true)[inner].norm(dim=1) > 1).float().mean())

    assert wrong(()) > 0.25 and wrong((16,)) < 0.01
    with pytest.raises(ValueError, match="block sizes"):
        Refinement(smooth_starts=(1,))


def test_the_global_start_undoes_a_wrong_region_larger_than_the_smooth_blocks():
    frame2 = _texture(96, 128)
    true = torch.zeros(1, 2, 96, 128)
    true[:, 0], true[:, 1] = 5.2, -3.1  # the camera moves
    frame1 = warp(frame2, true)
    start = true.clone()
    start[..., 16:72, 24:88] += torch.tensor([11.0, 6.0]).view(1, 2, 1, 1)  # a network wrong on a big area
    inner = (slice(None), slice(None), slice(16, -16), slice(16, -16))

    def wrong(global_start):  # share of pixels still more than 1 px off
        refined = Refinement(smooth_starts=(8, 16), global_start=global_start)(frame1, frame2, start)
        return float(((refined - true)[inner].norm(dim=1) > 1).float().mean())

    assert wrong(0.0) > 0.3 and wrong(2.0) < 0.05
    with pytest.raises(ValueError, match="blend > 0"):
        Refinement(blend=0.0)


def test_the_choice_between_starts_is_continuous_where_they_match_equally():
    x = torch.arange(80.0)
    stripes = torch.sin(2 * torch.pi * x / 8).expand(1, 3, 64, 80)  # period 8 px
    refinement = Refinement(smooth_starts=(8,))
    a, b = refinement._highpassed(0.5 + 0.4 * stripes, 0.5 + 0.3 * stripes, 1)  # the contrast drops
    flows = [torch.zeros(1, 2, 64, 80), torch.zeros(1, 2, 64, 80)]
    flows[1][:, 0] = 8.0  # the stripes match just as well one period on
    inner = (slice(None), slice(None), slice(8, -8), slice(8, -24))
    # A hair's difference in the residuals (PyTorch against ONNX Runtime rounding) must not swap 0 for 8 px.
    below, above = (refinement._select(a, b, flows, [1.0, 1.0 + d]) for d in (-1e-5, 1e-5))
    assert (below - above)[inner].abs().max() < 0.01
    # Half a period on matches badly: the other wins outright.
    half = flows[1] / 2
    assert refinement._select(a, b, [flows[0], half], [1.0, 1.0])[inner].abs().max() < 1e-3


def test_the_fill_gives_untextured_pixels_the_flow_of_their_textured_surroundings():
    frame = _texture(96, 128)
    frame[..., 24:72, 32:96] = 0.4  # a flat wall: neither the frames nor a network know its motion
    flat = torch.zeros(1, 1, 96, 128, dtype=torch.bool)
    flat[..., 30:66, 38:90] = True  # the wall away from its textured border
    true = torch.tensor([1.5, -0.5]).view(1, 2, 1, 1)
    guess = true + torch.where(flat, 3.0, 0.0)  # a network inventing 3 px of motion on the wall
    refinement = Refinement(fill=1e-4)
    weight = refinement.texture(frame)
    assert weight[flat].max() < 1e-3 and weight[~flat].median() > 0.9
    error = (refinement._fill(guess, weight) - true).norm(dim=1, keepdim=True)
    assert error[flat].mean() < 0.1 and error[~flat].max() < 0.2
    # Textured everywhere: the fill leaves the flow as it is; fill=0 is off.
    assert (refinement._fill(guess, torch.ones_like(weight)) - guess).abs().max() < 1e-6
    assert Refinement().fill == 0
    with pytest.raises(ValueError, match="fill must be >= 0"):
        Refinement(fill=-1.0)


@pytest.mark.parametrize("model", [PWCLite(), FlowNetS(width=0.125)])
def test_models_predict_finest_first_and_the_loss_is_zero_when_exact(model):
    a, b = torch.rand(2, 3, 64, 64), torch.rand(2, 3, 64, 64)
    preds = model(a, b)
    assert preds[0].shape == (2, 2, 16, 16) and all(p.shape[-1] < preds[0].shape[-1] for p in preds[1:])
    flow = torch.ones(2, 2, 64, 64) * 3.0
    exact = [torch.full_like(p, 3.0 / 20) for p in preds]
    valid = torch.ones(2, 64, 64, dtype=torch.bool)
    weights = [0.005, 0.01, 0.02, 0.08, 0.32]
    assert multiscale_loss(exact, flow, valid, weights, robust=False) < 1e-4
    assert multiscale_loss(preds, flow, valid, weights, robust=False) > 0.1


# ---------------------------------------------------------------------------------------------- metric
def test_metric_values_on_hand_made_fields():
    gt = torch.zeros(2, 2, 2, 2)
    gt[0, 0] = 10.0  # image 0: u = 10 everywhere
    pred = gt.clone()
    pred[0, 0, 0, 0] = 14.0  # one pixel off by 4 px (> 3 and > 5% of 10): an outlier
    pred[1, 1, 1, 1] = 0.5  # image 1: one pixel off by 0.5 px
    valid = torch.ones(2, 2, 2, dtype=torch.bool)
    valid[1, 0, 0] = False  # not scored
    occ = torch.zeros(2, 2, 2, dtype=torch.bool)
    occ[0, 0, 0] = True
    m = FlowMetrics()
    m.update(pred, gt, valid, occ, torch.tensor([True, False]))
    out = {k: float(v) for k, v in m.compute().items()}
    assert out["epe"] == pytest.approx((4 / 4 + 0.5 / 3) / 2)
    assert out["px1"] == pytest.approx((3 / 4 + 1) / 2) and out["px5"] == pytest.approx(1.0)
    assert out["fl_all"] == pytest.approx((1 / 4 + 0) / 2)
    assert out["epe_occ"] == pytest.approx(4.0) and out["epe_noc"] == pytest.approx(0.0)  # image 0 only


# ------------------------------------------------------------------------------------------ entry points
DATA = (
    "task=flow",
    "data.image_size=[64,64]",
    "data.train.size=16",
    "data.train.progressive=[[8,[32,32]]]",  # the first 8 pairs smaller, as the default trains
    "data.val.size=4",
    "data.test.size=4",
)
TINY = (*DATA, *SMOKE, "data.batch_size=4")
TINY_LARGE = ("task=flow", "data.image_size=[96,128]", "data.test.size=2")  # 3x the training area


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("flow")
    run_dir = root / "run"
    run_entry("train.py", *TINY, f"hydra.run.dir={run_dir}", root=root)
    return root, run_dir


def _eval(root, name, *overrides, base=TINY):
    out = root / f"{name}.json"
    run_entry(
        "eval.py", *base, f"metrics_file={out}", f"hydra.run.dir={root}/e_{name}", *overrides, root=root
    )
    return json.loads(out.read_text())


@pytest.mark.slow
def test_train_writes_the_run_and_a_two_input_graph(trained):
    _, run_dir = trained
    for name in ("checkpoints/best.ckpt", "model.onnx", "test_predictions.png"):
        assert (run_dir / name).is_file(), name
    m = metrics(run_dir)
    assert {"epe", "px1", "px3", "px5", "fl_all", "epe_occ", "epe_noc", "pairs_per_second"} <= set(m)
    graph = onnx.load(str(run_dir / "model.onnx"))
    assert [i.name for i in graph.graph.input] == ["image1", "image2"]
    assert [o.name for o in graph.graph.output] == ["flow"]


@pytest.mark.slow
def test_eval_ckpt_onnx_and_classical_methods_on_the_same_pairs(trained):
    root, run_dir = trained
    ckpt = _eval(root, "ckpt", f"ckpt_path={run_dir}/checkpoints/best.ckpt")
    onnx_m = _eval(root, "onnx", f"ckpt_path={run_dir}/model.onnx")
    for key in ("epe", "px1", "fl_all", "epe_occ"):
        assert onnx_m[key] == pytest.approx(ckpt[key], abs=1e-4)  # both float32, the same metric code
        assert ckpt[key] == pytest.approx(metrics(run_dir)[key], abs=1e-4)  # the run tests in fp32 too
    dis = _eval(root, "dis", "method=dis_fast")
    assert dis["epe"] != ckpt["epe"] and dis["pairs_per_second"] > 0
    proc = run_entry("eval.py", *TINY, "method=nope", f"hydra.run.dir={root}/e_nope", root=root, check=False)
    assert proc.returncode == 2 and "dis_medium" in proc.stderr
    args = ("eval.py", *TINY, "method=dis_fast", "+method_params.preset=2", f"hydra.run.dir={root}/e_mp")
    proc = run_entry(*args, root=root, check=False)
    assert proc.returncode == 2 and "take no method_params" in proc.stderr and "preset" in proc.stderr


@pytest.mark.slow
def test_make_dataset_eval_on_the_folder_and_predict(trained, tmp_path):
    root, run_dir = trained
    folder = tmp_path / "chairs"
    run_entry("make_dataset.py", *DATA, f"out={folder}", "n=3", "split=test", root=root)
    assert len(list(folder.glob("*_flow.flo"))) == 3
    on_folder = ("task=flow", "data=folder", f"data.root={folder}")
    folder_m = _eval(root, "folder", f"ckpt_path={run_dir}/model.onnx", base=on_folder)
    assert folder_m["epe"] > 0 and folder_m["epe_occ"] == folder_m["epe_occ"]  # masks were read

    # Pairs larger than the training frames are rescaled the same way from the checkpoint and the graph.
    large = tmp_path / "large"
    run_entry("make_dataset.py", *TINY_LARGE, f"out={large}", "n=2", "split=test", root=root)
    on_large = ("task=flow", "data=folder", f"data.root={large}")
    by_ckpt = _eval(root, "large_ckpt", f"ckpt_path={run_dir}/checkpoints/best.ckpt", base=on_large)
    by_onnx = _eval(root, "large_onnx", f"ckpt_path={run_dir}/model.onnx", base=on_large)
    assert by_onnx["epe"] == pytest.approx(by_ckpt["epe"], abs=1e-3)

    # A pair given as two files, at a size that is not the model's multiple.
    a, b = folder / "00000_img1.png", folder / "00000_img2.png"
    for p in (a, b):
        Image.open(p).resize((140, 100)).save(tmp_path / p.name)  # 3.4x the training area: rescaled
    out = tmp_path / "pair"
    pair = f"input=[{tmp_path / a.name},{tmp_path / b.name}]"
    proc = run_entry("predict.py", f"ckpt_path={run_dir}/model.onnx", pair, f"hydra.run.dir={out}", root=root)
    assert "pairs/s" in proc.stdout
    flo = read_flo(out / "predictions" / "flow000001.flo")
    assert flo.shape == (100, 140, 2) and (out / "predictions" / "flow000001.png").is_file()
    model = load_model(run_dir / "model.onnx")
    expected = estimate(model, Image.open(tmp_path / a.name), Image.open(tmp_path / b.name))["flow"]
    assert np.allclose(flo, expected, atol=1e-5)

    # A folder of frames: a flow per consecutive pair.
    frames = tmp_path / "frames"
    frames.mkdir()
    for k, p in enumerate(sorted(folder.glob("*_img*.png"))[:4]):
        Image.open(p).save(frames / f"f{k}.png")
    out2 = tmp_path / "seq"
    run_entry(
        "predict.py", f"ckpt_path={run_dir}/model.onnx", f"input={frames}", f"hydra.run.dir={out2}", root=root
    )
    report = json.loads((out2 / "predictions.json").read_text())
    assert report["task"] == "flow" and len(report["predictions"]) == 3 and report["pairs_per_second"] > 0


@pytest.mark.slow
def test_flownet_s_trains_through_the_entry_point(tmp_path):
    run_entry(
        "train.py",
        *TINY,
        "model=flownet_s",
        "model.width=0.125",
        f"hydra.run.dir={tmp_path}/r",
        root=tmp_path,
    )
    assert (tmp_path / "r" / "model.onnx").is_file()
