"""Detector evaluation (`fleetsight eval detector`) and speed benchmark (`fleetsight bench detector`)."""
