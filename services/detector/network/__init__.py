"""The keypoint network (plain torch, YOLOv8-pose family) and its torch-free pre/post-processing.

`letterbox` and `decode` use numpy only, so ONNX Runtime backends can reuse them without torch.
"""
