"""Inference: NumPyro beam models, MAP fits with Hessian errors, NUTS posteriors, Fisher bounds.

JAX must run in float64 (:func:`beaminfer.runtime.enable_float64`); the commands and
the tests switch it on.
"""
