"""Every beam family in one room: the registry of model kinds and each family's mathematics.

:mod:`~beaminfer.beams.registry` owns the model kinds (``elliptical``, ``circular``,
``hermite<n>`` and ``hermite<n>w``), their grammar, labels and choices; every other
module (the CLI, the API, the NumPyro models, the window, the validation truth, the
report, the campaign) asks it. :mod:`~beaminfer.beams.shapelets` holds the Gauss-Hermite
series and :mod:`~beaminfer.beams.wings` the radial wing profile, as pure array functions;
:mod:`~beaminfer.beams.axes` the axis-angle conventions of an elliptical beam. See
CONTRIBUTING.md for adding a family.
"""
