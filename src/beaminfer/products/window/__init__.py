"""The beam window function B_l with credible bands, from beam posteriors.

``read`` takes the beam draws from posterior files (and the input beam from the
embedded scenario), ``compute`` evaluates B_l (closed form for the elliptical
Gaussian, a ducc0 transform for a tabulated beam), the bands and the covariance
eigenmodes, ``hermite`` the window of Gauss-Hermite (``hermite<n>``) beams by a
batched Hankel transform about their centroids, ``output`` writes the FITS table,
CSVs, figure and JSON, and
:func:`~beaminfer.products.window.products.window_products` does all three.
See docs/window.md.
"""
