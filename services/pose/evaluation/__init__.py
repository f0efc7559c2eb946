"""Pose evaluation on arena sequences: keypoint sources, error metrics, Tables 2/3-style reports."""
