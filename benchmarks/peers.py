"""Peer models compared against in benchmarks (optional extra: pip install -e '.[bench]'); never shipped."""

from torch import nn


class SmpUnet(nn.Module):
    """segmentation_models_pytorch's Unet, small encoder, no pretrained weights, in cvnets' signature."""

    size_multiple = min_size = 32  # five stride-2 stages in the encoder

    def __init__(self, in_channels: int, num_classes: int, encoder: str = "resnet18") -> None:
        super().__init__()
        import segmentation_models_pytorch as smp

        self.net = smp.Unet(encoder, encoder_weights=None, in_channels=in_channels, classes=num_classes)

    def forward(self, x):
        return self.net(x)
