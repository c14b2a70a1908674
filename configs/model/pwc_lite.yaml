# PWC-Net-lite (cvnets.models.flow.PWCLite): pyramid to 1/32, warping, cost volume, decoders to 1/4.
_target_: cvnets.models.flow.PWCLite
channels: [16, 32, 64, 96, 128]  # feature pyramid, 1/2 .. 1/32
decoder: [96, 64, 32]            # each level's flow decoder
max_displacement: 4              # cost volume radius, in pixels of its level
context: [64, 64, 48, 32]        # dilated context network at 1/4 (dilations 1, 2, 4, 8)
soft_argmax: 20.0               # initial sharpness of the soft-argmax match read from each cost volume (0: off)
norm: true                       # BatchNorm after each conv: trains at a 3x higher learning rate
cosine: true                     # cost volume of cosine similarities, not PWC-Net's dot products (peaks at the match)
