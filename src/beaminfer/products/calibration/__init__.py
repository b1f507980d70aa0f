"""Calibration of posteriors: rank statistics, coverage, and ensemble analysis (SBC)."""
