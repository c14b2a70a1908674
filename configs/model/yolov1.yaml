# YOLOv1 (cvnets.models.yolov1): S x S grid, B boxes per cell, the paper's sum-squared loss.
_target_: cvnets.models.yolov1.YOLOv1
head: conv         # conv: each cell from its own features, S = input / 16; fc: the paper's fully connected head
grid: 7            # S of head=fc (head=conv: the stride-16 feature map, 8 x 8 at 128 px)
boxes: 2
width: 32
input_size: ${data.image_size}  # head=fc takes this size only
lambda_coord: 5.0
lambda_noobj: 0.5
dropout: 0.5       # head=fc: after the first fully connected layer, as in the paper
