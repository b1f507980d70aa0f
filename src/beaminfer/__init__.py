"""beaminfer: in-flight beam reconstruction from planet transits.

Reproduces and extends Burigana et al. (2000), "In-flight main beam
reconstruction for Planck-LFI": a forward simulator of planet transits seen
from L2, NumPyro beam models with NUTS posteriors, and planet brightness
temperatures with a full error budget.

The public API (docs/api.md) is these few functions, imported on first use so
that ``import beaminfer`` is fast and changes no global state:

- :func:`simulate_scenario`: a scenario's transits as xarray Datasets, in memory;
- :func:`read_tod`: read and check a TOD file;
- :func:`fit`: MAP fit with Hessian errors and chi2/DOF;
- :func:`sample`: NUTS posterior as ``arviz.InferenceData``;
- :func:`numpyro_model`: the plain NumPyro model, for your own sampler;
- :func:`tb_budget`: the planet's T_b and its error budget;
- :func:`window`: the beam window function B_l with credible bands;
- :func:`compare`: PSIS-LOO comparison of beam models.

Everything else is internal.
"""

import importlib
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("beaminfer")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

#: the public functions, all defined in :mod:`beaminfer.api`
API = (
    "simulate_scenario",
    "read_tod",
    "fit",
    "sample",
    "numpyro_model",
    "tb_budget",
    "window",
    "compare",
)

__all__ = ["__version__", *API]


def __getattr__(name: str):
    """Import :mod:`beaminfer.api` on first use of one of its names."""
    if name in API:
        # by name, not an import statement: the layers below import this package for
        # __version__ only, and must not appear to depend on the top of the house
        return getattr(importlib.import_module(f"{__name__}.api"), name)
    raise AttributeError(f"module 'beaminfer' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The module's names, the lazy API included."""
    return sorted(set(globals()) | set(API))
