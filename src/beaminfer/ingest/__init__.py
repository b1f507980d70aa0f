"""Bring your own TOD: read other tools' time-ordered data and turn it into transit TODs.

``generic`` reads and writes the documented netCDF exchange format (docs/ingest.md),
``litebird`` reads litebird_sim's HDF5 observations with h5py, ``external`` holds the
common in-memory form, ``geometry`` finds the planet in the detector frame, ``convert``
writes one beaminfer TOD per transit and ``export`` turns beaminfer's own simulations
into the exchange format.
"""
