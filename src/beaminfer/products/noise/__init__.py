"""The noise estimate from a TOD's off-beam samples (``beaminfer noise``; docs/noise.md).

- `beaminfer.products.noise.read`: a TOD to equal-shaped blocks of off-beam samples;
- `beaminfer.products.noise.compute`: the block-composite Gaussian likelihood of the
  ring-averaged (or raw) 1/f + white noise and its maximum (`estimate_noise`);
- `beaminfer.products.noise.output`: ``noise_<tod stem>.json`` (`write_noise`,
  `noise_path`).
"""

from beaminfer.products.noise.compute import NoiseEstimate, estimate_noise
from beaminfer.products.noise.output import (
    FORMAT_VERSION,
    format_noise,
    make_noise,
    noise_path,
    read_noise,
    write_noise,
)
from beaminfer.products.noise.read import NoiseBlocks, off_beam_blocks

__all__ = [
    "FORMAT_VERSION",
    "NoiseBlocks",
    "NoiseEstimate",
    "estimate_noise",
    "format_noise",
    "make_noise",
    "noise_path",
    "off_beam_blocks",
    "read_noise",
    "write_noise",
]
