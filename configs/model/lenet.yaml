# LeNet-5 style CNN (in_channels and num_classes come from the data).
_target_: cvnets.models.lenet.LeNet
width: 16
hidden: 120
