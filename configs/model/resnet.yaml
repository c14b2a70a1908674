# Small ResNet: 3 stages of basic blocks (in_channels and num_classes come from the data).
_target_: cvnets.models.resnet.ResNet
width: 16
blocks: 2
