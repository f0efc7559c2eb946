"""Inference backends: each runs the forward pass of one model format; `Detector` does the rest."""
