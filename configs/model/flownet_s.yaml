# FlowNetS (cvnets.models.flow.FlowNetS): both frames stacked, encoder to 1/64, predictions 1/64 .. 1/4.
_target_: cvnets.models.flow.FlowNetS
width: 0.25  # channel multiplier on the paper's 64, 128, 256, 512, 1024
