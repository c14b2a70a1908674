# YOLO-style anchor-free detector (cvnets.models.yolo): scales as YOLOv8's, n = 0.25 / 0.33, s = 0.5 / 0.33.
_target_: cvnets.models.yolo.YOLO
width: 0.25   # channel multiplier on 64, 128, 256, 512, 1024
depth: 0.33   # block multiplier on 3, 6, 6, 3
reg_max: 16   # bins of each side-distance distribution (DFL), in strides
topk: 10      # positives per true box (task-aligned assignment)
prior_size: ${data.image_size}
