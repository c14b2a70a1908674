# U-Net over the stacked inputs (frame, empty and recent background, and the cues computed from them:
# 17 channels for RGB by default, cvnets.tasks.bgs.StackedInputs), one logit per pixel.
_target_: cvnets.models.unet.UNet
depth: 3
base_width: 16
upsampling: bilinear
norm: batch
stem_stride: 2  # half-resolution trunk: fast enough to stream 320x240 video at > 60 frames/s on 2 cores
