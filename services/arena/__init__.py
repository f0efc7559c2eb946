"""The arena simulator as a library: camera model, robot motion, renderer, ground truth, exporters.

Used by the camera service's sim source, by training-data generation and by evaluation. The
perception services never import the ground truth.

Import what you use from its module (`fleetsight.arena.scene.Arena`, `fleetsight.arena.settings.
ArenaConfig`, ...): this package imports nothing, so reading the arena's settings (a leaf) does not
load the renderer.
"""
