# LeNet-5 style CNN (in_channels and num_classes come from the data).
_target_: cvnets.models.lenet.LeNet
width: 24  # 24/48 conv channels: reads real digits better than 16 (docs/BENCHMARKS.md)
hidden: 120
