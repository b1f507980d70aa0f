"""Ensemble validation of the inference: simulation-based calibration and interval coverage."""
