"""Robot-type registry: meshes, 22 named keypoints and skeletons, read by every service."""

from fleetsight.robots.registry import (
    DEFAULT_REGISTRY_PATH,
    NUM_KEYPOINTS,
    BoxPrimitive,
    CylinderPrimitive,
    Keypoint,
    RobotRegistry,
    RobotType,
    load_registry,
)

__all__ = [
    "DEFAULT_REGISTRY_PATH",
    "NUM_KEYPOINTS",
    "BoxPrimitive",
    "CylinderPrimitive",
    "Keypoint",
    "RobotRegistry",
    "RobotType",
    "load_registry",
]
