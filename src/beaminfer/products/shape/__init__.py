"""Direct recovery of the main-beam shape from the transit samples (paper Sect. 3.2).

Inverting Eq. 1-2: a sample ``T_i = r_k (<d>/d_i)^2 J(x_i, y_i) + n_i`` gives the beam
at the planet's direction, ``b_i = T_i / (r_k (<d>/d_i)^2)`` with noise
``sigma / (r_k (<d>/d_i)^2)``. The samples of one or more TODs are binned on a regular
grid of offsets from the beam centre (inverse-variance mean per pixel); the map is in
units of the peak. ``r_k`` and the beam centre come from each TOD's own peak or from a
MAP fit file (``beaminfer fit``). See ``docs/shape.md``.

- `beaminfer.products.shape.read`: TODs to beam samples, fit files, the true beam;
- `beaminfer.products.shape.compute`: the map, its noise levels, the fit comparison
  (`shape_from_tods`);
- `beaminfer.products.shape.output`: FITS, PNG and JSON products (`write_shape`,
  `make_shape`).
"""

from beaminfer.products.shape.compute import (
    ACCURACY_1DB_SNR,
    BeamMap,
    FitComparison,
    ShapeResult,
    bin_map,
    gaussian_beam_model,
    shape_from_tods,
    snr_level_db,
)
from beaminfer.products.shape.output import (
    OUTPUT_NAMES,
    format_shape,
    make_shape,
    output_names,
    write_shape,
)
from beaminfer.products.shape.read import (
    NormalisedSamples,
    normalise_tod,
    peak_estimate,
    read_fit,
    true_grid_beam,
)

__all__ = [
    "ACCURACY_1DB_SNR",
    "OUTPUT_NAMES",
    "BeamMap",
    "FitComparison",
    "NormalisedSamples",
    "ShapeResult",
    "bin_map",
    "format_shape",
    "gaussian_beam_model",
    "make_shape",
    "normalise_tod",
    "output_names",
    "peak_estimate",
    "read_fit",
    "shape_from_tods",
    "snr_level_db",
    "true_grid_beam",
    "write_shape",
]
