"""Detector accuracy (`fleetsight eval detector`) and speed (`fleetsight bench detector`)."""
