"""Combining beam models' windows: LOO stacking weights, the envelope of equivalent models."""
