"""The arena simulator as a library: camera model, robot motion, renderer, ground truth, exporters.

Used by the camera service's sim source, by training-data generation and by evaluation. The
perception services never import the ground truth.
"""

from fleetsight.arena.camera import Camera, invert_pose, mount_pose
from fleetsight.arena.motion import FormationConfig, MotionConfig, RandomMotionConfig, Trajectory
from fleetsight.arena.render import Renderer
from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import (
    EVALUATION_SEED_START,
    ArenaError,
    SeedSplitError,
    is_evaluation_seed,
    require_evaluation_seed,
    require_training_seed,
)
from fleetsight.arena.settings import (
    ArenaConfig,
    CameraConfig,
    DepthConfig,
    EffectsConfig,
    LightingConfig,
    RenderConfig,
)
from fleetsight.arena.truth import (
    OCCLUDED,
    OUTSIDE,
    VISIBLE,
    FrameTruth,
    RobotTruth,
    SceneRobot,
    compute_truth,
)

__all__ = [
    "EVALUATION_SEED_START",
    "OCCLUDED",
    "OUTSIDE",
    "VISIBLE",
    "Arena",
    "ArenaConfig",
    "ArenaError",
    "Camera",
    "CameraConfig",
    "DepthConfig",
    "EffectsConfig",
    "FormationConfig",
    "FrameTruth",
    "LightingConfig",
    "MotionConfig",
    "RandomMotionConfig",
    "RenderConfig",
    "Renderer",
    "RobotTruth",
    "SceneRobot",
    "SeedSplitError",
    "Trajectory",
    "compute_truth",
    "invert_pose",
    "is_evaluation_seed",
    "mount_pose",
    "require_evaluation_seed",
    "require_training_seed",
]
