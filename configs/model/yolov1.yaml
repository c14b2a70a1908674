# YOLOv1 (cvnets.models.yolov1): S x S grid, B boxes per cell, the paper's sum-squared loss.
_target_: cvnets.models.yolov1.YOLOv1
grid: 7
boxes: 2
width: 32
input_size: ${data.image_size}  # the fully connected head takes this size only
lambda_coord: 5.0
lambda_noobj: 0.5
dropout: 0.5       # after the first fully connected layer, as in the paper
