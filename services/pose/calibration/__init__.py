"""Camera calibration tools: boards, intrinsics from images/video, the camera's pose from a floor
board, a synthetic board renderer for tests, and a watcher that reloads changed calibration
files."""
