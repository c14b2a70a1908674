"""U-Net (Ronneberger et al., 2015): an encoder-decoder with skip connections, for dense prediction."""

import torch
from torch import nn

from cvnets.errors import ConfigError

NORMS = ("batch", "group", "instance", "none")
UPSAMPLING = ("transpose", "bilinear")


def _norm(kind: str, channels: int) -> nn.Module:
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    if kind == "group":
        return nn.GroupNorm(min(8, channels), channels)
    if kind == "instance":
        return nn.InstanceNorm2d(channels, affine=True)
    return nn.Identity()


class DoubleConv(nn.Sequential):
    """(3x3 conv -> norm -> ReLU) twice."""

    def __init__(self, cin: int, cout: int, norm: str) -> None:
        bias = norm == "none"
        super().__init__(
            nn.Conv2d(cin, cout, 3, padding=1, bias=bias),
            _norm(norm, cout),
            nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, padding=1, bias=bias),
            _norm(norm, cout),
            nn.ReLU(inplace=True),
        )


class ReducedUpsample(nn.Sequential):
    """Bilinear x2 and a 1x1 conv to `cout` channels, the conv applied first, at the coarse resolution.

    The two commute exactly (bilinear weights sum to one, so even the conv's bias passes through), and in
    this order the conv reads a quarter of the pixels and the upsampling half the channels. The children
    keep the order of the module this replaced (upsample, conv), so its checkpoints load unchanged.
    """

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__(
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False), nn.Conv2d(cin, cout, 1)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        upsample, conv = self
        return upsample(conv(x))


class Up(nn.Module):
    """Upsample x2, concatenate the encoder's skip feature, DoubleConv."""

    def __init__(self, cin: int, cskip: int, cout: int, mode: str, norm: str) -> None:
        super().__init__()
        if mode == "transpose":
            self.up = nn.ConvTranspose2d(cin, cin // 2, 2, stride=2)
        else:  # bilinear: cheaper, no checkerboard artefacts; a 1x1 conv halves the channels
            self.up = ReducedUpsample(cin, cin // 2)
        self.conv = DoubleConv(cin // 2 + cskip, cout, norm)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        up = self.up(x)
        if up.requires_grad:  # torch.cat's backward hands `up` its gradient as a strided slice of the
            # concatenation's, and the CPU bilinear upsampling's backward ran 4-6x slower on that than on a
            # dense copy (bf16, channels_last, batch 96: 100 ms of a 750 ms bgs step against 25)
            cl = up.is_contiguous(memory_format=torch.channels_last)
            fmt = torch.channels_last if cl else torch.contiguous_format
            up.register_hook(lambda grad: grad.contiguous(memory_format=fmt))
        return self.conv(torch.cat([up, skip], dim=1))


class UNet(nn.Module):
    """`depth` poolings; widths base_width * 2**level. Input H and W must divide by `size_multiple`.

    `stem_stride=2` runs the network at half resolution (a strided first conv, logits upsampled x2 at the
    end): about 4x less compute, for objects that are not a few pixels thin.
    """

    def __init__(
        self,
        in_channels: int = 3,
        num_classes: int = 2,
        depth: int = 4,
        base_width: int = 16,
        upsampling: str = "bilinear",
        norm: str = "batch",
        stem_stride: int = 1,
    ) -> None:
        super().__init__()
        if not isinstance(depth, int) or not 1 <= depth <= 6:
            raise ConfigError(f"model.depth must be an integer in 1..6, got {depth!r}")
        if not isinstance(base_width, int) or base_width < 4:
            raise ConfigError(f"model.base_width must be an integer >= 4, got {base_width!r}")
        if upsampling not in UPSAMPLING:
            raise ConfigError(f"model.upsampling must be one of {UPSAMPLING}, got {upsampling!r}")
        if norm not in NORMS:
            raise ConfigError(f"model.norm must be one of {NORMS}, got {norm!r}")
        if stem_stride not in (1, 2):
            raise ConfigError(f"model.stem_stride must be 1 or 2, got {stem_stride!r}")
        self.size_multiple = self.min_size = stem_stride * 2**depth
        widths = [base_width * 2**i for i in range(depth + 1)]
        self.stem = DoubleConv(in_channels, widths[0], norm)
        if stem_stride == 2:
            self.stem[0].stride = (2, 2)
        self.stem_stride = stem_stride
        self.down = nn.ModuleList(
            nn.Sequential(nn.MaxPool2d(2), DoubleConv(widths[i], widths[i + 1], norm)) for i in range(depth)
        )
        self.up = nn.ModuleList(
            Up(widths[i + 1], widths[i], widths[i], upsampling, norm) for i in reversed(range(depth))
        )
        self.head = nn.Conv2d(widths[0], num_classes, 1)

    @property
    def input_conv(self) -> nn.Conv2d:
        """The first layer, the only one that sees the input channels."""
        return self.stem[0]

    def set_input_conv(self, conv: nn.Conv2d) -> None:
        self.stem[0] = conv

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        if not torch.jit.is_tracing() and (h % self.size_multiple or w % self.size_multiple):
            raise ConfigError(
                f"UNet input {h}x{w}: height and width must be multiples of {self.size_multiple}"
            )
        skips = [self.stem(x)]
        for down in self.down:
            skips.append(down(skips[-1]))
        x = skips.pop()
        for up in self.up:
            x = up(x, skips.pop())
        logits = self.head(x)
        if self.stem_stride == 2:
            logits = upsample2x(logits)
        return logits


def upsample2x(x: torch.Tensor) -> torch.Tensor:
    """Bilinear x2 (align_corners=False). In the ONNX graph, for few channels: each axis as two weighted
    sums of edge-padded slices, interleaved (the same values). ONNX Runtime's Resize after a conv runs in
    its blocked channel layout (NCHWc), which pads a 1-channel map to 16 at full resolution and reorders
    it back: on bgs's 320x240 stream the upsample, sigmoid and reorders took ~2 ms of ~17."""
    if not torch.onnx.is_in_onnx_export() or x.shape[1] > 4:
        return nn.functional.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
    for dim in (2, 3):  # out[2i] = 0.75 x[i] + 0.25 x[i - 1], out[2i + 1] = 0.75 x[i] + 0.25 x[i + 1]
        n = x.shape[dim]
        pad = (0, 0, 1, 1) if dim == 2 else (1, 1, 0, 0)
        p = nn.functional.pad(x, pad, mode="replicate")
        mid = 0.75 * x
        even = mid + 0.25 * p.narrow(dim, 0, n)
        odd = mid + 0.25 * p.narrow(dim, 2, n)
        shape = list(x.shape)
        shape[dim] *= 2
        x = torch.stack([even, odd], dim + 1).reshape(shape)
    return x
