"""Posterior products: T_b budget, window, model comparison, beam shape, noise, calibration."""
