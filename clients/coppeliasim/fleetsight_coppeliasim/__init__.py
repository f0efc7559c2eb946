"""FleetSight to CoppeliaSim: tracks from the gateway move scene objects (sim.setObjectPose)."""

from fleetsight_coppeliasim.bridge import BridgeError, CoppeliaSimBridge, ObjectAssigner
from fleetsight_coppeliasim.settings import BridgeSettings, load_settings

__all__ = ["BridgeError", "BridgeSettings", "CoppeliaSimBridge", "ObjectAssigner", "load_settings"]
