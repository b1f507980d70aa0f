"""The noise estimate from a TOD's off-beam samples (``beaminfer noise``; docs/noise.md).

- `beaminfer.products.noise.read`: a TOD to equal-shaped blocks of off-beam samples;
- `beaminfer.products.noise.compute`: the block-composite Gaussian likelihood of the
  ring-averaged (or raw) 1/f + white noise and its maximum (`estimate_noise`);
- `beaminfer.products.noise.welch`: any full-rate TOD's off-beam runs as a Welch
  periodogram; `beaminfer.products.noise.whittle`: its Whittle fit (`whittle_fit`);
- `beaminfer.products.noise.output`: ``noise_<tod stem>.json`` (`write_noise`,
  `noise_path`).
"""

from beaminfer.products.noise.compute import NoiseEstimate, estimate_noise
from beaminfer.products.noise.output import (
    FORMAT_VERSION,
    estimate_dataset,
    format_noise,
    make_noise,
    noise_path,
    read_noise,
    write_noise,
)
from beaminfer.products.noise.read import NoiseBlocks, off_beam_blocks
from beaminfer.products.noise.welch import WelchSpectrum, welch_spectrum
from beaminfer.products.noise.whittle import whittle_fit

__all__ = [
    "FORMAT_VERSION",
    "NoiseBlocks",
    "NoiseEstimate",
    "WelchSpectrum",
    "estimate_dataset",
    "estimate_noise",
    "format_noise",
    "make_noise",
    "noise_path",
    "off_beam_blocks",
    "read_noise",
    "welch_spectrum",
    "whittle_fit",
    "write_noise",
]
