# U-Net: input H and W must divide by 2**depth (in_channels and num_classes come from the data).
_target_: cvnets.models.unet.UNet
depth: 4
base_width: 16
upsampling: bilinear   # or transpose
norm: batch            # batch, group, instance, none
stem_stride: 2         # 2: run at half resolution, logits upsampled x2 (~4x less compute); 1: full
