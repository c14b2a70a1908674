# segmentation_models_pytorch Unet, small encoder, no pretrained weights (benchmarks only):
#   python train.py task=segmentation hydra.searchpath=[file://benchmarks/configs] model=smp_unet
_target_: benchmarks.peers.SmpUnet
encoder: resnet18
