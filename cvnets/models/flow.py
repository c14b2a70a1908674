"""Optical flow networks: PWC-Net-lite (Sun et al. 2018) and FlowNetS (Dosovitskiy et al. 2015).

Both take two normalized frames (N, 3, H, W), H and W multiples of `size_multiple`, and return flow
predictions finest first, each (N, 2, h, w) at its own resolution in units of 20 input pixels (the
papers' target scaling). The finest is at 1/4 of the input; `FlowNetwork` upsamples it to pixels.
Everything is plain PyTorch that exports to ONNX: the cost volume is shifted slices, warping is
grid_sample on a grid built by hand.
"""

import math

import torch
import torch.nn.functional as F
from torch import nn

from cvnets.models import is_channels_last

FLOW_SCALE = 20.0  # predictions are flow / 20, as both papers train them


def conv(
    cin: int, cout: int, k: int = 3, stride: int = 1, dilation: int = 1, act: bool = True, norm: bool = False
) -> nn.Module:
    """Conv -> [BatchNorm] -> LeakyReLU(0.1), the papers' activation; `act=False`: the conv alone."""
    layer = nn.Conv2d(cin, cout, k, stride, padding=dilation * (k - 1) // 2, dilation=dilation, bias=not norm)
    if not act:
        return layer
    parts = [layer, nn.BatchNorm2d(cout)] if norm else [layer]
    return nn.Sequential(*parts, nn.LeakyReLU(0.1))


def init_weights(module: nn.Module, heads: list[nn.Module]) -> None:
    """He initialisation for LeakyReLU(0.1) (as the papers' MSRA init): PyTorch's default shrinks the
    features level by level, so the cost volume starts near zero and PWC-Net barely learns. The flow
    `heads` start at zero, so the first predictions are zero flow rather than noise of tens of pixels."""
    for m in module.modules():
        if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
            nn.init.kaiming_normal_(m.weight, a=0.1, nonlinearity="leaky_relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    for head in heads:
        nn.init.normal_(head.weight, std=1e-3)


def correlation(f1: torch.Tensor, f2: torch.Tensor, max_displacement: int) -> torch.Tensor:
    """Cost volume (N, (2d+1)^2, H, W), float32: mean over channels of f1 * f2 shifted by (dy, dx),
    |dy|, |dx| <= d, zero where the shift leaves the image; channel (dy + d) * (2d + 1) + (dx + d).

    Shifted slices of the zero-padded f2. Training runs them in `_Correlation`, whose backward accumulates
    into one buffer (3x faster than autograd's per-slice gradients on CPU); export traces the plain loop.
    """
    # One memory format for both: the warped f2 comes out of grid_sample as NCHW while f1 is channels_last
    # in training, and every shifted product of mixed formats is strided (a training step 1.4x slower).
    fmt = torch.channels_last if is_channels_last(f1) else torch.contiguous_format
    f1, f2 = f1.float().contiguous(memory_format=fmt), f2.float().contiguous(memory_format=fmt)
    if torch.onnx.is_in_onnx_export() or not (f1.requires_grad or f2.requires_grad):
        cost = _correlation(f1, F.pad(f2, (max_displacement,) * 4), max_displacement)
    else:
        cost = _Correlation.apply(f1, f2, max_displacement)
    return cost.contiguous(memory_format=fmt)  # concatenated one-channel slices come out NCHW


def _correlation(f1: torch.Tensor, padded: torch.Tensor, d: int) -> torch.Tensor:
    h, w = f1.shape[-2:]
    k = 2 * d + 1
    return torch.cat(
        [
            (f1 * padded[:, :, dy : dy + h, dx : dx + w]).mean(1, keepdim=True)
            for dy in range(k)
            for dx in range(k)
        ],
        1,
    )


class _Correlation(torch.autograd.Function):
    @staticmethod
    def forward(ctx, f1: torch.Tensor, f2: torch.Tensor, d: int) -> torch.Tensor:
        padded = F.pad(f2, (d, d, d, d))
        ctx.save_for_backward(f1, padded)
        ctx.d = d
        return _correlation(f1, padded, d)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, None]:
        f1, padded = ctx.saved_tensors
        d, k = ctx.d, 2 * ctx.d + 1
        h, w = f1.shape[-2:]
        grad = grad / f1.shape[1]
        g1, gp = torch.zeros_like(f1), torch.zeros_like(padded)
        for dy in range(k):
            for dx in range(k):
                g = grad[:, dy * k + dx].unsqueeze(1)
                g1.addcmul_(g, padded[:, :, dy : dy + h, dx : dx + w])
                gp[:, :, dy : dy + h, dx : dx + w].addcmul_(g, f1)
        return g1, gp[:, :, d : d + h, d : d + w], None


def warp(x: torch.Tensor, flow: torch.Tensor, mode: str = "bilinear") -> torch.Tensor:
    """Sample x (N, C, H, W) at (p + flow(p)) (`mode`: "bilinear" or "bicubic"), flow in pixels of x; zero
    outside the image.

    In float32 whatever the autocast: in bf16 a pixel coordinate of 100 is only good to 0.5 px."""
    x, flow = x.float(), flow.float()
    n, _, h, w = x.shape
    ys = torch.arange(h, dtype=x.dtype, device=x.device).view(1, h, 1).expand(n, h, w)
    xs = torch.arange(w, dtype=x.dtype, device=x.device).view(1, 1, w).expand(n, h, w)
    gx = (xs + flow[:, 0]) * (2.0 / max(w - 1, 1)) - 1.0
    gy = (ys + flow[:, 1]) * (2.0 / max(h - 1, 1)) - 1.0
    grid = torch.stack([gx, gy], -1)
    return F.grid_sample(x, grid, mode=mode, padding_mode="zeros", align_corners=True)


def upsample_flow(flow: torch.Tensor, factor: int) -> torch.Tensor:
    """Bilinear upsampling of a flow field; values stay in their units (the caller rescales pixels)."""
    return F.interpolate(flow, scale_factor=factor, mode="bilinear", align_corners=False)


class PWCLite(nn.Module):
    """PWC-Net, small: a shared feature pyramid (1/2 .. 1/2^levels), at each level from the coarsest to
    1/4 the second frame's features warped by the upsampled coarser flow, a cost volume of radius
    `max_displacement`, and a decoder that predicts a residual flow; a dilated context network refines the
    1/4 flow (Sun et al. 2018, with lighter decoders and fewer channels).

    `cosine`: the cost volume holds cosine similarities (both frames' features L2-normalized per pixel)
    instead of PWC-Net's mean dot product. A dot product is largest where the second frame's feature is
    *long*, not where it matches, so for two identical frames its peak can sit off zero displacement and
    the soft-argmax reads a motion that is not there; a cosine peaks at the match (1 for identical
    features, Cauchy-Schwarz). The decoders can learn to undo the dot product's bias, but not in the few
    thousand steps a CPU affords (docs/BENCHMARKS.md, optical flow)."""

    def __init__(
        self,
        channels: tuple[int, ...] = (16, 32, 64, 96, 128),
        decoder: tuple[int, ...] = (96, 64, 32),
        max_displacement: int = 4,
        context: tuple[int, ...] = (64, 64, 48, 32),
        soft_argmax: float = 20.0,
        norm: bool = False,
        cosine: bool = False,
        in_channels: int = 3,
    ) -> None:
        super().__init__()
        self.cosine = cosine
        channels = tuple(channels)
        if len(channels) < 3:
            raise ValueError(f"PWCLite needs at least 3 pyramid levels (channels), got {channels}")
        self.levels = len(channels)
        self.output_stride = 4  # the finest prediction, at pyramid level 1/4
        self.size_multiple = 2**self.levels
        self.min_size = self.size_multiple
        self.d = max_displacement
        self.use_soft_argmax = soft_argmax > 0
        self.pyramid = nn.ModuleList()
        cin = in_channels
        for c in channels:
            self.pyramid.append(
                nn.Sequential(conv(cin, c, stride=2, norm=norm), conv(c, c, norm=norm), conv(c, c, norm=norm))
            )
            cin = c
        ncost = (2 * max_displacement + 1) ** 2
        r = torch.arange(-max_displacement, max_displacement + 1, dtype=torch.float32)
        offsets = torch.stack(torch.meshgrid(r, r, indexing="ij")[::-1], 0).reshape(2, ncost, 1, 1)
        self.register_buffer("offsets", offsets, persistent=False)  # (dx, dy) of each cost channel
        self.log_sharpness = nn.Parameter(torch.full((len(channels) - 1,), math.log(max(soft_argmax, 1e-3))))
        self.decoders = nn.ModuleList()
        for c in channels[1:]:  # levels 1/4 .. coarsest
            layers, cin = [], ncost + c + 2
            for width in decoder:
                layers.append(conv(cin, width, norm=norm))
                cin = width
            self.decoders.append(
                nn.ModuleDict({"body": nn.Sequential(*layers), "flow": conv(cin, 2, act=False)})
            )
        layers, cin = [], decoder[-1] + 2
        for width, dilation in zip(context, (1, 2, 4, 8, 16, 1), strict=False):
            layers.append(conv(cin, width, dilation=dilation, norm=norm))
            cin = width
        layers.append(conv(cin, 2, act=False))
        self.context = nn.Sequential(*layers)
        init_weights(self, [d["flow"] for d in self.decoders] + [self.context[-1]])

    def _features(self, x: torch.Tensor) -> list[torch.Tensor]:
        out = []
        for level in self.pyramid:
            x = level(x)
            out.append(x)
        return out

    def cost(self, f1: torch.Tensor, f2: torch.Tensor) -> torch.Tensor:
        """The cost volume (N, (2d+1)^2, h, w) of one level: cosines, or mean dot products."""
        if self.cosine:  # correlation takes the mean over channels: x C gives the cosine
            return correlation(F.normalize(f1, dim=1), F.normalize(f2, dim=1), self.d) * f1.shape[1]
        return correlation(f1, f2, self.d)

    def forward(self, image1: torch.Tensor, image2: torch.Tensor) -> list[torch.Tensor]:
        n = image1.shape[0]
        feats = self._features(torch.cat([image1, image2], 0))  # one pass over both frames
        preds: list[torch.Tensor] = []
        flow = None
        hidden = None
        for i in range(self.levels - 1, 0, -1):  # coarsest .. 1/4 (pyramid index 1)
            f1, f2 = feats[i][:n], feats[i][n:]
            if flow is None:  # flow stays float32 under autocast: it accumulates over the levels
                flow = f1.new_zeros(n, 2, *f1.shape[-2:], dtype=torch.float32)
                warped = f2
            else:
                flow = upsample_flow(flow, 2)
                warped = warp(f2, flow * (FLOW_SCALE / 2 ** (i + 1)))
            raw = self.cost(f1, warped)
            if self.use_soft_argmax:  # the best match under the cost volume, a flow from the first step
                weights = torch.softmax(raw * self.log_sharpness[i - 1].exp(), 1)
                match = (weights.unsqueeze(1) * self.offsets).sum(2)  # (N, 2, h, w) in level pixels
                flow = flow + match * (2 ** (i + 1) / FLOW_SCALE)
            cost = F.leaky_relu(raw, 0.1)
            decoder = self.decoders[i - 1]
            hidden = decoder["body"](torch.cat([cost, f1, flow], 1))
            flow = flow + decoder["flow"](hidden).float()
            preds.append(flow)
        flow = flow + self.context(torch.cat([hidden, flow], 1)).float()
        preds[-1] = flow
        return preds[::-1]


class FlowNetS(nn.Module):
    """FlowNetSimple: both frames stacked as 6 channels into one encoder (to 1/64), a decoder of
    up-convolutions with skip connections and a flow prediction at each scale from 1/64 to 1/4
    (Dosovitskiy et al. 2015). `width` scales its channels (1.0 is the paper's 64 .. 1024)."""

    def __init__(self, width: float = 0.25, in_channels: int = 3) -> None:
        super().__init__()
        c = [max(8, round(v * width)) for v in (64, 128, 256, 512, 1024)]
        self.size_multiple = self.min_size = 64
        self.output_stride = 4  # flow2, the finest prediction
        self.conv1 = conv(2 * in_channels, c[0], 7, 2)
        self.conv2 = conv(c[0], c[1], 5, 2)
        self.conv3 = nn.Sequential(conv(c[1], c[2], 5, 2), conv(c[2], c[2]))
        self.conv4 = nn.Sequential(conv(c[2], c[3], 3, 2), conv(c[3], c[3]))
        self.conv5 = nn.Sequential(conv(c[3], c[3], 3, 2), conv(c[3], c[3]))
        self.conv6 = nn.Sequential(conv(c[3], c[4], 3, 2), conv(c[4], c[4]))
        skips = [c[3], c[3], c[2], c[1]]  # conv5, conv4, conv3, conv2 outputs
        ups = [c[3], c[2], c[1], c[0]]  # deconv5 .. deconv2 widths
        self.predict = nn.ModuleList([conv(c[4], 2, act=False)])
        self.deconv = nn.ModuleList()
        self.upflow = nn.ModuleList()
        cin = c[4]
        for skip, up in zip(skips, ups, strict=True):
            self.deconv.append(nn.Sequential(nn.ConvTranspose2d(cin, up, 4, 2, 1), nn.LeakyReLU(0.1)))
            self.upflow.append(nn.ConvTranspose2d(2, 2, 4, 2, 1, bias=False))
            cin = skip + up + 2
            self.predict.append(conv(cin, 2, act=False))
        init_weights(self, list(self.predict))

    def forward(self, image1: torch.Tensor, image2: torch.Tensor) -> list[torch.Tensor]:
        c1 = self.conv1(torch.cat([image1, image2], 1))
        c2 = self.conv2(c1)
        c3 = self.conv3(c2)
        c4 = self.conv4(c3)
        c5 = self.conv5(c4)
        x = self.conv6(c5)
        flow = self.predict[0](x)
        preds = [flow]
        for skip, deconv, upflow, predict in zip(
            (c5, c4, c3, c2), self.deconv, self.upflow, self.predict[1:], strict=True
        ):
            x = torch.cat([skip, deconv(x), upflow(flow)], 1)
            flow = predict(x)
            preds.append(flow)
        return preds[::-1]


def _box(x: torch.Tensor, r: int) -> torch.Tensor:
    """Mean over the (2r + 1)^2 window around each pixel, of the pixels inside the image."""
    return F.avg_pool2d(x, 2 * r + 1, 1, r, count_include_pad=False)


def _gradients(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Central differences along x and y (edge pixels repeated). kornia.filters.spatial_gradient(mode="diff")
    gives the same values, but as a grouped conv it ran the refined 224x160 graph ~10% slower in ORT."""
    p = F.pad(x, (1, 1, 1, 1), mode="replicate")
    return (p[..., 1:-1, 2:] - p[..., 1:-1, :-2]) * 0.5, (p[..., 2:, 1:-1] - p[..., :-2, 1:-1]) * 0.5


def _resize(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """x resized bilinearly to the height and width of `like`."""
    return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=False)


class Refinement(nn.Module):
    """Coarse-to-fine Lucas-Kanade steps on the frames themselves after the network; no parameters.

    A network trained for minutes is imprecise everywhere (px1 ~0.1 on its own test pairs), while the
    images hold the sub-pixel answer wherever they are textured; FlowNet's "+v" variants (Dosovitskiy et
    al. 2015) refined its flow variationally for the same reason. At each scale s in `scales` (the frames
    averaged over s x s blocks, then high-passed: minus their mean over a (2 `highpass` + 1)^2 window, so
    a change of brightness between the frames is not read as motion), `iters` Gauss-Newton steps: frame 2
    warped by the current flow (`interpolation`), the 2x2 normal equations of the brightness residual
    summed over the colours and a window (gradients the mean of both frames'), damped by `damping` (a
    floor that keeps a flat window's equations solvable: with a window whose steps converge, the faint
    texture of a sky or a wall is worth reading, and 1e-4 had thrown it away), each step clipped to 1 px
    of its scale; residuals far above `robust` (an occluded pixel, a specularity) weigh little (Lorentzian
    weights, Black & Anandan 1996). The flow moves by the upsampled change of each scale.

    The window is the (2 `radius` + 1)^2 box applied `passes` times, near a Gaussian from 3. Each pixel's
    step averages its neighbours' residuals, so the steps together are a Jacobi iteration whose error
    is multiplied by 1 - (the window's frequency response): a single box responds negatively (to -0.25
    for 5 taps) at some frequencies, which then grow by up to 1.25x a step, and started from the exact flow
    of real photos the steps walked away from it (0.1 px after 2 steps, 3 px after 32); two or more passes
    respond non-negatively. Bicubic warping (rather than bilinear, whose blur at half-pixel offsets pulls
    the steps towards whole pixels) halves what is left of that drift.

    `smooth_starts` (block sizes k): the steps also start from the network's flow averaged over k x k
    blocks; `global_start` > 0: also from its mean over the whole frame (the dominant motion, often the
    camera's), that start's residual counted `global_start` times, since a single motion fits the whole
    frame only where it is right. A network's error is partly speckle, motions wrong by more than the
    steps can undo from where they start; a local or global mean is often near enough for them to converge
    to the right match, while a boundary keeps the network's own start. Each pixel then takes the results
    that warp frame 2 closest to frame 1 (r: the mean absolute residual of the high-passed frames over the
    (2 `radius` + 1)^2 window), weighted exp(-(r - r_min) / (`blend` r_min + 1e-4)): the lowest residual
    wins, but continuously, so results that match about equally well are averaged instead of chosen
    between by a rounding difference (PyTorch and ONNX Runtime then agree; the 1e-4, a fortieth of a grey
    level, keeps exact matches from dividing by zero).

    `fill` > 0: then, where frame 1 has no texture (a night sky, a painted wall), neither the network nor
    the frames know the motion, and a network trained on textured layers invents some there. The flow is
    filled in from its textured surroundings by push-pull interpolation (Gortler et al. 1996) over
    `fill_levels` halvings, each pixel weighted by its texture lambda / (lambda + `fill`), lambda the
    smaller eigenvalue of the 5x5 structure tensor of the high-passed frame 1 (the steps' own normal
    equations): textured pixels keep their flow, flat ones take their neighbourhood's.
    Plain tensor ops: it runs the same in the ONNX graph.
    """

    def __init__(
        self,
        scales: tuple[int, ...] = (4, 2, 1),
        iters: int = 2,
        radius: int = 2,
        highpass: int = 3,
        robust: float = 0.03,
        damping: float = 1e-7,
        smooth_starts: tuple[int, ...] = (),
        global_start: float = 0.0,
        blend: float = 0.05,
        passes: int = 3,
        interpolation: str = "bicubic",
        fill: float = 0.0,
        fill_levels: int = 6,
    ) -> None:
        super().__init__()
        if not scales or any(not isinstance(s, int) or s < 1 or s & (s - 1) for s in scales):
            raise ValueError(f"scales must be powers of two, got {scales!r}")
        if iters < 1 or radius < 1 or highpass < 1 or robust <= 0 or damping <= 0:
            raise ValueError("iters, radius and highpass must be >= 1, robust and damping > 0")
        if any(not isinstance(k, int) or k < 2 for k in smooth_starts):
            raise ValueError(f"smooth_starts must be block sizes >= 2, got {smooth_starts!r}")
        if global_start < 0 or blend <= 0:
            raise ValueError(
                f"global_start must be >= 0 (0: off), blend > 0, got {global_start!r}, {blend!r}"
            )
        if passes < 1 or interpolation not in ("bilinear", "bicubic"):
            raise ValueError(
                f"passes must be >= 1, interpolation bilinear or bicubic; got {passes!r}, {interpolation!r}"
            )
        if fill < 0 or fill_levels < 1:
            raise ValueError(f"fill must be >= 0 (0: off), fill_levels >= 1; got {fill!r}, {fill_levels!r}")
        self.scales, self.iters, self.radius = tuple(scales), iters, radius
        self.highpass, self.robust, self.damping = highpass, robust, damping
        self.smooth_starts, self.global_start, self.blend = tuple(smooth_starts), global_start, blend
        self.fill, self.fill_levels = fill, fill_levels
        self.passes, self.interpolation = passes, interpolation

    def forward(self, image1: torch.Tensor, image2: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
        """image1, image2 (N, C, H, W) in [0, 1], flow (N, 2, H, W) in pixels; H, W multiples of the
        largest scale."""
        image1, image2, flow = image1.float(), image2.float(), flow.float()
        frames = {s: self._highpassed(image1, image2, s) for s in self.scales}  # shared by every start
        starts = [flow] + [_resize(F.avg_pool2d(flow, k, ceil_mode=True), flow) for k in self.smooth_starts]
        penalties = [1.0] * len(starts)
        if self.global_start > 0:
            starts.append(flow.mean((2, 3), keepdim=True).expand_as(flow))
            penalties.append(self.global_start)
        refined = [self._refine(frames, start) for start in starts]
        if len(refined) > 1:
            flow = self._select(*(frames.get(1) or self._highpassed(image1, image2, 1)), refined, penalties)
        else:
            flow = refined[0]
        return self._fill(flow, self.texture(image1)) if self.fill > 0 else flow

    def _highpassed(self, image1: torch.Tensor, image2: torch.Tensor, s: int) -> tuple[torch.Tensor, ...]:
        """Both frames averaged over s x s blocks, minus their mean over the high-pass window."""
        if s > 1:
            image1, image2 = F.avg_pool2d(image1, s), F.avg_pool2d(image2, s)
        return image1 - _box(image1, self.highpass), image2 - _box(image2, self.highpass)

    def _select(
        self, a: torch.Tensor, b: torch.Tensor, flows: list[torch.Tensor], penalties: list[float]
    ) -> torch.Tensor:
        """Per pixel, the flows weighted by how closely their warps of frame 2 match frame 1 (a, b: the
        high-passed frames; the mean absolute residual over the window, times the start's penalty)."""
        residuals = [
            _box((warp(b, flow, self.interpolation) - a).abs().sum(1, keepdim=True), self.radius) * p
            for flow, p in zip(flows, penalties, strict=True)
        ]
        lowest = residuals[0]
        for r in residuals[1:]:
            lowest = torch.minimum(lowest, r)
        scale = self.blend * lowest + 1e-4
        weights = [torch.exp((lowest - r) / scale) for r in residuals]
        return sum(w * f for w, f in zip(weights, flows, strict=True)) / sum(weights)

    def _refine(self, frames: dict[int, tuple[torch.Tensor, ...]], flow: torch.Tensor) -> torch.Tensor:
        for s in self.scales:
            a, b = frames[s]
            f = F.avg_pool2d(flow, s) / s if s > 1 else flow
            change = self._steps(a, b, f) - f
            if s > 1:
                change = (
                    F.interpolate(change, scale_factor=float(s), mode="bilinear", align_corners=False) * s
                )
            flow = flow + change
        return flow

    def texture(self, image: torch.Tensor) -> torch.Tensor:
        """lambda / (lambda + fill) (N, 1, H, W): lambda the smaller eigenvalue of the structure tensor of the
        high-passed image over the (2 `radius` + 1)^2 window, gradients summed over the colours."""
        gx, gy = _gradients(image - _box(image, self.highpass))
        a11, a12, a22 = (_box(x.sum(1, keepdim=True), self.radius) for x in (gx * gx, gx * gy, gy * gy))
        lam = 0.5 * (a11 + a22) - torch.sqrt(0.25 * (a11 - a22) ** 2 + a12 * a12)
        lam = lam.clamp_min(0.0)  # rounding can leave it a hair below zero
        return lam / (lam + self.fill)

    def _fill(self, flow: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """Push: the weighted means of the flow over 2x2 blocks, level by level, with the blocks' mean
        weights. Pull: from the coarsest up, each level is its own mean where its weight is high and the
        coarser (filled) level where it is low."""
        flows, weights = [flow], [weight]
        for _ in range(self.fill_levels):
            w = F.avg_pool2d(weights[-1], 2, ceil_mode=True)
            f = F.avg_pool2d(weights[-1] * flows[-1], 2, ceil_mode=True) / w.clamp_min(1e-12)
            flows.append(f)
            weights.append(w)
        out = flows.pop()
        weights.pop()
        for f, w in zip(flows[::-1], weights[::-1], strict=True):
            out = w * f + (1 - w) * _resize(out, f)
        return out

    def _window(self, x: torch.Tensor) -> torch.Tensor:
        """The normal equations' window: the box `passes` times (non-negative frequency response from 2)."""
        for _ in range(self.passes):
            x = _box(x, self.radius)
        return x

    def _steps(self, a: torch.Tensor, b: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
        ax, ay = _gradients(a)
        for _ in range(self.iters):
            warped = warp(b, flow, self.interpolation)
            wx, wy = _gradients(warped)
            gx, gy = (ax + wx) * 0.5, (ay + wy) * 0.5
            residual = warped - a
            weight = 1.0 / (1.0 + (residual / self.robust) ** 2)
            a11, a12, a22, b1, b2 = (
                self._window((weight * x).sum(1, keepdim=True))
                for x in (gx * gx, gx * gy, gy * gy, -gx * residual, -gy * residual)
            )
            a11, a22 = a11 + self.damping, a22 + self.damping
            det = a11 * a22 - a12 * a12
            step = torch.cat([a22 * b1 - a12 * b2, a11 * b2 - a12 * b1], 1) / det
            flow = flow + step.clamp(-1.0, 1.0)
        return flow


class FlowNetwork(nn.Module):
    """`Normalize -> model` on each frame; `forward` gives the flow in pixels at the input resolution
    (refined on the frames by `refinement`, when given), `predictions` the model's multi-scale outputs
    (finest first, flow / 20) for the loss."""

    def __init__(self, normalize: nn.Module, model: nn.Module, refinement: Refinement | None = None) -> None:
        super().__init__()
        self.normalize, self.model, self.refinement = normalize, model, refinement
        if refinement is not None and self.size_multiple % max(refinement.scales):
            raise ValueError(
                f"refinement scales {refinement.scales} must divide the size multiple {self.size_multiple}"
            )

    @property
    def size_multiple(self) -> int:
        return int(self.model.size_multiple)

    def predictions(self, image1: torch.Tensor, image2: torch.Tensor) -> list[torch.Tensor]:
        return self.model(self.normalize(image1), self.normalize(image2))

    def to_pixels(self, finest: torch.Tensor) -> torch.Tensor:
        """The finest prediction (at 1/`output_stride`) upsampled to the input size and scaled to pixels."""
        return upsample_flow(finest.float(), self.model.output_stride) * FLOW_SCALE

    def refined(self, image1: torch.Tensor, image2: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
        """The flow in pixels refined on the (unnormalized) frames, or as it is without a refinement."""
        return flow if self.refinement is None else self.refinement(image1, image2, flow)

    def forward(self, image1: torch.Tensor, image2: torch.Tensor) -> torch.Tensor:
        return self.refined(image1, image2, self.to_pixels(self.predictions(image1, image2)[0]))
