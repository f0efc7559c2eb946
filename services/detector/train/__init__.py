"""Training of KeypointNet on arena renders: data stream, assignment, losses, loop, checkpoints."""
