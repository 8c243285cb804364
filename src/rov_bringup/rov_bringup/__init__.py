"""Bring-up, recording, batch sweeps and analysis of the ROV experiments."""
